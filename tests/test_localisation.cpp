// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Localisation in a prior map that covers only part of the drive (LidarOdometry::set_prior_map):
// per-frame state, live-map fallback outside the map's coverage, re-entry, and failure detection
// of a start outside the ICP basin, on the ray-cast street of odometry_test_scene.hpp.
#include <algorithm>
#include <array>
#include <cmath>
#include <filesystem>
#include <functional>
#include <limits>
#include <numbers>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "odometry_test_scene.hpp"
#include "snow/error.hpp"
#include "snow/global_map.hpp"
#include "snow/io.hpp"
#include "snow/log.hpp"
#include "snow/odometry.hpp"
#include "snow/trajectory_eval.hpp"
#include "support/test_support.hpp"

namespace {

using Poses = std::vector<Eigen::Isometry3d>;
using snow::LocalisationState;

constexpr double kPeriod = 0.1;
constexpr int kFrames = 60;

// 20 m/s (+-3) down the street: x from 0 to ~120 m in 60 frames. A 30 m sensor range makes the
// coverage of a sweep follow the map's extent closely.
snow::test::EgoMotion drive() {
  snow::test::EgoMotion ego;
  ego.speed_mps = 20.0;
  ego.speed_swing_mps = 3.0;
  ego.yaw_rate_rps = 0.01;
  return ego;
}

snow::test::LidarModel lidar() {
  snow::test::LidarModel l;
  l.beams = 32;
  l.azimuth_steps = 720;
  l.max_range_m = 30;
  return l;
}

struct Pass {
  std::vector<snow::PointCloud> clouds;  // motion-compensated sweeps
  Poses gt;  // T_map_lidar, map = the LiDAR frame at ego time 0
};

// The mapping pass (ego times 0, 0.1, ...) and the localised pass (half a frame later, other
// range noise) over the same street.
const Pass& pass(bool mapping) {
  static const auto make = [](bool m) {
    Pass p;
    const snow::test::Scene scene = snow::test::make_street_scene();
    const auto ego = drive();
    std::mt19937 rng(m ? 50 : 51);
    const Eigen::Isometry3d T_map_world = ego.T_world_lidar(0.0).inverse();
    for (int i = 0; i < kFrames; ++i) {
      const double t = i * kPeriod + (m ? 0.0 : 0.05);
      p.clouds.push_back(snow::test::simulate_sweep(scene, ego, lidar(), t, false, rng));
      p.gt.push_back(T_map_world * ego.T_world_lidar(t));
    }
    return p;
  };
  if (mapping) {
    static const Pass map_pass = make(true);
    return map_pass;
  }
  static const Pass loc_pass = make(false);
  return loc_pass;
}

snow::OdometryConfig config(int threads = 1) {
  snow::OdometryConfig c;
  c.num_threads = threads;
  c.deskew = false;  // the sweeps are motion-compensated (as KITTI odometry)
  return c;
}

// The map: every mapping sweep placed with its ground-truth pose (0.2 m voxels), keeping the
// points for which `keep` (map-frame x) is true.
std::vector<Eigen::Vector3d> map_points(const std::function<bool(double)>& keep) {
  const Pass& p = pass(true);
  snow::GlobalMapBuilder builder;
  for (std::size_t k = 0; k < p.clouds.size(); ++k) {
    std::vector<Eigen::Vector3d> pts;
    pts.reserve(p.clouds[k].size());
    for (const auto& q : p.clouds[k].xyz) pts.push_back(q.cast<double>());
    builder.add_frame(k, pts, p.gt[k]);
  }
  std::vector<Eigen::Vector3d> out;
  for (const auto& q : builder.map(p.gt).xyz) {
    if (keep(q.x())) out.push_back(q.cast<double>());
  }
  return out;
}

struct LocRun {
  Poses poses;
  std::vector<snow::OdometryFrameResult> results;
  [[nodiscard]] std::vector<double> errors_m() const {
    std::vector<double> e;
    for (std::size_t i = 0; i < poses.size(); ++i) {
      e.push_back((poses[i].translation() - pass(false).gt[i].translation()).norm());
    }
    return e;
  }
};

LocRun localise(const std::vector<Eigen::Vector3d>& map, const Eigen::Isometry3d& T_map_lidar0,
             const snow::OdometryConfig& cfg = config()) {
  const Pass& p = pass(false);
  snow::LidarOdometry odo(cfg);
  odo.set_prior_map(map, T_map_lidar0);
  LocRun run;
  for (std::size_t i = 0; i < p.clouds.size(); ++i) {
    run.results.push_back(odo.register_frame(p.clouds[i], static_cast<double>(i) * kPeriod));
  }
  run.poses = odo.poses();
  return run;
}

// 0.3 m / -0.2 m and 2 deg of yaw off the true start.
Eigen::Isometry3d near_start() {
  Eigen::Isometry3d offset = Eigen::Isometry3d::Identity();
  offset.translation() = Eigen::Vector3d(0.3, -0.2, 0.05);
  offset.linear() = Eigen::AngleAxisd(2.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  return pass(false).gt.front() * offset;
}

std::string states_of(const LocRun& run) {
  std::string s;
  for (const auto& r : run.results) {
    s += r.localisation == LocalisationState::kLocalised    ? 'L'
         : r.localisation == LocalisationState::kOutsideMap ? 'O'
         : r.localisation == LocalisationState::kLost       ? 'X'
                                                            : '-';
  }
  return s;
}

// Path length along the ground truth from frame `from` to frame `to`.
double path_m(std::size_t from, std::size_t to) {
  double d = 0;
  for (std::size_t i = from + 1; i <= to; ++i) d += (pass(false).gt[i].translation() - pass(false).gt[i - 1].translation()).norm();
  return d;
}

// |estimated step - true step| from frame i-1 to i, metres.
double step_error_m(const Poses& est, std::size_t i) {
  const Poses& gt = pass(false).gt;
  const Eigen::Isometry3d d_est = est[i - 1].inverse() * est[i];
  const Eigen::Isometry3d d_gt = gt[i - 1].inverse() * gt[i];
  return (d_est.translation() - d_gt.translation()).norm();
}

TEST(Localisation, OutsideTheMapFallsBackToTheLiveMapWithoutAJump) {
  // The map covers x < 60 m of the street; the drive goes on to x = 120 m.
  const auto map = map_points([](double x) { return x < 60; });
  const LocRun run = localise(map, near_start());
  const std::string states = states_of(run);
  // One clean transition, no flapping, nothing lost: measured 34 frames localised (to x = 67 m,
  // coverage 0.34 there), then outside (coverage 0.30 falling to 0).
  const std::size_t exit = states.find('O');
  ASSERT_NE(exit, std::string::npos) << states;
  EXPECT_GT(exit, 25U) << states;
  EXPECT_EQ(states, std::string(exit, 'L') + std::string(states.size() - exit, 'O'));
  EXPECT_LT(run.results[exit].map_coverage, 0.3);
  EXPECT_LT(run.results.back().map_coverage, 0.05);
  const auto e = run.errors_m();
  // Localised: at the map's level (exact map; 1-7 cm measured, frame 0 from the start offset).
  for (std::size_t i = 1; i < exit; ++i) EXPECT_LT(e[i], 0.1) << i;
  // No jump at the boundary: the steps into the live map are within the per-step ICP jitter of
  // this x-poor street (up to 9 cm elsewhere in the run; 7 cm measured at the exit), and the
  // error carries on continuously (6.4 -> 4.1 cm measured).
  for (std::size_t i = exit - 1; i <= exit + 1; ++i) EXPECT_LT(step_error_m(run.poses, i), 0.1) << i;
  EXPECT_LT(std::abs(e[exit] - e[exit - 1]), 0.05);
  // Outside: odometry-level drift from the exit on. Bound: the error at the exit plus 1.5 times
  // plain odometry's drift rate on this pass (0.98 % measured) times the distance since; the
  // live-map fallback measured 0.38 m after 52 m (0.6 %).
  snow::LidarOdometry plain(config());
  const Pass& p = pass(false);
  for (std::size_t i = 0; i < p.clouds.size(); ++i) plain.register_frame(p.clouds[i], static_cast<double>(i) * kPeriod);
  const std::size_t last = p.clouds.size() - 1;
  const double plain_rate = ((p.gt.front() * plain.poses().back()).translation() - p.gt.back().translation()).norm() /
                            path_m(0, last);
  EXPECT_GT(plain_rate, 0.002);  // the street is x-poor: odometry drifts measurably
  for (std::size_t i = exit; i <= last; ++i) {
    EXPECT_LT(e[i], e[exit - 1] + 1.5 * plain_rate * path_m(exit - 1, i) + 0.03) << i;
  }
  // Without the fallback the registration slides on the few prior-map points left: with the
  // hard degeneracy threshold alone 7 m off at the end (measured), against 0.38 m; the soft band
  // and the fallback velocity (docs/odometry.md, "Degeneracy-aware ICP") hold the weakly
  // constrained directions near the prediction and bring it to 0.81 m, still twice the fallback's.
  snow::OdometryConfig off = config();
  off.localisation_live_fallback = false;
  const LocRun sliding = localise(map, near_start(), off);
  EXPECT_GT(sliding.errors_m().back(), 1.5 * e.back()) << sliding.errors_m().back() << " vs " << e.back();
  EXPECT_EQ(states_of(sliding).find('X'), std::string::npos);  // flagged outside_map, not lost
  off.degeneracy_soft_threshold = 0;
  off.fallback_velocity_frames = 1;
  const LocRun sliding_hard = localise(map, near_start(), off);
  EXPECT_GT(sliding_hard.errors_m().back(), 5 * e.back()) << sliding_hard.errors_m().back() << " vs " << e.back();
}

// Prior maps often live in a geodetic frame (UTM: x ~ 5e5 m, y ~ 5e6 m, far beyond the voxel
// keys' +-2^20 voxels, which wrap). The same street and start shifted there localise as at the
// origin: the same states, the same poses up to the shift (double precision at 5e6 m).
TEST(Localisation, MapInUtmLikeCoordinatesLocalisesAsAtTheOrigin) {
  const auto map = map_points([](double x) { return x < 60; });
  Eigen::Isometry3d shift = Eigen::Isometry3d::Identity();
  shift.translation() = Eigen::Vector3d(500000.0, 5000000.0, 120.0);
  std::vector<Eigen::Vector3d> far_map;
  for (const auto& q : map) far_map.push_back(shift * q);
  const LocRun here = localise(map, near_start());
  const LocRun there = localise(far_map, shift * near_start());
  EXPECT_EQ(states_of(there), states_of(here));
  ASSERT_EQ(there.poses.size(), here.poses.size());
  for (std::size_t i = 0; i < here.poses.size(); ++i) {
    const Eigen::Isometry3d back = shift.inverse() * there.poses[i];
    EXPECT_LT((back.translation() - here.poses[i].translation()).norm(), 0.01) << i;
    EXPECT_LT(Eigen::AngleAxisd(back.rotation().transpose() * here.poses[i].rotation()).angle(), 1e-3) << i;
  }
  // And the global relocalisation finds a start 26 m and 135 deg off there as at the origin.
  std::vector<Eigen::Vector3d> far_full;
  for (const auto& q : map_points([](double) { return true; })) far_full.push_back(shift * q);
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.translation() = Eigen::Vector3d(-25, 6, 0);
  off.linear() = Eigen::AngleAxisd(135.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const LocRun found = localise(far_full, shift * pass(false).gt.front() * off);
  EXPECT_TRUE(found.results.front().relocalised);
  EXPECT_EQ(states_of(found), std::string(found.poses.size(), 'L'));
  EXPECT_LT(((shift.inverse() * found.poses.front()).translation() - pass(false).gt.front().translation()).norm(), 0.1);
}

TEST(Localisation, ReentryReturnsToTheMapLevelDeterministically) {
  // The map has a 60 m hole (35 < x < 95 m): the drive leaves the map and re-enters it.
  const auto map = map_points([](double x) { return x < 35 || x > 95; });
  const LocRun run = localise(map, near_start());
  const std::string states = states_of(run);
  const std::size_t exit = states.find('O');
  const std::size_t reentry = states.find('L', exit == std::string::npos ? states.size() : exit);
  ASSERT_NE(reentry, std::string::npos) << states;
  // Measured: localised 0-19, outside 20-47 (the sweep's coverage falls to 0 and back to 0.55),
  // localised again from frame 48 (coverage 0.60, hysteresis: left at 0.30).
  EXPECT_EQ(states, std::string(exit, 'L') + std::string(reentry - exit, 'O') +
                        std::string(states.size() - reentry, 'L'));
  EXPECT_GE(run.results[reentry].map_coverage, 0.6);
  const auto e = run.errors_m();
  double map_level_m = 0;  // worst localised error before the hole (frame 0: start offset)
  for (std::size_t i = 1; i < exit; ++i) map_level_m = std::max(map_level_m, e[i]);
  EXPECT_LT(map_level_m, 0.1);
  // The drift accumulated in the hole (0.27 m measured) is removed by the re-entry's
  // registration against the prior map: back within the map level + 2 cm.
  EXPECT_GT(e[reentry - 1], map_level_m + 0.05);
  EXPECT_GT(run.results[reentry].prior_correction_m, 0.1);
  for (std::size_t i = reentry; i < e.size(); ++i) EXPECT_LT(e[i], map_level_m + 0.02) << i;
  // Identical poses and states for another thread count.
  const LocRun two = localise(map, near_start(), config(2));
  EXPECT_EQ(states_of(two), states);
  for (std::size_t i = 0; i < run.poses.size(); ++i) {
    EXPECT_TRUE(run.poses[i].isApprox(two.poses[i], 0.0)) << i;
    EXPECT_EQ(run.results[i].map_coverage, two.results[i].map_coverage) << i;
  }
}

TEST(Localisation, StartOutsideTheBasinIsReportedLostNeverLocalisedWrongly) {
  // 45 deg of yaw off the true start, in a map of the whole street.
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.linear() = Eigen::AngleAxisd(45.0 * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::vector<std::string> warnings;
  snow::set_log_sink([&](snow::LogLevel level, std::string_view msg) {
    if (level == snow::LogLevel::kWarning) warnings.emplace_back(msg);
  });
  // The local search alone (the global relocalisation finds this start at frame 0: next test).
  snow::OdometryConfig local_only = config();
  local_only.localisation_relocalise_interval_frames = 0;
  const LocRun run = localise(map_points([](double) { return true; }), pass(false).gt.front() * off, local_only);
  snow::set_log_sink({});
  const std::string states = states_of(run);
  EXPECT_EQ(run.results.front().localisation, LocalisationState::kLost);
  EXPECT_FALSE(run.results.front().relocalisation_tried);
  // Frame 0's registration lands on the ground and walls (coverage 0.57, plane RMS 0.155 m
  // measured, against 0.955 and 0.041 m for a right start): rejected, as every frame of the
  // search that follows until one fits (frame 23 measured; the wrong ones: coverage up to 0.76,
  // plane RMS from 0.147 m).
  EXPECT_LT(run.results.front().map_coverage, 0.9);
  EXPECT_GT(run.results.front().inlier_plane_rms_m, 0.12);
  EXPECT_GE(states.find('L'), 10U) << states;
  // No silent garbage: a frame reported localised is right.
  const auto e = run.errors_m();
  for (std::size_t i = 0; i < e.size(); ++i) {
    if (run.results[i].localisation == LocalisationState::kLocalised) {
      EXPECT_LT(e[i], 0.1) << i << " " << states;
    }
  }
  // The first localised frame moves the frames before it, dead-reckoned on the live map, into
  // the map frame with the live map's correction: poses() holds them there afterwards.
  const std::size_t found = states.find('L');
  ASSERT_NE(found, std::string::npos);
  EXPECT_EQ(run.results[found].revised_poses, found);
  // Measured: frames 2-22 within 0.03-0.30 m (before, in the frame of the 45 deg guess: up to
  // 30 m off); frames 0 and 1 2.9 and 1.3 m, the live odometry's first step from the identity
  // prediction at 20 m/s in this x-poor street.
  for (std::size_t i = 2; i < found; ++i) EXPECT_LT(e[i], 0.4) << i;
  ASSERT_FALSE(warnings.empty());
  EXPECT_NE(warnings.front().find("frame 0 lost"), std::string::npos) << warnings.front();
  // A tighter RMS gate rejects even frame 0 of a right start.
  snow::OdometryConfig strict = local_only;
  strict.localisation_max_plane_rms_m = 0.01;
  const LocRun rejected = localise(map_points([](double) { return true; }), near_start(), strict);
  EXPECT_EQ(rejected.results.front().localisation, LocalisationState::kLost);
}

// A start anywhere in the map, facing anywhere: the global relocalisation (BEV structure
// correlation over all yaws, then the wide-gate ICP) places frame 0, where the local search
// from the given pose finds 45 deg only at frame 23 and 90 deg or 12 m never (docs/odometry.md).
TEST(Localisation, GlobalRelocalisationPlacesAnyStartAtFrameZero) {
  const auto map = map_points([](double) { return true; });
  const auto start = [](double dx_m, double dy_m, double yaw_deg) {
    Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
    off.translation() = Eigen::Vector3d(dx_m, dy_m, 0);
    off.linear() = Eigen::AngleAxisd(yaw_deg * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    return pass(false).gt.front() * off;
  };
  const LocRun right = localise(map, near_start());
  EXPECT_FALSE(right.results.front().relocalisation_tried);  // a covered start needs no search
  for (const auto& [dx, dy, yaw] : std::vector<std::array<double, 3>>{{0, 0, 45}, {0, 0, 90}, {0, 0, 180}, {12, 0, 0}, {-25, 6, 135}}) {
    const LocRun run = localise(map, start(dx, dy, yaw));
    const std::string label = "start " + std::to_string(static_cast<int>(dx)) + " m, " + std::to_string(static_cast<int>(dy)) +
                              " m, " + std::to_string(static_cast<int>(yaw)) + " deg";
    EXPECT_TRUE(run.results.front().relocalisation_tried) << label;
    EXPECT_TRUE(run.results.front().relocalised) << label;
    EXPECT_GT(run.results.front().timings.relocalise_ms, 0.0) << label;
    EXPECT_EQ(states_of(run), std::string(run.poses.size(), 'L')) << label;
    const auto e = run.errors_m();
    for (std::size_t i = 0; i < e.size(); ++i) {
      EXPECT_LT(e[i], 0.1) << label << ", frame " << i;
      // From frame 1 on the same run as from a right start (measured: identical after frame 0).
      if (i > 0) {
        EXPECT_LT((run.poses[i].translation() - right.poses[i].translation()).norm(), 0.02) << label << " " << i;
      }
    }
    for (std::size_t i = 1; i < run.results.size(); ++i) EXPECT_FALSE(run.results[i].relocalisation_tried) << label << " " << i;
  }
  // Uniqueness: with the plane-RMS tests loosened to 0.2 m the street seen backwards (coverage
  // 0.71-0.77, plane RMS 0.12-0.14 m measured) fits too, and the attempt is rejected as
  // ambiguous instead of taking the best-scoring place.
  snow::OdometryConfig loose = config();
  loose.localisation_max_plane_rms_m = 0.2;
  loose.localisation_relocalise_max_plane_rms_m = 0.2;
  std::vector<std::string> debug;
  snow::set_log_sink([&](snow::LogLevel, std::string_view msg) { debug.emplace_back(msg); });
  snow::LidarOdometry ambiguous(loose);
  ambiguous.set_prior_map(map, start(0, 0, 90));
  const auto frame0 = ambiguous.register_frame(pass(false).clouds.front(), 0.0);
  snow::set_log_sink({});
  EXPECT_TRUE(frame0.relocalisation_tried);
  EXPECT_FALSE(frame0.relocalised);
  EXPECT_EQ(frame0.localisation, LocalisationState::kLost);
  EXPECT_TRUE(std::any_of(debug.begin(), debug.end(), [](const std::string& m) {
    return m.find("frame 0 global relocalisation failed") != std::string::npos && m.find("(ambiguous)") != std::string::npos;
  }));
  // Deterministic for every thread count.
  const LocRun one = localise(map, start(-25, 6, 135), config(1));
  const LocRun two = localise(map, start(-25, 6, 135), config(2));
  for (std::size_t i = 0; i < one.poses.size(); ++i) EXPECT_TRUE(one.poses[i].isApprox(two.poses[i], 0.0)) << i;
}

// A map whose frame sits 8 m below this drive's (another session's frame, a hill): the 2-D place
// is lifted with the ground-height offset between map and sweep, so the ICP starts at the right
// height; a 90 deg start is placed at frame 0 and tracked at the map's level.
TEST(Localisation, RelocalisationLiftsThePlaceToTheMapsGroundHeight) {
  const Eigen::Vector3d up(0.0, 0.0, 8.0);
  std::vector<Eigen::Vector3d> map = map_points([](double) { return true; });
  for (auto& p : map) p += up;
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.linear() = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const LocRun run = localise(map, pass(false).gt.front() * off);
  EXPECT_TRUE(run.results.front().relocalised);
  EXPECT_EQ(states_of(run), std::string(run.poses.size(), 'L'));
  for (std::size_t i = 0; i < run.poses.size(); ++i) {
    EXPECT_LT((run.poses[i].translation() - (pass(false).gt[i].translation() + up)).norm(), 0.1) << i;
  }
}

// Localised, then the sensor is carried 40 m on (frames 0-19, then 40-59 of the drive): the
// prediction's registration is rejected at the jump and the relocalisation places that very
// frame; the velocity is the prediction's (the jump is not motion), so the run goes on localised.
TEST(Localisation, KidnappedSensorIsRelocalisedAtTheJump) {
  const auto map = map_points([](double) { return true; });
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < 20; ++i) idx.push_back(i);
  for (std::size_t i = 40; i < 60; ++i) idx.push_back(i);
  const auto run_kidnapped = [&](const snow::OdometryConfig& cfg) {
    snow::LidarOdometry odo(cfg);
    odo.set_prior_map(map, near_start());
    std::vector<snow::OdometryFrameResult> results;
    for (std::size_t k = 0; k < idx.size(); ++k) {
      results.push_back(odo.register_frame(pass(false).clouds[idx[k]], static_cast<double>(k) * kPeriod));
    }
    return std::make_pair(odo.poses(), results);
  };
  const auto [poses, results] = run_kidnapped(config());
  for (std::size_t k = 0; k < idx.size(); ++k) {
    EXPECT_EQ(results[k].localisation, LocalisationState::kLocalised) << k;
    EXPECT_EQ(results[k].relocalised, k == 20) << k;
    if (k > 0) {  // the motion, not the 40 m jump (the true step is 1.7-2.3 m)
      const Eigen::Isometry3d step = pass(false).gt[idx[k - 1]].inverse() * pass(false).gt[idx[k]];
      EXPECT_LT((results[k].T_prev_curr.translation() - (k == 20 ? results[19].T_prev_curr : step).translation()).norm(), 0.2) << k;
    }
    EXPECT_LT((poses[k].translation() - pass(false).gt[idx[k]].translation()).norm(), 0.1) << k;
  }
  // Without it, the jump is caught (lost) and the run stays lost: never localised wrongly.
  snow::OdometryConfig local_only = config();
  local_only.localisation_relocalise_interval_frames = 0;
  const auto [lost_poses, lost_results] = run_kidnapped(local_only);
  EXPECT_EQ(lost_results[20].localisation, LocalisationState::kLost);
  for (std::size_t k = 20; k < idx.size(); ++k) {
    if (lost_results[k].localisation == LocalisationState::kLocalised) {
      EXPECT_LT((lost_poses[k].translation() - pass(false).gt[idx[k]].translation()).norm(), 0.1) << k;
    }
  }
}

// A map whose structure spans more than the place search's grid (the street twice, 10 km apart
// on both axes: 10^8 cells of 1 m): no grid is built, a warning says why, frames are reported
// lost instead of allocating gigabytes.
TEST(Localisation, MapBeyondThePlaceSearchGridIsReportedNotAllocated) {
  std::vector<Eigen::Vector3d> map = map_points([](double) { return true; });
  const std::size_t n = map.size();
  for (std::size_t i = 0; i < n; ++i) map.push_back(map[i] + Eigen::Vector3d(10000.0, 10000.0, 0.0));
  Eigen::Isometry3d off = Eigen::Isometry3d::Identity();
  off.linear() = Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  std::vector<std::string> warnings;
  snow::set_log_sink([&](snow::LogLevel level, std::string_view msg) {
    if (level == snow::LogLevel::kWarning) warnings.emplace_back(msg);
  });
  snow::LidarOdometry odo(config());
  odo.set_prior_map(map, pass(false).gt.front() * off);
  const auto r = odo.register_frame(pass(false).clouds.front(), 0.0);
  snow::set_log_sink({});
  EXPECT_TRUE(r.relocalisation_tried);
  EXPECT_FALSE(r.relocalised);
  EXPECT_EQ(r.localisation, LocalisationState::kLost);
  EXPECT_TRUE(std::any_of(warnings.begin(), warnings.end(),
                          [](const std::string& w) { return w.find("grid limit") != std::string::npos; }));
}

// A map of another street (same generator, other seed): every frame is lost, the
// relocalisation is tried on frames 0, 5, 10, ... (localisation_relocalise_interval_frames) and
// never accepts a place.
TEST(Localisation, MapOfAnotherPlaceIsNeverRelocalisedInto) {
  const snow::test::Scene other = snow::test::make_street_scene(8);
  std::mt19937 rng(52);
  snow::GlobalMapBuilder builder;
  Poses gt;
  const auto ego = drive();
  for (int i = 0; i < kFrames; i += 2) {
    const snow::PointCloud c = snow::test::simulate_sweep(other, ego, lidar(), i * kPeriod, false, rng);
    std::vector<Eigen::Vector3d> pts;
    for (const auto& q : c.xyz) pts.push_back(q.cast<double>());
    gt.push_back(ego.T_world_lidar(i * kPeriod));
    builder.add_frame(gt.size() - 1, pts, gt.back());
  }
  std::vector<Eigen::Vector3d> map;
  for (const auto& q : builder.map(gt).xyz) map.push_back(q.cast<double>());
  snow::OdometryConfig cfg = config();
  const LocRun run = localise(map, near_start(), cfg);
  EXPECT_EQ(states_of(run), std::string(run.poses.size(), 'X'));
  for (std::size_t i = 0; i < run.results.size(); ++i) {
    EXPECT_EQ(run.results[i].relocalisation_tried, i % 5 == 0) << i;
    EXPECT_FALSE(run.results[i].relocalised) << i;
  }
}

TEST(Localisation, FullyCoveredRunIsUnchangedByTheFallback) {
  const auto map = map_points([](double) { return true; });
  const LocRun with = localise(map, near_start());
  snow::OdometryConfig off = config();
  off.localisation_live_fallback = false;
  const LocRun without = localise(map, near_start(), off);
  EXPECT_EQ(states_of(with), std::string(with.poses.size(), 'L'));
  for (std::size_t i = 0; i < with.poses.size(); ++i) {
    EXPECT_TRUE(with.poses[i].isApprox(without.poses[i], 0.0)) << i;  // bit-identical
    EXPECT_GT(with.results[i].map_coverage, 0.9) << i;
    EXPECT_LT(with.results[i].inlier_rms_m, 0.2) << i;
    EXPECT_LT(with.results[i].inlier_plane_rms_m, 0.06) << i;
    EXPECT_LT(with.errors_m()[i], 0.1) << i;
  }
  EXPECT_NE(with.results.back().brief_report().find("localised (coverage"), std::string::npos);
  // Plain odometry reports no localisation.
  snow::LidarOdometry plain(config());
  const auto r = plain.register_frame(pass(false).clouds.front(), 0.0);
  EXPECT_EQ(r.localisation, LocalisationState::kOff);
  EXPECT_EQ(r.brief_report().find("coverage"), std::string::npos);
}

// KITTI 00's 50 frames, the config snow_odometry runs on them, and the map of frames 0-29 made
// by the odometry (map frame = the LiDAR frame of frame 0; the drive goes on to x = 44 m), its
// points with x < `crop_x_m`, and the mapping poses. Loaded once per test.
struct KittiFirst30 {
  snow::OdometryConfig cfg;
  std::vector<snow::Frame> frames;
  std::vector<Eigen::Vector3d> map;
  Poses mapping_poses;
};

KittiFirst30 kitti_first_30(const std::filesystem::path& root, float crop_x_m) {
  KittiFirst30 k;
  const auto loader = snow::open_dataloader("kitti", root, "00");
  k.cfg.num_threads = 1;
  snow::apply_sequence_defaults(k.cfg, loader->info());
  for (std::size_t i = 0; i < 50; ++i) k.frames.push_back(loader->load(i));
  snow::LidarOdometry mapping(k.cfg);
  snow::GlobalMapBuilder builder;
  for (std::size_t i = 0; i < 30; ++i) {
    const auto r = mapping.register_frame(k.frames[i]);
    builder.add_odometry_frame(mapping, r, r.T_world_lidar);
  }
  k.mapping_poses = mapping.poses();
  for (const auto& q : builder.map(k.mapping_poses).xyz) {
    if (q.x() < crop_x_m) k.map.push_back(q.cast<double>());
  }
  return k;
}

// A start anywhere (45 and 180 deg off, 30 m away) and a kidnapped sensor (frames 0-9, then
// 25-49: 15 m on) in the map of KITTI 00's frames 0-29: the global relocalisation places the
// frame, and the run then equals the one from the right start.
TEST(LocalisationKitti, GlobalRelocalisationInTheMapOfTheFirst30Frames) {
  const auto root = snow::test::data_root() / "kitti-odometry";
  SNOW_REQUIRE_PATH(root / "sequences" / "00" / "velodyne" / "000049.bin");
  const KittiFirst30 kitti = kitti_first_30(root, std::numeric_limits<float>::infinity());
  const auto& [cfg, frames, map, mapping_poses] = kitti;
  const auto run = [&](const Eigen::Isometry3d& start, const std::vector<std::size_t>& idx) {
    snow::LidarOdometry odo(cfg);
    odo.set_prior_map(map, start);
    std::vector<snow::OdometryFrameResult> results;
    for (std::size_t k = 0; k < idx.size(); ++k) {
      snow::Frame f = frames[idx[k]];
      f.stamp_s = 0.1 * static_cast<double>(k);  // a jump in place, not in time
      results.push_back(odo.register_frame(f));
    }
    return std::make_pair(odo.poses(), results);
  };
  std::vector<std::size_t> all(50);
  for (std::size_t i = 0; i < 50; ++i) all[i] = i;
  const auto [right, right_results] = run(Eigen::Isometry3d::Identity(), all);
  for (const auto& r : right_results) ASSERT_EQ(r.localisation, LocalisationState::kLocalised);
  for (const auto& [x, yaw] : std::vector<std::pair<double, double>>{{0, 45}, {30, 180}}) {
    Eigen::Isometry3d start = Eigen::Isometry3d::Identity();
    start.translation().x() = x;
    start.linear() = Eigen::AngleAxisd(yaw * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    const auto [poses, results] = run(start, all);
    EXPECT_TRUE(results.front().relocalised) << yaw;
    for (std::size_t i = 0; i < 50; ++i) {
      EXPECT_EQ(results[i].localisation, LocalisationState::kLocalised) << yaw << " " << i;
      EXPECT_LT((poses[i].translation() - right[i].translation()).norm(), 0.02) << yaw << " " << i;
    }
  }
  std::vector<std::size_t> kidnapped;
  for (std::size_t i = 0; i < 10; ++i) kidnapped.push_back(i);
  for (std::size_t i = 25; i < 50; ++i) kidnapped.push_back(i);
  const auto [poses, results] = run(Eigen::Isometry3d::Identity(), kidnapped);
  for (std::size_t k = 0; k < kidnapped.size(); ++k) {
    EXPECT_EQ(results[k].localisation, LocalisationState::kLocalised) << k;
    EXPECT_EQ(results[k].relocalised, k == 10) << k;
    EXPECT_LT((poses[k].translation() - right[kidnapped[k]].translation()).norm(), 0.05) << k;
  }
}

TEST(LocalisationKitti, MapOfTheFirst30FramesCroppedAt20mFallsBackAtItsEdge) {
  const auto root = snow::test::data_root() / "kitti-odometry";
  SNOW_REQUIRE_PATH(root / "sequences" / "00" / "velodyne" / "000049.bin");
  SNOW_REQUIRE_PATH(root / "poses" / "00.txt");
  // The map: frames 0-29 of the odometry, then only its points with x < 20 m.
  const KittiFirst30 kitti = kitti_first_30(root, 20.0F);
  const auto& [cfg, frames, map, mapping_poses] = kitti;
  const auto loader = snow::open_dataloader("kitti", root, "00");
  snow::LidarOdometry odo(cfg);
  odo.set_prior_map(map, Eigen::Isometry3d::Identity());
  std::string states;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    const auto r = odo.register_frame(frames[i]);
    states += r.localisation == LocalisationState::kLocalised ? 'L' : r.localisation == LocalisationState::kOutsideMap ? 'O' : 'X';
  }
  // Measured (map built through a cloud folder): localised 0-45, outside_map 46-49 (coverage
  // 0.29 at frame 46, 17 m past the crop).
  const std::size_t exit = states.find('O');
  ASSERT_NE(exit, std::string::npos) << states;
  EXPECT_GE(exit, 40U) << states;
  EXPECT_LE(exit, 48U) << states;
  EXPECT_EQ(states, std::string(exit, 'L') + std::string(states.size() - exit, 'O'));
  // Localised where the map's own frames are: within 5 cm of the poses that placed its points.
  for (std::size_t i = 0; i < 30; ++i) {
    EXPECT_LT((odo.poses()[i].translation() - mapping_poses[i].translation()).norm(), 0.05) << i;
  }
  // No jump into the live map: the steps around the exit agree with the ground truth's (which
  // agrees with LiDAR motion within ~4 cm per frame from frame 15 on).
  const auto gt = snow::change_pose_frame(snow::read_poses_kitti(root / "poses" / "00.txt"),
                                          loader->info().cameras.front().T_camera_lidar().inverse());
  ASSERT_GE(gt.size(), 50U);
  for (std::size_t i = exit; i < std::min<std::size_t>(exit + 2, 50); ++i) {
    const Eigen::Isometry3d d_est = odo.poses()[i - 1].inverse() * odo.poses()[i];
    const Eigen::Isometry3d d_gt = gt[i - 1].inverse() * gt[i];
    EXPECT_LT((d_est.translation() - d_gt.translation()).norm(), 0.1) << i;
  }
}

TEST(Localisation, ConfigFieldsRoundTripAndAreValidated) {
  snow::OdometryConfig c;
  c.localisation_coverage_distance_m = 0.7;
  c.localisation_min_coverage = 0.2;
  c.localisation_reentry_coverage = 0.5;
  c.localisation_initial_coverage = 0.8;
  c.localisation_max_rms_m = 0.4;
  c.localisation_max_plane_rms_m = 0.2;
  c.localisation_max_correction_m = 3.0;
  c.localisation_max_correction_deg = 15.0;
  c.localisation_live_fallback = false;
  c.localisation_relocalise_interval_frames = 3;
  c.localisation_relocalise_radius_m = 40.0;
  c.localisation_relocalise_candidates = 5;
  c.localisation_relocalise_max_plane_rms_m = 0.05;
  const auto back = snow::odometry_config_from_json(snow::to_json(c), "c.json");
  EXPECT_EQ(back.localisation_coverage_distance_m, 0.7);
  EXPECT_EQ(back.localisation_min_coverage, 0.2);
  EXPECT_EQ(back.localisation_reentry_coverage, 0.5);
  EXPECT_EQ(back.localisation_initial_coverage, 0.8);
  EXPECT_EQ(back.localisation_max_rms_m, 0.4);
  EXPECT_EQ(back.localisation_max_plane_rms_m, 0.2);
  EXPECT_EQ(back.localisation_max_correction_m, 3.0);
  EXPECT_EQ(back.localisation_max_correction_deg, 15.0);
  EXPECT_FALSE(back.localisation_live_fallback);
  EXPECT_EQ(back.localisation_relocalise_interval_frames, 3);
  EXPECT_EQ(back.localisation_relocalise_radius_m, 40.0);
  EXPECT_EQ(back.localisation_relocalise_candidates, 5);
  EXPECT_EQ(back.localisation_relocalise_max_plane_rms_m, 0.05);
  const auto rejects = [](const std::string& json, const std::string& field) {
    try {
      (void)snow::odometry_config_from_json(json, "bad.json");
      ADD_FAILURE() << json;
    } catch (const snow::ConfigError& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos) << e.what();
    }
  };
  rejects(R"({"localisation_min_coverage": 1.5})", "localisation_min_coverage");
  rejects(R"({"localisation_min_coverage": 0.7})", "localisation_reentry_coverage");  // above re-entry
  rejects(R"({"localisation_reentry_coverage": 0.95})", "localisation_initial_coverage");
  rejects(R"({"localisation_max_plane_rms_m": 0})", "localisation_max_plane_rms_m");
  rejects(R"({"localisation_coverage_distance_m": 0})", "localisation_coverage_distance_m");
  rejects(R"({"localisation_max_rms_m": -1})", "localisation_max_rms_m");
  rejects(R"({"localisation_max_correction_m": 0})", "localisation_max_correction_m");
  rejects(R"({"localisation_max_correction_deg": 200})", "localisation_max_correction_deg");
  rejects(R"({"localisation_relocalise_interval_frames": -1})", "localisation_relocalise_interval_frames");
  rejects(R"({"localisation_relocalise_radius_m": 1})", "localisation_relocalise_radius_m");
  rejects(R"({"localisation_relocalise_candidates": 0})", "localisation_relocalise_candidates");
  rejects(R"({"localisation_relocalise_max_plane_rms_m": 0})", "localisation_relocalise_max_plane_rms_m");
  rejects(R"({"localisation_live_fallback": 1})", "localisation_live_fallback");
  EXPECT_EQ(snow::to_string(LocalisationState::kOutsideMap), "outside_map");
  EXPECT_EQ(snow::to_string(LocalisationState::kLost), "lost");
  EXPECT_EQ(snow::to_string(LocalisationState::kLocalised), "localised");
  EXPECT_EQ(snow::to_string(LocalisationState::kOff), "off");
}

}  // namespace
