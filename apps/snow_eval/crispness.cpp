// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "crispness.hpp"

#include <cmath>
#include <iostream>
#include <stdexcept>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "common/json_text.hpp"
#include "poses.hpp"
#include "snow/atomic_file.hpp"
#include "snow/deskew.hpp"
#include "snow/error.hpp"
#include "snow/icp.hpp"
#include "snow/io.hpp"
#include "snow/map_crispness.hpp"

namespace snow::app {

CLI::App* add_crispness_subcommand(CLI::App& app, CrispnessEvalOptions& o) {
  CLI::App* c = app.add_subcommand(
      "crispness", "ground-truth-free odometry check: sharpness of the map aggregated with the poses");
  c->add_option("--dataloader", o.dataloader, "kitti | kitti_tracking | nuscenes_info | native | cloud")
      ->capture_default_str();
  c->add_option("--sequence", o.sequence, "sequence id (kitti: 00)");
  c->add_option("path", o.path, "dataset folder")->required();
  c->add_option("--est", o.est, "estimated T_world_lidar poses (KITTI or TUM format, as snow_odometry writes)")
      ->required();
  c->add_option("--from", o.from, "first frame aggregated")->capture_default_str();
  c->add_option("--to", o.to, "last frame aggregated (inclusive)");
  c->add_option("--vertical-correction-deg", o.vertical_correction_deg,
                "elevation correction per sweep (default: the sequence's, 0.205 for KITTI, as snow_odometry)");
  c->add_option("--deskew-scale", o.deskew_scale,
                "deskew with this multiple of each frame's estimated motion (default as snow_odometry: "
                "0 for motion-compensated sequences, else 1)");
  c->add_option("--min-range", o.min_range_m, "points nearer are skipped (m)")->capture_default_str();
  c->add_option("--max-range", o.max_range_m, "points farther are skipped (m)")->capture_default_str();
  c->add_option("--point-stride", o.point_stride, "every n-th point of a sweep is used")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  c->add_option("--radius", o.radius_m, "neighbourhood radius (m)")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  c->add_option("--json", o.json, "also write the result as JSON");
  return c;
}

int run_crispness_eval(const CrispnessEvalOptions& o) {
  if (!(o.min_range_m >= 0 && o.min_range_m < o.max_range_m)) {
    throw std::invalid_argument("--min-range must be >= 0 and below --max-range");
  }
  auto loader = open_dataloader(o.dataloader, o.path, o.sequence);
  const SequenceInfo& info = loader->info();
  const std::vector<Eigen::Isometry3d> poses = read_poses_kitti_or_tum(o.est);
  if (poses.empty()) throw IoError(o.est + ": no poses");
  if (poses.size() > loader->size()) {
    throw IoError(o.est + ": " + std::to_string(poses.size()) + " poses but the sequence has " +
                  std::to_string(loader->size()) + " frames");
  }
  const std::size_t to = o.to.value_or(poses.size() - 1);
  if (o.from > to || to >= poses.size()) {
    throw std::invalid_argument("--from/--to outside frames 0.." + std::to_string(poses.size() - 1));
  }
  const double correction_deg = o.vertical_correction_deg.value_or(info.vertical_correction_deg);
  const double deskew_scale = o.deskew_scale.value_or(info.motion_compensated ? 0.0 : 1.0);
  const double period_s = info.sweep_period_s > 0 ? info.sweep_period_s : 0.1;

  std::vector<Eigen::Vector3d> points;
  std::vector<std::uint32_t> sweep;
  const auto load_stamp = [&](std::size_t k) { return loader->load(k).stamp_s; };
  for (std::size_t k = o.from; k <= to; ++k) {
    const Frame frame = loader->load(k);
    std::vector<Eigen::Vector3d> p;
    std::vector<double> t;
    const double r2_min = o.min_range_m * o.min_range_m;
    const double r2_max = o.max_range_m * o.max_range_m;
    for (std::size_t i = 0; i < frame.cloud.size(); i += o.point_stride) {
      const Eigen::Vector3d q = frame.cloud.xyz[i].cast<double>();
      const double r2 = q.squaredNorm();
      if (r2 < r2_min || r2 > r2_max) continue;
      p.push_back(q);
      if (frame.cloud.has_time()) t.push_back(static_cast<double>(frame.cloud.time_s[i]));
    }
    p = apply_vertical_angle_correction(p, correction_deg);
    if (deskew_scale != 0.0 && poses.size() >= 2) {
      // The frame's own estimated motion (frame 0 takes that of step 0 -> 1), per second.
      const std::size_t s = std::max<std::size_t>(k, 1);
      double dt = (s == k ? frame.stamp_s : load_stamp(s)) - load_stamp(s - 1);
      if (!(dt > 0)) dt = period_s;
      const Eigen::Matrix<double, 6, 1> twist =
          se3_log(poses[s - 1].inverse() * poses[s]) / dt * deskew_scale;
      if (t.empty()) t = azimuth_point_times(p, period_s, SpinDirection::kClockwise, info.azimuth_zero_time_s);
      p = deskew_points(p, t, twist);
    }
    for (const auto& q : p) {
      points.push_back(poses[k] * q);
      sweep.push_back(static_cast<std::uint32_t>(k));
    }
  }
  MapCrispnessConfig config;
  config.radius_m = o.radius_m;
  const MapCrispness m = map_crispness(points, sweep, config);
  if (!o.json.empty()) {
    nlohmann::json j;
    j["from_frame"] = o.from;
    j["to_frame"] = to;
    j["vertical_correction_deg"] = correction_deg;
    j["deskew_scale"] = deskew_scale;
    j["num_points"] = m.num_points;
    j["num_neighborhoods"] = m.num_neighborhoods;
    j["mean_thickness_m"] = m.mean_thickness_m;
    j["median_thickness_m"] = m.median_thickness_m;
    j["mean_map_entropy"] = m.mean_map_entropy;
    write_file_atomic(o.json, dump_json(j, 2) + "\n");
  }
  std::cout << "frames " << o.from << ".." << to << ", correction " << correction_deg
            << " deg, deskew x" << deskew_scale << ": " << m.report();
  return kExitOk;
}

}  // namespace snow::app
