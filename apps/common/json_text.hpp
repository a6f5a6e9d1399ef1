// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "snow/io.hpp"

namespace snow::app {

/// `j` with every string value and object key passed through `snow::escape_invalid_utf8`.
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

/// `j.dump(indent)` for the JSON files the CLIs write (run reports, masks.json, metrics): never
/// throws nlohmann's type_error 316; strings and keys with bytes that are not UTF-8 (command-line
/// arguments, folder names) are written with those bytes as `\xHH`, exactly as the library's
/// writers do (docs/robustness.md).
template <class Json>
std::string dump_json(const Json& j, int indent = -1) {
  try {
    return j.dump(indent);
  } catch (const typename Json::type_error&) {
    return utf8_escaped(j).dump(indent);
  }
}

}  // namespace snow::app
