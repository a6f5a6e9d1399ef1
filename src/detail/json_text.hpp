// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <string>
#include <utility>

#include <nlohmann/json.hpp>

#include "snow/io.hpp"

namespace snow::detail {

/// `j` with every string value and object key passed through `escape_invalid_utf8`.
template <class Json>
Json utf8_escaped(const Json& j) {
  if (j.is_string()) return Json(escape_invalid_utf8(j.template get_ref<const std::string&>()));
  if (j.is_array()) {
    Json out = Json::array();
    for (const auto& v : j) out.push_back(utf8_escaped(v));
    return out;
  }
  if (j.is_object()) {
    Json out = Json::object();
    for (auto it = j.begin(); it != j.end(); ++it) out[escape_invalid_utf8(it.key())] = utf8_escaped(it.value());
    return out;
  }
  return j;
}

/// `j.dump(indent)` that never throws nlohmann's type_error 316 (invalid UTF-8): strings and keys
/// holding bytes that are not UTF-8 are written with those bytes as `\xHH` (docs/robustness.md).
/// Valid documents are dumped as they are (the copy is made only when needed).
template <class Json>
std::string dump_json(const Json& j, int indent = -1) {
  try {
    return j.dump(indent);
  } catch (const typename Json::type_error&) {
    return utf8_escaped(j).dump(indent);
  }
}

}  // namespace snow::detail
