// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <cmath>
#include <functional>
#include <map>
#include <sstream>

#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "snow/error.hpp"
#include "snow/odometry.hpp"

namespace snow {
namespace {

using nlohmann::json;

std::string time_source_name(DeskewTimeSource s) {
  switch (s) {
    case DeskewTimeSource::kAuto: return "auto";
    case DeskewTimeSource::kPoints: return "points";
    case DeskewTimeSource::kAzimuth: return "azimuth";
  }
  return "points";
}

std::string spin_name(SpinDirection s) {
  return s == SpinDirection::kClockwise ? "clockwise" : "counter_clockwise";
}

[[noreturn]] void fail(const std::string& source, const std::string& key, const std::string& what) {
  throw ConfigError(source + ": odometry." + key + ": " + what);
}

template <typename T>
T number(const json& v, const std::string& source, const std::string& key) {
  if constexpr (std::is_same_v<T, bool>) {
    if (!v.is_boolean()) fail(source, key, "expected true or false, got " + detail::dump_json(v));
    return v.get<bool>();
  } else if constexpr (std::is_integral_v<T>) {
    if (!v.is_number_integer()) fail(source, key, "expected an integer, got " + detail::dump_json(v));
    if constexpr (std::is_unsigned_v<T>) {
      if (v.get<long long>() < 0) fail(source, key, "expected a non-negative integer, got " + detail::dump_json(v));
    }
    return v.get<T>();
  } else {
    if (!v.is_number()) fail(source, key, "expected a number, got " + detail::dump_json(v));
    return v.get<T>();
  }
}

std::string text(const json& v, const std::string& source, const std::string& key) {
  if (!v.is_string()) fail(source, key, "expected a string, got " + detail::dump_json(v));
  return v.get<std::string>();
}

json parse_object(std::string_view json_text, const std::string& source) {
  json j;
  try {
    j = json::parse(json_text);
  } catch (const json::exception& e) {
    throw ConfigError(source + ": not valid JSON: " + e.what());
  }
  if (!j.is_object()) throw ConfigError(source + ": expected a JSON object of odometry settings");
  return j;
}

}  // namespace

void apply_sequence_defaults(OdometryConfig& c, const SequenceInfo& info, const std::set<std::string>& named_keys) {
  const auto free = [&](const char* key) { return !named_keys.contains(key); };
  if (info.motion_compensated && free("deskew")) c.deskew = false;
  if (info.sweep_period_s > 0 && free("sweep_period_s")) c.sweep_period_s = info.sweep_period_s;
  if (free("azimuth_zero_time_s")) c.azimuth_zero_time_s = info.azimuth_zero_time_s;
  if (free("vertical_correction_deg")) c.vertical_correction_deg = info.vertical_correction_deg;
}

void validate(const OdometryConfig& c) {
  const auto require = [](bool ok, const std::string& field, const std::string& rule, double got) {
    if (!ok) {
      std::ostringstream os;
      os << "odometry." << field << " must be " << rule << ", got " << got;
      throw ConfigError(os.str());
    }
  };
  require(c.max_range_m > 0, "max_range_m", "> 0", c.max_range_m);
  require(c.min_range_m >= 0 && c.min_range_m < c.max_range_m, "min_range_m",
          ">= 0 and < max_range_m", c.min_range_m);
  require(c.voxel_size_m > 0, "voxel_size_m", "> 0", c.voxel_size_m);
  require(c.max_points_per_voxel >= 1, "max_points_per_voxel", ">= 1",
          static_cast<double>(c.max_points_per_voxel));
  require(c.initial_threshold_m > 0, "initial_threshold_m", "> 0", c.initial_threshold_m);
  require(c.min_motion_m >= 0, "min_motion_m", ">= 0", c.min_motion_m);
  require(c.max_num_iterations >= 1, "max_num_iterations", ">= 1", c.max_num_iterations);
  require(c.convergence_criterion > 0, "convergence_criterion", "> 0", c.convergence_criterion);
  require(c.num_threads >= 0, "num_threads", ">= 0", c.num_threads);
  require(c.sweep_period_s > 0, "sweep_period_s", "> 0", c.sweep_period_s);
  require(std::isfinite(c.azimuth_zero_time_s) && std::abs(c.azimuth_zero_time_s) <= 1.0,
          "azimuth_zero_time_s", "finite and within +-1 s", c.azimuth_zero_time_s);
  require(std::isfinite(c.deskew_reference_s), "deskew_reference_s", "finite", c.deskew_reference_s);
  require(std::abs(c.vertical_correction_deg) < 10, "vertical_correction_deg", "within +-10",
          c.vertical_correction_deg);
  require(c.max_search_rings >= 1 && c.max_search_rings <= 6, "max_search_rings", "in 1..6",
          c.max_search_rings);
  require(c.source_voxel_factor >= 0.5 && c.source_voxel_factor <= 10, "source_voxel_factor",
          "in 0.5..10", c.source_voxel_factor);
  require(c.redeskew_rounds >= 0 && c.redeskew_rounds <= 5, "redeskew_rounds", "in 0..5",
          c.redeskew_rounds);
  require(c.degeneracy_threshold >= 0 && c.degeneracy_threshold < 1, "degeneracy_threshold",
          "in [0, 1)", c.degeneracy_threshold);
  require(c.degeneracy_soft_threshold >= 0 && c.degeneracy_soft_threshold < 1,
          "degeneracy_soft_threshold", "in [0, 1)", c.degeneracy_soft_threshold);
  require(c.fallback_velocity_frames >= 1 && c.fallback_velocity_frames <= 100,
          "fallback_velocity_frames", "in 1..100", c.fallback_velocity_frames);
  require(c.localisation_coverage_distance_m > 0 && c.localisation_coverage_distance_m <= 10,
          "localisation_coverage_distance_m", "in (0, 10]", c.localisation_coverage_distance_m);
  require(c.localisation_min_coverage >= 0 && c.localisation_min_coverage <= 1,
          "localisation_min_coverage", "in [0, 1]", c.localisation_min_coverage);
  require(c.localisation_reentry_coverage >= c.localisation_min_coverage &&
              c.localisation_reentry_coverage <= 1,
          "localisation_reentry_coverage", "in [localisation_min_coverage, 1]",
          c.localisation_reentry_coverage);
  require(c.localisation_initial_coverage >= c.localisation_reentry_coverage &&
              c.localisation_initial_coverage <= 1,
          "localisation_initial_coverage", "in [localisation_reentry_coverage, 1]",
          c.localisation_initial_coverage);
  require(c.localisation_max_rms_m > 0, "localisation_max_rms_m", "> 0", c.localisation_max_rms_m);
  require(c.localisation_max_plane_rms_m > 0, "localisation_max_plane_rms_m", "> 0",
          c.localisation_max_plane_rms_m);
  require(c.localisation_max_correction_m > 0, "localisation_max_correction_m", "> 0",
          c.localisation_max_correction_m);
  require(c.localisation_max_correction_deg > 0 && c.localisation_max_correction_deg <= 180,
          "localisation_max_correction_deg", "in (0, 180]", c.localisation_max_correction_deg);
  require(c.localisation_relocalise_interval_frames >= 0, "localisation_relocalise_interval_frames",
          ">= 0 (0 = off)", c.localisation_relocalise_interval_frames);
  require(c.localisation_relocalise_radius_m >= 5 && c.localisation_relocalise_radius_m <= 500,
          "localisation_relocalise_radius_m", "in [5, 500]", c.localisation_relocalise_radius_m);
  require(c.localisation_relocalise_candidates >= 1 && c.localisation_relocalise_candidates <= 20,
          "localisation_relocalise_candidates", "in [1, 20]", c.localisation_relocalise_candidates);
  require(c.localisation_relocalise_max_plane_rms_m > 0, "localisation_relocalise_max_plane_rms_m", "> 0",
          c.localisation_relocalise_max_plane_rms_m);
}

OdometryConfig odometry_config_from_json(std::string_view json_text, const std::string& source,
                                         const OdometryConfig& base) {
  const json j = parse_object(json_text, source);
  OdometryConfig c = base;
  using Setter = std::function<void(const json&, const std::string&)>;
  const std::map<std::string, Setter> setters = {
      {"max_range_m", [&](const json& v, const std::string& k) { c.max_range_m = number<double>(v, source, k); }},
      {"min_range_m", [&](const json& v, const std::string& k) { c.min_range_m = number<double>(v, source, k); }},
      {"voxel_size_m", [&](const json& v, const std::string& k) { c.voxel_size_m = number<double>(v, source, k); }},
      {"max_points_per_voxel", [&](const json& v, const std::string& k) { c.max_points_per_voxel = number<std::size_t>(v, source, k); }},
      {"initial_threshold_m", [&](const json& v, const std::string& k) { c.initial_threshold_m = number<double>(v, source, k); }},
      {"min_motion_m", [&](const json& v, const std::string& k) { c.min_motion_m = number<double>(v, source, k); }},
      {"max_num_iterations", [&](const json& v, const std::string& k) { c.max_num_iterations = number<int>(v, source, k); }},
      {"convergence_criterion", [&](const json& v, const std::string& k) { c.convergence_criterion = number<double>(v, source, k); }},
      {"num_threads", [&](const json& v, const std::string& k) { c.num_threads = number<int>(v, source, k); }},
      {"deskew", [&](const json& v, const std::string& k) { c.deskew = number<bool>(v, source, k); }},
      {"deskew_time_source", [&](const json& v, const std::string& k) {
         const std::string s = text(v, source, k);
         if (s == "auto") c.deskew_time_source = DeskewTimeSource::kAuto;
         else if (s == "points") c.deskew_time_source = DeskewTimeSource::kPoints;
         else if (s == "azimuth") c.deskew_time_source = DeskewTimeSource::kAzimuth;
         else fail(source, k, "expected auto, points or azimuth, got \"" + s + "\"");
       }},
      {"spin_direction", [&](const json& v, const std::string& k) {
         const std::string s = text(v, source, k);
         if (s == "clockwise") c.spin_direction = SpinDirection::kClockwise;
         else if (s == "counter_clockwise") c.spin_direction = SpinDirection::kCounterClockwise;
         else fail(source, k, "expected clockwise or counter_clockwise, got \"" + s + "\"");
       }},
      {"sweep_period_s", [&](const json& v, const std::string& k) { c.sweep_period_s = number<double>(v, source, k); }},
      {"azimuth_zero_time_s", [&](const json& v, const std::string& k) { c.azimuth_zero_time_s = number<double>(v, source, k); }},
      {"deskew_reference_s", [&](const json& v, const std::string& k) { c.deskew_reference_s = number<double>(v, source, k); }},
      {"vertical_correction_deg", [&](const json& v, const std::string& k) { c.vertical_correction_deg = number<double>(v, source, k); }},
      {"residual", [&](const json& v, const std::string& k) {
         const std::string s = text(v, source, k);
         const auto r = icp_residual_from_string(s);
         if (!r) fail(source, k, "expected point_to_point or plane_aware, got \"" + s + "\"");
         c.residual = *r;
       }},
      {"max_search_rings", [&](const json& v, const std::string& k) { c.max_search_rings = number<int>(v, source, k); }},
      {"startup_refine_frames", [&](const json& v, const std::string& k) { c.startup_refine_frames = number<std::size_t>(v, source, k); }},
      {"threshold_seed_frames", [&](const json& v, const std::string& k) { c.threshold_seed_frames = number<std::size_t>(v, source, k); }},
      {"source_voxel_factor", [&](const json& v, const std::string& k) { c.source_voxel_factor = number<double>(v, source, k); }},
      {"redeskew_rounds", [&](const json& v, const std::string& k) { c.redeskew_rounds = number<int>(v, source, k); }},
      {"degeneracy_threshold", [&](const json& v, const std::string& k) { c.degeneracy_threshold = number<double>(v, source, k); }},
      {"degeneracy_soft_threshold", [&](const json& v, const std::string& k) { c.degeneracy_soft_threshold = number<double>(v, source, k); }},
      {"fallback_velocity_frames", [&](const json& v, const std::string& k) { c.fallback_velocity_frames = number<int>(v, source, k); }},
      {"damp_oscillation", [&](const json& v, const std::string& k) { c.damp_oscillation = number<bool>(v, source, k); }},
      {"localisation_coverage_distance_m", [&](const json& v, const std::string& k) { c.localisation_coverage_distance_m = number<double>(v, source, k); }},
      {"localisation_min_coverage", [&](const json& v, const std::string& k) { c.localisation_min_coverage = number<double>(v, source, k); }},
      {"localisation_reentry_coverage", [&](const json& v, const std::string& k) { c.localisation_reentry_coverage = number<double>(v, source, k); }},
      {"localisation_initial_coverage", [&](const json& v, const std::string& k) { c.localisation_initial_coverage = number<double>(v, source, k); }},
      {"localisation_max_rms_m", [&](const json& v, const std::string& k) { c.localisation_max_rms_m = number<double>(v, source, k); }},
      {"localisation_max_plane_rms_m", [&](const json& v, const std::string& k) { c.localisation_max_plane_rms_m = number<double>(v, source, k); }},
      {"localisation_max_correction_m", [&](const json& v, const std::string& k) { c.localisation_max_correction_m = number<double>(v, source, k); }},
      {"localisation_max_correction_deg", [&](const json& v, const std::string& k) { c.localisation_max_correction_deg = number<double>(v, source, k); }},
      {"localisation_live_fallback", [&](const json& v, const std::string& k) { c.localisation_live_fallback = number<bool>(v, source, k); }},
      {"localisation_relocalise_interval_frames", [&](const json& v, const std::string& k) { c.localisation_relocalise_interval_frames = number<int>(v, source, k); }},
      {"localisation_relocalise_radius_m", [&](const json& v, const std::string& k) { c.localisation_relocalise_radius_m = number<double>(v, source, k); }},
      {"localisation_relocalise_candidates", [&](const json& v, const std::string& k) { c.localisation_relocalise_candidates = number<int>(v, source, k); }},
      {"localisation_relocalise_max_plane_rms_m", [&](const json& v, const std::string& k) { c.localisation_relocalise_max_plane_rms_m = number<double>(v, source, k); }},
  };
  for (const auto& [key, value] : j.items()) {
    const auto it = setters.find(key);
    if (it == setters.end()) throw ConfigError(source + ": unknown odometry setting \"" + key + "\"");
    it->second(value, key);
  }
  try {
    validate(c);
  } catch (const ConfigError& e) {
    throw ConfigError(source + ": " + e.what());
  }
  return c;
}

std::string to_json(const OdometryConfig& c) {
  json j;
  j["max_range_m"] = c.max_range_m;
  j["min_range_m"] = c.min_range_m;
  j["voxel_size_m"] = c.voxel_size_m;
  j["max_points_per_voxel"] = c.max_points_per_voxel;
  j["initial_threshold_m"] = c.initial_threshold_m;
  j["min_motion_m"] = c.min_motion_m;
  j["max_num_iterations"] = c.max_num_iterations;
  j["convergence_criterion"] = c.convergence_criterion;
  j["num_threads"] = c.num_threads;
  j["deskew"] = c.deskew;
  j["deskew_time_source"] = time_source_name(c.deskew_time_source);
  j["spin_direction"] = spin_name(c.spin_direction);
  j["sweep_period_s"] = c.sweep_period_s;
  j["azimuth_zero_time_s"] = c.azimuth_zero_time_s;
  j["deskew_reference_s"] = c.deskew_reference_s;
  j["vertical_correction_deg"] = c.vertical_correction_deg;
  j["residual"] = to_string(c.residual);
  j["max_search_rings"] = c.max_search_rings;
  j["threshold_seed_frames"] = c.threshold_seed_frames;
  j["startup_refine_frames"] = c.startup_refine_frames;
  j["source_voxel_factor"] = c.source_voxel_factor;
  j["redeskew_rounds"] = c.redeskew_rounds;
  j["degeneracy_threshold"] = c.degeneracy_threshold;
  j["degeneracy_soft_threshold"] = c.degeneracy_soft_threshold;
  j["fallback_velocity_frames"] = c.fallback_velocity_frames;
  j["damp_oscillation"] = c.damp_oscillation;
  j["localisation_coverage_distance_m"] = c.localisation_coverage_distance_m;
  j["localisation_min_coverage"] = c.localisation_min_coverage;
  j["localisation_reentry_coverage"] = c.localisation_reentry_coverage;
  j["localisation_initial_coverage"] = c.localisation_initial_coverage;
  j["localisation_max_rms_m"] = c.localisation_max_rms_m;
  j["localisation_max_plane_rms_m"] = c.localisation_max_plane_rms_m;
  j["localisation_max_correction_m"] = c.localisation_max_correction_m;
  j["localisation_max_correction_deg"] = c.localisation_max_correction_deg;
  j["localisation_live_fallback"] = c.localisation_live_fallback;
  j["localisation_relocalise_interval_frames"] = c.localisation_relocalise_interval_frames;
  j["localisation_relocalise_radius_m"] = c.localisation_relocalise_radius_m;
  j["localisation_relocalise_candidates"] = c.localisation_relocalise_candidates;
  j["localisation_relocalise_max_plane_rms_m"] = c.localisation_relocalise_max_plane_rms_m;
  return detail::dump_json(j, 2);
}

bool json_has_key(std::string_view json_text, const std::string& source, const std::string& key) {
  return parse_object(json_text, source).contains(key);
}

std::set<std::string> json_keys(std::string_view json_text, const std::string& source) {
  const json j = parse_object(json_text, source);
  std::set<std::string> keys;
  for (const auto& item : j.items()) keys.insert(item.key());
  return keys;
}

}  // namespace snow
