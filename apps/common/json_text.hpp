// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// The JSON files the CLIs write (run reports, masks.json, metrics) go through the library's own
// writer helper, so that strings and keys with bytes that are not UTF-8 (command-line arguments,
// folder names) are written as `\xHH` exactly as the library's writers do (docs/robustness.md).
#include "detail/json_text.hpp"

namespace snow::app {

using detail::dump_json;

}  // namespace snow::app
