// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// libFuzzer driver: odometry configs (snow_odometry --config): JSON, unknown keys, types, ranges,
// and the round trip of every accepted config through to_json.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>
#include <string_view>

#include "fuzz_util.hpp"
#include "snow/odometry.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  snow::fuzz::expect_clean([&] { (void)snow::json_has_key(text, "fuzz.json", "max_range_m"); });
  snow::fuzz::expect_clean([&] { (void)snow::json_keys(text, "fuzz.json"); });
  snow::fuzz::expect_clean([&] {
    const snow::OdometryConfig c = snow::odometry_config_from_json(text, "fuzz.json");
    // An accepted config must be written so that it reads back (snow_odometry --print-config).
    try {
      (void)snow::odometry_config_from_json(snow::to_json(c), "roundtrip.json");
    } catch (const snow::Error&) {
      std::abort();
    }
  });
  return 0;
}
