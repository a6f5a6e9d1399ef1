// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <string>

#include <nlohmann/json.hpp>

namespace snow::app {

/// `j.dump(indent)` for the JSON files the CLIs write (run reports, masks.json): never throws
/// nlohmann's type_error 316; strings and keys with bytes that are not UTF-8 (command-line
/// arguments, folder names) are written with those bytes as `\xHH` (snow::escape_invalid_utf8,
/// docs/robustness.md), exactly as the library's writers do.
std::string dump_json(const nlohmann::json& j, int indent = -1);

}  // namespace snow::app
