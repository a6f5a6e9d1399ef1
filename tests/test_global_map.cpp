// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Global map export (GlobalMapBuilder) and localisation in a prior map (LidarOdometry::set_prior_map)
// on the ray-cast street of odometry_test_scene.hpp, against its geometry and ground truth.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <set>
#include <tuple>

#include <gtest/gtest.h>

#include "odometry_test_scene.hpp"
#include "snow/error.hpp"
#include "snow/global_map.hpp"
#include "snow/odometry.hpp"
#include "snow/trajectory_eval.hpp"
#include "snow/voxel_map.hpp"

namespace {

using Poses = std::vector<Eigen::Isometry3d>;
using snow::test::EgoMotion;
using snow::test::Scene;

constexpr double kPeriod = 0.1;
constexpr int kFrames = 40;

// A nearly straight drive down the street (x from 0 to ~40 m) so that a second pass can run
// over the same stretch backwards. 32 beams keep the ray casting cheap.
EgoMotion drive() {
  EgoMotion ego;
  ego.speed_mps = 10.0;
  ego.speed_swing_mps = 3.0;
  ego.yaw_rate_rps = 0.02;
  return ego;
}

snow::test::LidarModel lidar() {
  snow::test::LidarModel l;
  l.beams = 32;
  return l;
}

struct Pass {
  std::vector<snow::PointCloud> clouds;  // motion-compensated sweeps
  Poses gt;  // T_map_lidar, map = the LiDAR frame of the first pass at ego time 0
};

// Pass 1: forward, ego times 0, 0.1, ... Pass 2: the same street backwards, half a frame off
// (ego times 3.85, 3.75, ...), other range noise.
const Pass& pass(bool second) {
  static const auto make = [](bool reversed) {
    Pass p;
    const Scene scene = snow::test::make_street_scene();
    const EgoMotion ego = drive();
    std::mt19937 rng(reversed ? 41 : 40);
    const Eigen::Isometry3d T_map_world = ego.T_world_lidar(0.0).inverse();
    for (int i = 0; i < kFrames; ++i) {
      const double t = reversed ? (kFrames - 1) * kPeriod - 0.05 - i * kPeriod : i * kPeriod;
      p.clouds.push_back(snow::test::simulate_sweep(scene, ego, lidar(), t, false, rng));
      p.gt.push_back(T_map_world * ego.T_world_lidar(t));
    }
    return p;
  };
  if (second) {
    static const Pass backwards = make(true);
    return backwards;
  }
  static const Pass forwards = make(false);
  return forwards;
}

snow::OdometryConfig config() {
  snow::OdometryConfig c;
  c.num_threads = 1;
  c.deskew = false;  // the sweeps are motion-compensated (as KITTI odometry)
  return c;
}

std::vector<Eigen::Vector3d> to_double(const std::vector<Eigen::Vector3f>& v) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(v.size());
  for (const auto& p : v) out.push_back(p.cast<double>());
  return out;
}

// Runs the odometry over pass 1 feeding a GlobalMapBuilder; returns the final poses.
Poses run_with_map(snow::GlobalMapBuilder& builder,
                   std::vector<std::vector<Eigen::Vector3d>>* frame_points = nullptr,
                   snow::GlobalMapBuilder* second_builder = nullptr) {
  const Pass& p = pass(false);
  snow::LidarOdometry odo(config());
  for (int i = 0; i < kFrames; ++i) {
    const auto r = odo.register_frame(p.clouds[static_cast<std::size_t>(i)], i * kPeriod);
    builder.add_odometry_frame(odo, r, r.T_world_lidar);
    if (second_builder != nullptr) second_builder->add_odometry_frame(odo, r, r.T_world_lidar);
    if (frame_points == nullptr) continue;
    if (r.revised_poses > 0) {
      *frame_points = odo.revised_frame_points();
    } else {
      frame_points->push_back(odo.last_frame_points());
    }
  }
  return odo.poses();
}

// Distance from `p` (scene world) to the nearest surface of the scene: ground, box faces, pole
// sides.
double surface_distance(const Scene& s, const Eigen::Vector3d& p) {
  double best = std::abs(p.z() - s.ground_z_m);
  for (const auto& b : s.boxes) {
    const Eigen::Vector3d out = (b.lo - p).cwiseMax(p - b.hi).cwiseMax(0.0);
    double d = out.norm();
    if (d == 0) d = (p - b.lo).cwiseMin(b.hi - p).minCoeff();  // inside: nearest face
    best = std::min(best, d);
  }
  for (const auto& c : s.poles) {
    const double radial = std::abs((p.head<2>() - c.xy).norm() - c.radius_m);
    const double above = std::max(0.0, p.z() - (s.ground_z_m + c.height_m));
    best = std::min(best, std::hypot(radial, above));
  }
  return best;
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
}

std::tuple<long, long, long> key_of(const Eigen::Vector3f& p, double voxel_m) {
  const Eigen::Vector3d s = p.cast<double>() / voxel_m;
  return {std::lround(std::floor(s.x())), std::lround(std::floor(s.y())), std::lround(std::floor(s.z()))};
}

TEST(GlobalMap, ExportIsTheFirstPointPerVoxelOfAllFramesWithTheFinalPoses) {
  snow::GlobalMapBuilder builder;  // 0.2 m
  snow::GlobalMapBuilder coarse(snow::GlobalMapConfig{0.5});
  std::vector<std::vector<Eigen::Vector3d>> frames;
  const Poses poses = run_with_map(builder, &frames, &coarse);
  ASSERT_EQ(frames.size(), static_cast<std::size_t>(kFrames));
  EXPECT_EQ(builder.num_pending_frames(), 0U);
  const snow::PointCloud map = builder.map(poses);
  // Oracle: every frame's points (as stored, float) with the final poses, in frame order,
  // downsampled to the first point per voxel.
  std::vector<Eigen::Vector3d> all;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    for (const auto& q : frames[k]) all.push_back(poses[k] * q.cast<float>().cast<double>());
  }
  const auto expected = snow::voxel_downsample(all, 0.2);
  ASSERT_EQ(map.size(), expected.size());
  for (std::size_t i = 0; i < map.size(); ++i) {
    ASSERT_EQ(map.xyz[i], expected[i].cast<float>()) << i;
  }
  // One point per voxel; the cap bounds the count by the occupied voxels, far below the input.
  std::set<std::tuple<long, long, long>> keys;
  for (const auto& q : map.xyz) keys.insert(key_of(q, 0.2));
  EXPECT_EQ(keys.size(), map.size());
  EXPECT_LT(map.size(), all.size() / 2);
  EXPECT_EQ(builder.num_points(), map.size());  // no revision after the start-up: nothing dropped
  EXPECT_LT(coarse.map(poses).size(), map.size() / 2);
}

TEST(GlobalMap, ExportedMapLiesOnTheSceneSurfaces) {
  snow::GlobalMapBuilder builder;
  std::vector<std::vector<Eigen::Vector3d>> frames;
  const Poses poses = run_with_map(builder, &frames);
  const snow::PointCloud map = builder.map(poses);
  ASSERT_GT(map.size(), 10000U);
  const Scene scene = snow::test::make_street_scene();
  const Eigen::Isometry3d T_world_map = drive().T_world_lidar(0.0);
  std::vector<double> d;
  for (const auto& q : map.xyz) d.push_back(surface_distance(scene, T_world_map * q.cast<double>()));
  // Most points are near the sensor, where the pose errors (2-8 cm, 0.1-0.26 deg on this x-poor
  // street) move them little: median 1.9 cm, 90 % 7 cm measured.
  EXPECT_LT(percentile(d, 0.5), 0.03);
  EXPECT_LT(percentile(d, 0.9), 0.10);
  // Every point a frame contributed lies within its own bound: a pose error E = T_gt^-1 T_est
  // moves a point q (LiDAR frame) by |E q - q| <= |t_E| + angle(E) |q|, plus 5 sigma of range
  // noise.
  const Pass& p = pass(false);
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const Eigen::Isometry3d E = p.gt[k].inverse() * poses[k];
    const double angle = Eigen::AngleAxisd(E.rotation()).angle();
    for (const auto& q : frames[k]) {
      const double bound = E.translation().norm() + angle * q.norm() + 0.05;
      ASSERT_LE(surface_distance(scene, T_world_map * poses[k] * q), bound) << k;
    }
  }
  // With the ground-truth poses the map is as exact as the measurements: 99.9 % within 5 sigma.
  snow::GlobalMapBuilder exact;
  for (int i = 0; i < kFrames; ++i) {
    const auto k = static_cast<std::size_t>(i);
    exact.add_frame(k, to_double(p.clouds[k].xyz), p.gt[k]);
  }
  d.clear();
  for (const auto& q : exact.map(p.gt).xyz) d.push_back(surface_distance(scene, T_world_map * q.cast<double>()));
  EXPECT_LT(percentile(d, 0.999), 0.05);
}

TEST(GlobalMap, MemoryGrowsWithTheVoxelsNotTheFrames) {
  // A second lap over the same place (the same sweeps from the same poses, as new frames) adds
  // no point: what is kept is bounded by the occupied voxels.
  const Pass& p = pass(false);
  snow::GlobalMapBuilder b;
  Poses poses;
  std::size_t after_first_lap = 0;
  for (int lap = 0; lap < 2; ++lap) {
    for (int i = 0; i < kFrames; ++i) {
      const auto k = static_cast<std::size_t>(i);
      b.add_frame(poses.size(), to_double(p.clouds[k].xyz), p.gt[k]);
      poses.push_back(p.gt[k]);
    }
    if (lap == 0) after_first_lap = b.num_points();
  }
  EXPECT_GT(after_first_lap, 10000U);
  EXPECT_EQ(b.num_points(), after_first_lap);
  const snow::PointCloud twice = b.map(poses);
  EXPECT_EQ(twice.size(), after_first_lap);
  // The map of both laps is the map of the first lap alone.
  snow::GlobalMapBuilder one_lap;
  for (int i = 0; i < kFrames; ++i) {
    const auto k = static_cast<std::size_t>(i);
    one_lap.add_frame(k, to_double(p.clouds[k].xyz), p.gt[k]);
  }
  EXPECT_EQ(twice.xyz, one_lap.map(p.gt).xyz);
}

TEST(GlobalMap, HoldsStartUpFramesUntilTheRefinementRevisesThem) {
  const Pass& p = pass(false);
  snow::OdometryConfig cfg = config();
  cfg.startup_refine_frames = 4;
  snow::LidarOdometry odo(cfg);
  snow::GlobalMapBuilder builder;
  for (int i = 0; i < 6; ++i) {
    const auto r = odo.register_frame(p.clouds[static_cast<std::size_t>(i)], i * kPeriod);
    EXPECT_EQ(r.revised_poses > 0, i == 4) << i;
    EXPECT_EQ(odo.revised_frame_points().size(), i == 4 ? 5U : 0U) << i;
    builder.add_odometry_frame(odo, r, r.T_world_lidar);
    EXPECT_EQ(builder.num_pending_frames(), i < 4 ? static_cast<std::size_t>(i) + 1 : 0U) << i;
    if (i == 3) {  // a map may be asked for while frames wait: they are included
      EXPECT_GT(builder.map(odo.poses()).size(), 1000U);
    }
  }
  EXPECT_THROW(std::ignore = builder.map(Poses(3)), std::invalid_argument);
  EXPECT_THROW(builder.add_frame(2, {}, Eigen::Isometry3d::Identity()), std::invalid_argument);
  EXPECT_THROW(snow::GlobalMapBuilder(snow::GlobalMapConfig{0.0}), snow::ConfigError);
  // Non-finite points are skipped and counted.
  snow::GlobalMapBuilder b;
  b.add_frame(0, {Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(std::nan(""), 0, 0), Eigen::Vector3d(1e12, 0, 0)},
              Eigen::Isometry3d::Identity());
  EXPECT_EQ(b.num_points(), 1U);
  EXPECT_EQ(b.num_skipped_points(), 2U);
}

TEST(GlobalMap, PlacesPointsWithTheFinalPosesNotTheProvisionalOnes) {
  // Two frames seeing the same two points; frame 1's provisional pose is 1 m off (as before a
  // loop closure). Provisionally its points fall into other voxels and are kept; with the final
  // (corrected) poses they coincide with frame 0's and the first in frame order wins.
  const std::vector<Eigen::Vector3d> pts = {Eigen::Vector3d(5.05, 0.05, 0.05), Eigen::Vector3d(7.05, 1.05, 0.05)};
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.translation() = Eigen::Vector3d(1.0, 0, 0);
  snow::GlobalMapBuilder b;
  b.add_frame(0, pts, Eigen::Isometry3d::Identity());
  b.add_frame(1, pts, off);
  EXPECT_EQ(b.num_points(), 4U);
  const Poses final_poses(2, Eigen::Isometry3d::Identity());
  const snow::PointCloud m = b.map(final_poses);
  ASSERT_EQ(m.size(), 2U);
  EXPECT_EQ(m.xyz[0], pts[0].cast<float>());
  EXPECT_EQ(m.xyz[1], pts[1].cast<float>());
  // Moving a frame with its final pose moves exactly its points.
  Poses moved = final_poses;
  moved[1].translation() = Eigen::Vector3d(0, 10, 0);
  const snow::PointCloud m2 = b.map(moved);
  ASSERT_EQ(m2.size(), 4U);
  EXPECT_EQ(m2.xyz[2], (pts[0] + Eigen::Vector3d(0, 10, 0)).cast<float>());
}

struct Errors {
  double rms_m = 0;          // of |t_est - t_gt|, map frame, no alignment
  double final_m = 0;
  double first_third_max_m = 0;
  double last_third_max_m = 0;
};

Errors absolute_errors(const Poses& gt, const Poses& est) {
  Errors e;
  const std::size_t n = gt.size();
  for (std::size_t i = 0; i < n; ++i) {
    const double d = (est[i].translation() - gt[i].translation()).norm();
    e.rms_m += d * d;
    if (i < n / 3) e.first_third_max_m = std::max(e.first_third_max_m, d);
    if (i >= n - n / 3) e.last_third_max_m = std::max(e.last_third_max_m, d);
  }
  e.rms_m = std::sqrt(e.rms_m / static_cast<double>(n));
  e.final_m = (est.back().translation() - gt.back().translation()).norm();
  return e;
}

Poses localise(const std::vector<Eigen::Vector3d>& map_points, const Eigen::Isometry3d& T_map_lidar0) {
  const Pass& p = pass(true);
  snow::LidarOdometry odo(config());
  odo.set_prior_map(map_points, T_map_lidar0);
  for (int i = 0; i < kFrames; ++i) {
    const auto r = odo.register_frame(p.clouds[static_cast<std::size_t>(i)], i * kPeriod);
    // The map covers the whole pass: every frame is localised (failure detection, fallback and
    // search never engage, so the poses are those of plain prior-map registration).
    EXPECT_EQ(r.localisation, snow::LocalisationState::kLocalised) << i;
    EXPECT_GT(r.map_coverage, 0.9) << i;
  }
  return odo.poses();
}

// Start 0.5 m / 0.4 m / 0.1 m and 3 deg of yaw off the true pose of the second pass's frame 0.
Eigen::Isometry3d offset_start() {
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.translation() = Eigen::Vector3d(0.5, -0.4, 0.1);
  offset.linear() = Eigen::AngleAxisd(3.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return pass(true).gt.front() * offset;
}

TEST(PriorMapLocalisation, ReversedPassInAGroundTruthMapHasNoDrift) {
  const Pass& first = pass(false);
  snow::GlobalMapBuilder builder;
  for (int i = 0; i < kFrames; ++i) {
    const auto k = static_cast<std::size_t>(i);
    builder.add_frame(k, to_double(first.clouds[k].xyz), first.gt[k]);
  }
  const Poses est = localise(to_double(builder.map(first.gt).xyz), offset_start());
  const Errors e = absolute_errors(pass(true).gt, est);
  // The map is exact up to the 1 cm range noise and its 0.2 m sampling; plane-aware ICP over
  // ~2k source points averages that out: 2 cm everywhere, from the first frame (the 0.64 m,
  // 3 deg start offset is removed by frame 0's registration) to the last.
  EXPECT_LT(e.rms_m, 0.02) << e.final_m;
  EXPECT_LT(e.final_m, 0.02);
  EXPECT_LT(e.last_third_max_m, e.first_third_max_m + 0.01);
  // Plain odometry over the same pass (re-anchored at the true first pose) drifts instead.
  snow::LidarOdometry odo(config());
  const Pass& second = pass(true);
  for (int i = 0; i < kFrames; ++i) odo.register_frame(second.clouds[static_cast<std::size_t>(i)], i * kPeriod);
  Poses plain = odo.poses();
  for (auto& P : plain) P = second.gt.front() * P;
  const Errors o = absolute_errors(second.gt, plain);
  EXPECT_LT(e.final_m, o.final_m) << "localised " << e.final_m << " m, odometry " << o.final_m << " m";
}

TEST(PriorMapLocalisation, ReversedPassInTheExportedMapStaysWithinTheMapError) {
  snow::GlobalMapBuilder builder;
  const Poses poses = run_with_map(builder);
  double map_pose_error_m = 0;  // the exported map is as wrong as the poses that placed it
  for (int i = 0; i < kFrames; ++i) {
    const auto k = static_cast<std::size_t>(i);
    map_pose_error_m = std::max(map_pose_error_m, (poses[k].translation() - pass(false).gt[k].translation()).norm());
  }
  const Poses est = localise(to_double(builder.map(poses).xyz), offset_start());
  const Errors e = absolute_errors(pass(true).gt, est);
  // Bound: the map's own worst pose error plus the 2 cm of localisation in an exact map.
  EXPECT_LT(e.rms_m, map_pose_error_m + 0.02) << map_pose_error_m;
  EXPECT_LT(e.final_m, map_pose_error_m + 0.02) << map_pose_error_m;
  EXPECT_LT(e.last_third_max_m, e.first_third_max_m + map_pose_error_m + 0.01);
  // Deterministic: the same map and start give the same poses.
  const Poses again = localise(to_double(builder.map(poses).xyz), offset_start());
  for (std::size_t i = 0; i < est.size(); ++i) EXPECT_TRUE(est[i].isApprox(again[i], 0.0)) << i;
}

TEST(PriorMapLocalisation, RejectsMisuseAndResetForgetsTheMap) {
  snow::LidarOdometry odo(config());
  EXPECT_THROW(odo.set_prior_map({}, Eigen::Isometry3d::Identity()), std::invalid_argument);
  odo.set_prior_map({Eigen::Vector3d(1, 0, 0)}, Eigen::Isometry3d::Identity());
  EXPECT_TRUE(odo.has_prior_map());
  odo.register_frame(pass(false).clouds.front(), 0.0);
  EXPECT_THROW(odo.set_prior_map({Eigen::Vector3d(1, 0, 0)}, Eigen::Isometry3d::Identity()),
               std::invalid_argument);
  odo.reset();
  EXPECT_FALSE(odo.has_prior_map());
  EXPECT_TRUE(odo.local_map().empty());
}

}  // namespace
