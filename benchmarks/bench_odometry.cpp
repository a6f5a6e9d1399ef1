// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// LidarOdometry on the 50 shared KITTI 00 scans (held in memory; reading is not timed), libsnow's
// default config as snow_odometry runs it on KITTI odometry (no deskew: the scans are already
// motion-compensated), the same without the degeneracy analysis and oscillation damping
// (plaingn, the previous default), the same with deskewing forced on, and the KISS-ICP config, 1 and 2 threads. Counters: ms per frame (whole
// register_frame and per stage, mean over the 50 frames), ICP iterations per frame, and accuracy
// (camera frame, as the anchor figures): ATE / final error over 0-49 and 15-49 (re-anchored).
// Global relocalisation in the 0.2 m map of the 50 frames (BM_Relocalisation*): the map's
// structure grid, the place search of one sweep, and frame 0 of a localisation that starts
// 30 m and 180 deg off (search plus the candidates' ICP), with the best peak's error.
//   build/bin/bench_odometry --benchmark_repetitions=5 --benchmark_report_aggregates_only=false
// The data folder is $SNOW_DATA_DIR or <source>/../shared/data.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>

#include "detail/bev_correlation.hpp"
#include "snow/global_map.hpp"
#include "snow/io.hpp"
#include "snow/odometry.hpp"
#include "snow/trajectory_eval.hpp"

namespace {

std::filesystem::path data_dir() {
  if (const char* env = std::getenv("SNOW_DATA_DIR")) return env;
  return std::filesystem::path(SNOW_SOURCE_DIR) / ".." / "shared" / "data";
}

struct KittiData {
  std::vector<snow::PointCloud> clouds;
  std::vector<double> stamps_s;
  snow::KittiGroundTruth gt;
  bool motion_compensated = false;  // the loader's SequenceInfo (true for the odometry release)
  std::string error;
};

const KittiData& kitti() {
  static const KittiData data = [] {
    KittiData d;
    try {
      const auto root = data_dir() / "kitti-odometry";
      auto loader = snow::open_dataloader("kitti", root, "00");
      d.motion_compensated = loader->info().motion_compensated;
      for (std::size_t i = 0; i < loader->size(); ++i) {
        snow::Frame f = loader->load(i);
        d.clouds.push_back(std::move(f.cloud));
        d.stamps_s.push_back(f.stamp_s);
      }
      d.gt = snow::read_kitti_ground_truth(root / "poses" / "00.txt",
                                           root / "sequences" / "00" / "calib.txt");
    } catch (const std::exception& e) {
      d.error = e.what();
    }
    return d;
  }();
  return data;
}

enum class Mode {
  kDefault,        // libsnow's default as snow_odometry runs it: no deskew of compensated scans
  kDefaultDeskew,  // the same, but deskewing the (already compensated) scans again
  kKiss,           // OdometryConfig::kiss_icp()
  kDefaultPlainGn, // kDefault without the degeneracy analysis and damping (the previous default)
};

void run(benchmark::State& state, Mode mode, int threads) {
  const KittiData& data = kitti();
  if (!data.error.empty()) {
    state.SkipWithError(data.error.c_str());
    return;
  }
  snow::OdometryConfig cfg = mode == Mode::kKiss ? snow::OdometryConfig::kiss_icp() : snow::OdometryConfig{};
  cfg.vertical_correction_deg = 0.205;  // KISS-ICP's KITTI loader correction
  if (mode == Mode::kDefault || mode == Mode::kDefaultPlainGn) cfg.deskew = !data.motion_compensated;  // as snow_odometry does
  if (mode == Mode::kDefaultPlainGn) {
    cfg.degeneracy_threshold = 0;
    cfg.damp_oscillation = false;
  }
  cfg.num_threads = threads;
  const auto n = static_cast<double>(data.clouds.size());
  snow::OdometryStageTimes sum;
  double iterations = 0;
  std::vector<Eigen::Isometry3d> poses;
  for (auto _ : state) {
    snow::LidarOdometry odometry(cfg);
    sum = {};
    iterations = 0;
    for (std::size_t i = 0; i < data.clouds.size(); ++i) {
      const auto r = odometry.register_frame(data.clouds[i], data.stamps_s[i]);
      sum.preprocess_ms += r.timings.preprocess_ms;
      sum.downsample_ms += r.timings.downsample_ms;
      sum.deskew_ms += r.timings.deskew_ms;
      sum.icp_ms += r.timings.icp_ms;
      sum.map_update_ms += r.timings.map_update_ms;
      sum.total_ms += r.timings.total_ms;
      iterations += r.icp_iterations;
    }
    poses = odometry.poses();
    benchmark::DoNotOptimize(poses.data());
  }
  state.counters["ms_per_frame"] = sum.total_ms / n;
  state.counters["preprocess_ms"] = sum.preprocess_ms / n;
  state.counters["downsample_ms"] = sum.downsample_ms / n;
  state.counters["deskew_ms"] = sum.deskew_ms / n;
  state.counters["icp_ms"] = sum.icp_ms / n;
  state.counters["map_update_ms"] = sum.map_update_ms / n;
  state.counters["icp_iters"] = iterations / (n - 1);
  const auto est_cam = snow::change_pose_frame(poses, data.gt.T_cam0_lidar);
  std::vector<Eigen::Isometry3d> gt(data.gt.T_world_cam0.begin(),
                                    data.gt.T_world_cam0.begin() + static_cast<std::ptrdiff_t>(poses.size()));
  const auto full = snow::evaluate_trajectory(gt, est_cam);
  snow::TrajectoryEvalOptions from15;
  from15.from_frame = 15;
  const auto late = snow::evaluate_trajectory(gt, est_cam, from15);
  state.counters["ate_0_49_m"] = full.ate_rmse_m;
  state.counters["final_0_49_m"] = full.final_error_m;
  state.counters["ate_15_49_m"] = late.ate_rmse_m;
  state.counters["final_15_49_m"] = late.final_error_m;
}

// KITTI odometry config as snow_odometry runs it on the odometry release.
snow::OdometryConfig kitti_config(const KittiData& data) {
  snow::OdometryConfig cfg;
  cfg.vertical_correction_deg = 0.205;
  cfg.deskew = !data.motion_compensated;
  cfg.num_threads = 1;
  return cfg;
}

// The prior map: the 50 frames' odometry, exported as snow_odometry --map does (0.2 m voxels).
struct PriorMap {
  std::vector<Eigen::Vector3d> points;
  std::vector<Eigen::Isometry3d> poses;  // the odometry's, = the map frame
};

const PriorMap& prior_map() {
  static const PriorMap map = [] {
    PriorMap m;
    const KittiData& data = kitti();
    if (!data.error.empty()) return m;
    snow::LidarOdometry odometry(kitti_config(data));
    snow::GlobalMapBuilder builder;
    for (std::size_t i = 0; i < data.clouds.size(); ++i) {
      const auto r = odometry.register_frame(data.clouds[i], data.stamps_s[i]);
      builder.add_odometry_frame(odometry, r, r.T_world_lidar);
    }
    m.poses = odometry.poses();
    for (const auto& q : builder.map(m.poses).xyz) m.points.push_back(q.cast<double>());
    return m;
  }();
  return map;
}

void BM_RelocalisationMapGrid(benchmark::State& state) {
  const PriorMap& map = prior_map();
  if (map.points.empty()) {
    state.SkipWithError(kitti().error.c_str());
    return;
  }
  snow::detail::BevMap grid;
  for (auto _ : state) {
    grid = snow::detail::make_bev_map(map.points, 50.0, {});
    benchmark::DoNotOptimize(grid.fine.grid.data);
  }
  state.counters["map_points"] = static_cast<double>(map.points.size());
  state.counters["grid_cells"] = static_cast<double>(grid.fine.grid.total());
}

void BM_RelocalisationPlaceSearch(benchmark::State& state) {
  const PriorMap& map = prior_map();
  if (map.points.empty()) {
    state.SkipWithError(kitti().error.c_str());
    return;
  }
  const auto frame = static_cast<std::size_t>(state.range(0));
  const snow::detail::BevMap grid = snow::detail::make_bev_map(map.points, 50.0, {});
  std::vector<Eigen::Vector3d> sweep;
  for (const auto& q : kitti().clouds[frame].xyz) sweep.push_back(q.cast<double>());
  std::vector<snow::detail::BevPeak> peaks;
  for (auto _ : state) {
    peaks = snow::detail::search_bev(grid, sweep, 50.0, 3, {});
    benchmark::DoNotOptimize(peaks.data());
  }
  if (peaks.empty()) {
    state.SkipWithError("no peak");
    return;
  }
  const Eigen::Isometry3d& T = map.poses[frame];
  state.counters["best_error_m"] = std::hypot(peaks[0].x_m - T.translation().x(), peaks[0].y_m - T.translation().y());
  state.counters["best_yaw_error_deg"] =
      std::abs(std::remainder(peaks[0].yaw_rad - std::atan2(T.linear()(1, 0), T.linear()(0, 0)), 2 * M_PI)) * 180 / M_PI;
  state.counters["best_score"] = peaks[0].score;
  state.counters["second_score"] = peaks.size() > 1 ? peaks[1].score : 0.0;
}

void BM_RelocalisationFrame0(benchmark::State& state) {
  const PriorMap& map = prior_map();
  if (map.points.empty()) {
    state.SkipWithError(kitti().error.c_str());
    return;
  }
  Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
  start.translation().x() = 30.0;
  start.linear() = Eigen::AngleAxisd(M_PI, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  snow::OdometryFrameResult r;
  for (auto _ : state) {
    snow::LidarOdometry odometry(kitti_config(kitti()));
    odometry.set_prior_map(map.points, start);
    r = odometry.register_frame(kitti().clouds[0], kitti().stamps_s[0]);
    benchmark::DoNotOptimize(r.T_world_lidar.data());
  }
  if (!r.relocalised) {
    state.SkipWithError("frame 0 was not relocalised");
    return;
  }
  state.counters["frame_ms"] = r.timings.total_ms;
  state.counters["relocalise_ms"] = r.timings.relocalise_ms;
  state.counters["search_ms"] = r.timings.relocalise_search_ms;
  state.counters["error_m"] = (r.T_world_lidar.translation() - map.poses[0].translation()).norm();
}

void BM_OdometryKitti_libsnow(benchmark::State& state) { run(state, Mode::kDefault, static_cast<int>(state.range(0))); }
void BM_OdometryKitti_libsnow_plaingn(benchmark::State& state) { run(state, Mode::kDefaultPlainGn, static_cast<int>(state.range(0))); }
void BM_OdometryKitti_libsnow_deskew(benchmark::State& state) { run(state, Mode::kDefaultDeskew, static_cast<int>(state.range(0))); }
void BM_OdometryKitti_kissconfig(benchmark::State& state) { run(state, Mode::kKiss, static_cast<int>(state.range(0))); }

BENCHMARK(BM_OdometryKitti_libsnow)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_OdometryKitti_libsnow_plaingn)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_OdometryKitti_libsnow_deskew)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_OdometryKitti_kissconfig)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK(BM_RelocalisationMapGrid)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RelocalisationPlaceSearch)->ArgName("frame")->Arg(0)->Arg(25)->Arg(49)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_RelocalisationFrame0)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
