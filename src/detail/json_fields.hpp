// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Field-by-field binding of config structs to JSON, used by config_io.cpp. One function per struct
// (`template <class IO> void fields(IO& io, Struct& s)`) serves reading (with unknown-key rejection
// and type checks naming the JSON path) and writing (the config echo in run reports).
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <set>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "snow/error.hpp"

namespace snow::detail {

/// `v` as JSON text for an error message. Bytes that are not UTF-8 (possible through `--set`)
/// are shown as `\xHH` instead of making dump() throw nlohmann's type_error 316.
inline std::string shown(const nlohmann::json& v) { return dump_json(v); }

/// Reads fields from a JSON object; missing keys keep their defaults, unknown keys are rejected.
class JsonFieldReader {
 public:
  JsonFieldReader(const nlohmann::json& object, std::string path) : j_(object), path_(std::move(path)) {
    if (!j_.is_object()) throw ConfigError(where() + " must be a JSON object");
  }

  template <class T>
  void field(const char* key, T& value) {
    seen_.insert(key);
    const auto it = j_.find(key);
    if (it == j_.end()) return;
    read_value(*it, value, join(key));
  }

  /// An enum stored as a string; `names` maps each accepted string to its value.
  template <class E>
  void enumeration(const char* key, E& value, const std::vector<std::pair<const char*, E>>& names) {
    seen_.insert(key);
    const auto it = j_.find(key);
    if (it == j_.end()) return;
    const std::string p = join(key);
    if (!it->is_string()) throw ConfigError(p + " must be a string, got " + shown(*it));
    const auto s = it->get<std::string>();
    std::string known;
    for (const auto& [name, v] : names) {
      if (s == name) {
        value = v;
        return;
      }
      known += (known.empty() ? "" : ", ") + std::string(name);
    }
    throw ConfigError(p + ": unknown value \"" + s + "\" (known: " + known + ")");
  }

  /// A nested object bound by `fn(JsonFieldReader&, T&)`.
  template <class T, class Fn>
  void object(const char* key, T& value, Fn&& fn) {
    seen_.insert(key);
    const auto it = j_.find(key);
    if (it == j_.end()) return;
    JsonFieldReader sub(*it, join(key));
    fn(sub, value);
    sub.finish();
  }

  /// Throws ConfigError naming the first unknown key.
  void finish() const {
    for (const auto& item : j_.items()) {
      if (!seen_.count(item.key())) {
        std::string known;
        for (const auto& s : seen_) known += (known.empty() ? "" : ", ") + s;
        throw ConfigError("unknown config key \"" + join(item.key().c_str()) +
                          "\" (known keys here: " + known + ")");
      }
    }
  }

  static constexpr bool kReading = true;

 private:
  [[nodiscard]] std::string where() const { return path_.empty() ? std::string("config") : path_; }
  [[nodiscard]] std::string join(const char* key) const {
    return path_.empty() ? std::string(key) : path_ + "." + key;
  }

  template <class T>
  static void read_value(const nlohmann::json& v, T& out, const std::string& p) {
    if constexpr (std::is_same_v<T, bool>) {
      if (!v.is_boolean()) throw ConfigError(p + " must be true or false, got " + shown(v));
      out = v.get<bool>();
    } else if constexpr (std::is_integral_v<T>) {
      if (!v.is_number_integer()) throw ConfigError(p + " must be an integer, got " + shown(v));
      if (v.is_number_unsigned()) {
        const auto x = v.get<unsigned long long>();
        if (x > static_cast<unsigned long long>(std::numeric_limits<T>::max())) {
          throw ConfigError(p + " is out of range: " + shown(v));
        }
        out = static_cast<T>(x);
      } else {
        const auto x = v.get<long long>();
        if constexpr (std::is_unsigned_v<T>) {
          if (x < 0) throw ConfigError(p + " must not be negative, got " + shown(v));
        } else if (x < static_cast<long long>(std::numeric_limits<T>::min()) ||
                   x > static_cast<long long>(std::numeric_limits<T>::max())) {
          throw ConfigError(p + " is out of range: " + shown(v));
        }
        out = static_cast<T>(x);
      }
    } else if constexpr (std::is_floating_point_v<T>) {
      if (v.is_string() && (v.get<std::string>() == "inf" || v.get<std::string>() == "infinity")) {
        out = std::numeric_limits<T>::infinity();
        return;
      }
      if (!v.is_number()) throw ConfigError(p + " must be a number (or \"inf\"), got " + shown(v));
      out = static_cast<T>(v.get<double>());
    } else if constexpr (std::is_same_v<T, std::string>) {
      if (!v.is_string()) throw ConfigError(p + " must be a string, got " + shown(v));
      out = v.get<std::string>();
    } else if constexpr (std::is_same_v<T, std::filesystem::path>) {
      if (!v.is_string()) throw ConfigError(p + " must be a path string, got " + shown(v));
      out = v.get<std::string>();
    } else {
      static_assert(sizeof(T) == 0, "unsupported config field type");
    }
  }

  const nlohmann::json& j_;
  std::string path_;
  std::set<std::string> seen_;
};

/// Writes fields into a JSON object (the same `fields` functions as the reader).
class JsonFieldWriter {
 public:
  explicit JsonFieldWriter(nlohmann::json& object) : j_(object) { j_ = nlohmann::json::object(); }

  template <class T>
  void field(const char* key, T& value) {
    if constexpr (std::is_same_v<T, std::filesystem::path>) {
      j_[key] = value.string();
    } else if constexpr (std::is_floating_point_v<T>) {
      if (std::isinf(value) && value > 0) {
        j_[key] = "inf";
      } else if constexpr (std::is_same_v<T, float>) {
        // Shortest decimal that round-trips the float, so 0.05F is echoed as 0.05.
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.9g", static_cast<double>(value));
        for (int digits = 1; digits <= 9; ++digits) {
          std::snprintf(buf, sizeof buf, "%.*g", digits, static_cast<double>(value));
          if (std::strtof(buf, nullptr) == value) break;
        }
        j_[key] = std::strtod(buf, nullptr);
      } else {
        j_[key] = value;
      }
    } else {
      j_[key] = value;
    }
  }
  template <class E>
  void enumeration(const char* key, E& value, const std::vector<std::pair<const char*, E>>& names) {
    for (const auto& [name, v] : names) {
      if (v == value) j_[key] = name;
    }
  }
  template <class T, class Fn>
  void object(const char* key, T& value, Fn&& fn) {
    nlohmann::json sub;
    JsonFieldWriter w(sub);
    fn(w, value);
    j_[key] = std::move(sub);
  }
  void finish() const {}

  static constexpr bool kReading = false;

 private:
  nlohmann::json& j_;
};

/// Applies a `key.sub=value` override to a JSON document. The value is parsed as JSON when it is
/// valid JSON (numbers, true/false, quoted strings, arrays), otherwise taken as a plain string.
inline void apply_override(nlohmann::json& doc, const std::string& assignment) {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0) {
    throw ConfigError("--set expects key=value, got \"" + assignment + "\"");
  }
  const std::string key = assignment.substr(0, eq);
  const std::string text = assignment.substr(eq + 1);
  try {
    (void)nlohmann::json(assignment).dump();  // JSON strings must be UTF-8
  } catch (const nlohmann::json::exception&) {
    throw ConfigError("--set " + shown(nlohmann::json(key)) + ": not valid UTF-8");
  }
  nlohmann::json value = nlohmann::json::parse(text, nullptr, false);
  if (value.is_discarded()) value = text;
  nlohmann::json* node = &doc;
  std::size_t start = 0;
  while (true) {
    const auto dot = key.find('.', start);
    const std::string part =
        key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (part.empty()) throw ConfigError("--set: empty key component in \"" + key + "\"");
    if (!node->is_object()) *node = nlohmann::json::object();
    if (dot == std::string::npos) {
      (*node)[part] = std::move(value);
      return;
    }
    node = &(*node)[part];
    start = dot + 1;
  }
}

}  // namespace snow::detail
