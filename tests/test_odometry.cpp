// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <cstdio>
#include <fstream>
#include <numbers>
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include "odometry_test_scene.hpp"
#include "snow/error.hpp"
#include "snow/odometry.hpp"
#include "snow/trajectory_eval.hpp"
#include "support/test_support.hpp"

namespace {

using snow::LidarOdometry;
using snow::OdometryConfig;
using Poses = std::vector<Eigen::Isometry3d>;

constexpr int kFrames = 24;
constexpr double kPeriod = 0.1;

struct SyntheticSequence {
  std::vector<snow::PointCloud> clouds;
  Poses gt;  // T_world_lidar at each stamp, re-anchored so frame 0 is the identity
};

// The ego drives 6-14 m/s with a 0.1 rad/s yaw rate and wobble; 24 sweeps, ~25 m of path.
const SyntheticSequence& sequence(bool skewed) {
  static const auto make = [](bool skew) {
    SyntheticSequence s;
    const auto scene = snow::test::make_street_scene();
    const snow::test::EgoMotion ego;
    const snow::test::LidarModel lidar;
    std::mt19937 rng(skew ? 21 : 22);
    const Eigen::Isometry3d T0_inv = ego.T_world_lidar(0.0).inverse();
    for (int i = 0; i < kFrames; ++i) {
      const double stamp = i * kPeriod;
      s.clouds.push_back(snow::test::simulate_sweep(scene, ego, lidar, stamp, skew, rng));
      s.gt.push_back(T0_inv * ego.T_world_lidar(stamp));
    }
    return s;
  };
  // Each gtest runs in its own process under ctest: generate only the sequence asked for.
  if (skewed) {
    static const SyntheticSequence skewed_seq = make(true);
    return skewed_seq;
  }
  static const SyntheticSequence compensated = make(false);
  return compensated;
}

Poses run(const SyntheticSequence& seq, OdometryConfig cfg, bool drop_times = false) {
  LidarOdometry odo(cfg);
  for (int i = 0; i < kFrames; ++i) {
    snow::PointCloud cloud = seq.clouds[static_cast<std::size_t>(i)];
    if (drop_times) cloud.time_s.clear();
    odo.register_frame(cloud, i * kPeriod);
  }
  return odo.poses();
}

OdometryConfig synthetic_config() {
  OdometryConfig cfg;
  cfg.num_threads = 1;
  return cfg;
}

// Error bounds for the synthetic runs. KISS-ICP measured 0.19-0.20 % average drift on ray-cast
// scenes of this kind (reference/kiss-icp.md §5): ~5 cm over this 25 m path. libsnow's default
// must do at least that well: final error <= 0.25 % of the path (6 cm) and ATE <= 4 cm (an ATE
// of about half the final drift, as for a linear drift). Measured: ~2 cm final, ~2 cm ATE.
// The KISS-ICP configuration measures 9-12 cm final here (start-up bias), so it gets 2.5x.
constexpr double kFinalBoundM = 0.06;
constexpr double kAteBoundM = 0.04;

TEST(OdometrySynthetic, CompensatedSweepsStayWithinBound) {
  const auto& seq = sequence(false);
  const auto m = snow::evaluate_trajectory(seq.gt, run(seq, synthetic_config()));
  EXPECT_GT(m.path_length_m, 20.0);
  EXPECT_LT(m.ate_rmse_m, kAteBoundM) << m.report();
  EXPECT_LT(m.final_error_m, kFinalBoundM) << m.report();
}

TEST(OdometrySynthetic, DeskewingSkewedSweepsStaysWithinBoundAndHelps) {
  const auto& seq = sequence(true);
  OdometryConfig cfg = synthetic_config();
  const auto with = snow::evaluate_trajectory(seq.gt, run(seq, cfg));
  cfg.deskew = false;
  const auto without = snow::evaluate_trajectory(seq.gt, run(seq, cfg));
  EXPECT_LT(with.ate_rmse_m, kAteBoundM) << with.report();
  EXPECT_LT(with.final_error_m, kFinalBoundM) << with.report();
  // Deskewing must measurably help: a sweep at 6-14 m/s is smeared by 0.6-1.4 m, and the smear
  // changes from sweep to sweep, so it does not cancel between scan and map.
  EXPECT_LT(with.ate_rmse_m, 0.75 * without.ate_rmse_m)
      << "with:\n" << with.report() << "without:\n" << without.report();
  EXPECT_LT(with.final_error_m, 0.5 * without.final_error_m)
      << "with:\n" << with.report() << "without:\n" << without.report();
}

TEST(OdometrySynthetic, AzimuthTimesDeskewLikePointTimes) {
  // Without per-point times the azimuth gives the same times for this clockwise sensor.
  const auto& seq = sequence(true);
  OdometryConfig cfg = synthetic_config();
  const auto points = snow::evaluate_trajectory(seq.gt, run(seq, cfg));
  const auto azimuth = snow::evaluate_trajectory(seq.gt, run(seq, cfg, /*drop_times=*/true));
  EXPECT_LT(azimuth.final_error_m, kFinalBoundM) << azimuth.report();
  EXPECT_NEAR(azimuth.ate_rmse_m, points.ate_rmse_m, 0.01);
  cfg.deskew_time_source = snow::DeskewTimeSource::kPoints;  // KISS-ICP: no times, no deskew
  const auto none = snow::evaluate_trajectory(seq.gt, run(seq, cfg, true));
  EXPECT_GT(none.ate_rmse_m, 1.33 * azimuth.ate_rmse_m) << none.report() << azimuth.report();
}

TEST(OdometrySynthetic, FineSourceWithRedeskewStaysWithinBound) {
  // The refined configuration of docs/odometry.md (ICP source at 1 voxel, one deskew
  // refinement round) must track the skewed sequence at least as well as the default bounds,
  // and identically for every thread count.
  const auto& seq = sequence(true);
  OdometryConfig cfg = synthetic_config();
  cfg.source_voxel_factor = 1.0;
  cfg.redeskew_rounds = 1;
  const Poses one = run(seq, cfg);
  const auto m = snow::evaluate_trajectory(seq.gt, one);
  EXPECT_LT(m.ate_rmse_m, kAteBoundM) << m.report();
  EXPECT_LT(m.final_error_m, kFinalBoundM) << m.report();
  cfg.num_threads = 2;
  const Poses two = run(seq, cfg);
  ASSERT_EQ(one.size(), two.size());
  for (std::size_t i = 0; i < one.size(); ++i) {
    EXPECT_TRUE(one[i].matrix() == two[i].matrix()) << "frame " << i;
  }
}

TEST(OdometrySynthetic, KissIcpConfigurationAlsoTracks) {
  const auto& seq = sequence(false);
  OdometryConfig cfg = OdometryConfig::kiss_icp();
  cfg.num_threads = 1;
  const auto m = snow::evaluate_trajectory(seq.gt, run(seq, cfg));
  EXPECT_LT(m.final_error_m, 2.5 * kFinalBoundM) << m.report();
  EXPECT_LT(m.ate_rmse_m, 1.5 * kAteBoundM) << m.report();
}

TEST(OdometrySynthetic, SoftBandAndFallbackVelocityChangeNothingWhenWellConditioned) {
  // A street is constrained in every direction (smallest eigenvalue above the soft band), so the
  // soft band and the fallback velocity never engage and the poses are bit-identical to the hard
  // threshold alone (the previous default).
  const auto& seq = sequence(true);
  OdometryConfig cfg = synthetic_config();
  LidarOdometry odo(cfg);
  for (int i = 0; i < kFrames; ++i) {
    const auto r = odo.register_frame(seq.clouds[static_cast<std::size_t>(i)], i * kPeriod);
    EXPECT_EQ(r.icp_weak_directions, 0) << "frame " << i;
    EXPECT_EQ(r.icp_degenerate_directions, 0) << "frame " << i;
  }
  cfg.degeneracy_soft_threshold = 0;
  cfg.fallback_velocity_frames = 1;
  const Poses hard = run(seq, cfg);
  ASSERT_EQ(hard.size(), odo.poses().size());
  for (std::size_t i = 0; i < hard.size(); ++i) {
    EXPECT_EQ(hard[i].matrix(), odo.poses()[i].matrix()) << i;  // bitwise
  }
}

TEST(OdometrySynthetic, PosesIdenticalAcrossRunsAndThreadCounts) {
  const auto& seq = sequence(true);
  OdometryConfig cfg = synthetic_config();
  const Poses a = run(seq, cfg);
  const Poses b = run(seq, cfg);
  cfg.num_threads = 2;
  const Poses c = run(seq, cfg);
  cfg.num_threads = 0;
  const Poses d = run(seq, cfg);
  ASSERT_EQ(a.size(), static_cast<std::size_t>(kFrames));
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].matrix(), b[i].matrix()) << i;  // bitwise
    EXPECT_EQ(a[i].matrix(), c[i].matrix()) << i;
    EXPECT_EQ(a[i].matrix(), d[i].matrix()) << i;
  }
}

TEST(OdometrySynthetic, MotionPriorReplacesConstantVelocity) {
  const auto& seq = sequence(false);
  OdometryConfig cfg = synthetic_config();
  LidarOdometry with_prior(cfg);
  for (int i = 0; i < kFrames; ++i) {
    std::optional<Eigen::Isometry3d> prior;
    if (i > 0) prior = seq.gt[static_cast<std::size_t>(i - 1)].inverse() * seq.gt[static_cast<std::size_t>(i)];
    const auto r = with_prior.register_frame(seq.clouds[static_cast<std::size_t>(i)], i * kPeriod, prior);
    EXPECT_EQ(r.used_motion_prior, i > 0);
    if (i > 10) {  // after the start-up refinement; the guess was exact, so ICP converges
      EXPECT_TRUE(r.icp_converged);
      const Eigen::Isometry3d step_error = prior->inverse() * r.T_prev_curr;
      // Per-step ICP jitter on this street (long walls, weak along x) reaches ~9 cm.
      EXPECT_LT(step_error.translation().norm(), 0.12) << "frame " << i;
    }
  }
  // After frame 8 keep every third frame with stamps that hide the gap: the prior says 3 steps
  // (~3 m), constant velocity says 1 step, a 2 m misprediction, which ICP recovers from only
  // partly and with more iterations than from the exact prior.
  LidarOdometry cv(cfg);
  LidarOdometry prior_odo(cfg);
  int iters_cv = 0;
  int iters_prior = 0;
  std::vector<int> frames;
  for (int i = 0; i < kFrames; ++i) {
    if (i <= 8 || (i - 8) % 3 == 0) frames.push_back(i);
  }
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const auto i = static_cast<std::size_t>(frames[k]);
    const double stamp = static_cast<double>(k) * kPeriod;  // stamps hide the gap
    const int cv_iters = cv.register_frame(seq.clouds[i], stamp).icp_iterations;
    std::optional<Eigen::Isometry3d> prior;
    if (k > 0) prior = seq.gt[static_cast<std::size_t>(frames[k - 1])].inverse() * seq.gt[i];
    const int prior_iters = prior_odo.register_frame(seq.clouds[i], stamp, prior).icp_iterations;
    if (frames[k] > 8) {
      iters_cv += cv_iters;
      iters_prior += prior_iters;
    }
  }
  const auto& last_gt = seq.gt[static_cast<std::size_t>(frames.back())];
  const double err_prior = (prior_odo.poses().back().translation() - last_gt.translation()).norm();
  const double err_cv = (cv.poses().back().translation() - last_gt.translation()).norm();
  EXPECT_LT(err_prior, 2 * kFinalBoundM);
  EXPECT_LT(err_prior, err_cv);
  EXPECT_LT(iters_prior, iters_cv);
}

TEST(OdometrySynthetic, ExposesLocalMapAndDiagnostics) {
  const auto& seq = sequence(false);
  LidarOdometry odo(synthetic_config());
  const auto r0 = odo.register_frame(seq.clouds[0], 0.0);
  EXPECT_TRUE(r0.T_world_lidar.isApprox(Eigen::Isometry3d::Identity()));
  EXPECT_EQ(r0.icp_iterations, 0);
  const auto r1 = odo.register_frame(seq.clouds[1], kPeriod);
  EXPECT_GT(r1.icp_iterations, 0);
  EXPECT_GT(r1.num_correspondences, r1.num_source_points / 2);
  EXPECT_DOUBLE_EQ(r1.max_correspondence_distance_m, 6.0);  // 3 sigma_0
  EXPECT_GT(r1.timings.total_ms, 0.0);
  EXPECT_EQ(odo.local_map_points().size(), odo.local_map().num_points());
  EXPECT_EQ(r1.map_points, odo.local_map().num_points());
  EXPECT_FALSE(r1.brief_report().empty());
  odo.reset();
  EXPECT_TRUE(odo.poses().empty());
  EXPECT_TRUE(odo.local_map().empty());
}

TEST(Odometry, EmptyCloudKeepsThePrediction) {
  LidarOdometry odo;
  const auto r = odo.register_frame(snow::PointCloud{}, 0.0);
  EXPECT_EQ(r.num_source_points, 0U);
  const auto r2 = odo.register_frame(snow::PointCloud{}, 0.1);
  EXPECT_TRUE(r2.T_world_lidar.isApprox(Eigen::Isometry3d::Identity()));
  EXPECT_EQ(odo.poses().size(), 2U);
}

TEST(OdometryConfigJson, RoundTripsAndRejectsUnknownKeys) {
  OdometryConfig c;
  c.voxel_size_m = 0.75;
  c.residual = snow::IcpResidual::kPointToPoint;
  c.deskew_time_source = snow::DeskewTimeSource::kAzimuth;
  c.spin_direction = snow::SpinDirection::kCounterClockwise;
  c.source_voxel_factor = 1.0;
  c.redeskew_rounds = 1;
  c.azimuth_zero_time_s = -0.025;
  c.degeneracy_threshold = 0.01;
  c.damp_oscillation = false;
  const OdometryConfig back = snow::odometry_config_from_json(snow::to_json(c), "cfg.json");
  EXPECT_EQ(snow::to_json(back), snow::to_json(c));
  EXPECT_DOUBLE_EQ(back.voxel_size_m, 0.75);
  EXPECT_DOUBLE_EQ(back.azimuth_zero_time_s, -0.025);
  EXPECT_DOUBLE_EQ(OdometryConfig{}.azimuth_zero_time_s, 0.0);
  try {
    (void)snow::odometry_config_from_json(R"({"azimuth_zero_time_s": -25})", "ms.json");  // ms, not s
    FAIL() << "a phase of -25 s accepted";
  } catch (const snow::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("odometry.azimuth_zero_time_s"), std::string::npos) << e.what();
  }
  EXPECT_DOUBLE_EQ(back.degeneracy_threshold, 0.01);
  EXPECT_FALSE(back.damp_oscillation);
  EXPECT_THROW((void)snow::odometry_config_from_json(R"({"degeneracy_threshold": -1})", "d.json"),
               snow::ConfigError);
  EXPECT_DOUBLE_EQ(OdometryConfig::kiss_icp().degeneracy_threshold, 0.0);
  OdometryConfig soft;
  soft.degeneracy_soft_threshold = 0.012;
  soft.fallback_velocity_frames = 25;
  const OdometryConfig soft_back = snow::odometry_config_from_json(snow::to_json(soft), "soft.json");
  EXPECT_DOUBLE_EQ(soft_back.degeneracy_soft_threshold, 0.012);
  EXPECT_EQ(soft_back.fallback_velocity_frames, 25);
  const auto partial_soft = snow::odometry_config_from_json(R"({"fallback_velocity_frames": 5})", "f.json");
  EXPECT_EQ(partial_soft.fallback_velocity_frames, 5);
  EXPECT_DOUBLE_EQ(partial_soft.degeneracy_soft_threshold, OdometryConfig{}.degeneracy_soft_threshold);
  for (const char* bad : {R"({"degeneracy_soft_threshold": -0.1})", R"({"degeneracy_soft_threshold": 1})",
                          R"({"fallback_velocity_frames": 0})", R"({"fallback_velocity_frames": 101})",
                          R"({"fallback_velocity_frames": "ten"})"}) {
    try {
      (void)snow::odometry_config_from_json(bad, "soft.json");
      FAIL() << "accepted " << bad;
    } catch (const snow::ConfigError& e) {
      const std::string what = e.what();
      EXPECT_NE(what.find("soft.json"), std::string::npos) << what;
      EXPECT_TRUE(what.find("degeneracy_soft_threshold") != std::string::npos ||
                  what.find("fallback_velocity_frames") != std::string::npos)
          << what;
    }
  }
  EXPECT_DOUBLE_EQ(OdometryConfig::kiss_icp().degeneracy_soft_threshold, 0.0);
  EXPECT_EQ(OdometryConfig::kiss_icp().fallback_velocity_frames, 1);
  EXPECT_DOUBLE_EQ(back.source_voxel_factor, 1.0);
  EXPECT_EQ(back.redeskew_rounds, 1);
  EXPECT_THROW((void)snow::odometry_config_from_json(R"({"source_voxel_factor": 0.1})", "s.json"),
               snow::ConfigError);
  EXPECT_THROW((void)snow::odometry_config_from_json(R"({"redeskew_rounds": -1})", "r.json"),
               snow::ConfigError);
  const auto partial = snow::odometry_config_from_json(R"({"max_range_m": 50})", "p.json");
  EXPECT_DOUBLE_EQ(partial.max_range_m, 50.0);
  EXPECT_DOUBLE_EQ(partial.voxel_size_m, OdometryConfig{}.voxel_size_m);
  try {
    (void)snow::odometry_config_from_json(R"({"voxel_size": 1})", "bad.json");
    FAIL() << "unknown key accepted";
  } catch (const snow::ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("voxel_size"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)snow::odometry_config_from_json(R"({"voxel_size_m": "big"})", "x"), snow::ConfigError);
  EXPECT_THROW((void)snow::odometry_config_from_json(R"({"voxel_size_m": 0})", "x"), snow::ConfigError);
  EXPECT_THROW((void)snow::odometry_config_from_json(R"({"residual": "p2p"})", "x"), snow::ConfigError);
  EXPECT_THROW((void)snow::odometry_config_from_json("[1]", "x"), snow::ConfigError);
  EXPECT_THROW((void)snow::odometry_config_from_json("{", "x"), snow::ConfigError);
  OdometryConfig bad;
  bad.max_points_per_voxel = 0;
  EXPECT_THROW(LidarOdometry{bad}, snow::ConfigError);
}

// --- Real data: KITTI odometry 00, frames 0-49 (skipped when the shared data is absent). ---

std::vector<Eigen::Isometry3d> read_kitti_poses(const std::filesystem::path& path) {
  std::ifstream f(path);
  std::vector<Eigen::Isometry3d> out;
  std::string line;
  while (std::getline(f, line)) {
    std::istringstream is(line);
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) is >> T.matrix()(r, c);
    }
    out.push_back(T);
  }
  return out;
}

Eigen::Isometry3d read_tr(const std::filesystem::path& calib) {
  std::ifstream f(calib);
  std::string line;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  while (std::getline(f, line)) {
    if (line.rfind("Tr:", 0) != 0) continue;
    std::istringstream is(line.substr(3));
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) is >> T.matrix()(r, c);
    }
  }
  return T;
}

snow::PointCloud read_bin(const std::filesystem::path& path) {
  std::ifstream f(path, std::ios::binary);
  std::vector<char> bytes((std::istreambuf_iterator<char>(f)), {});
  std::vector<float> v(bytes.size() / sizeof(float));
  std::memcpy(v.data(), bytes.data(), v.size() * sizeof(float));
  snow::PointCloud c;
  for (std::size_t i = 0; i + 3 < v.size(); i += 4) c.xyz.emplace_back(v[i], v[i + 1], v[i + 2]);
  return c;
}

TEST(OdometryKitti, Frames15To49WithinBound) {
  const auto root = snow::test::data_root() / "kitti-odometry";
  SNOW_REQUIRE_PATH(root / "poses" / "00.txt");
  SNOW_REQUIRE_PATH(root / "sequences" / "00" / "velodyne" / "000049.bin");
  const auto gt_cam = read_kitti_poses(root / "poses" / "00.txt");
  const Eigen::Isometry3d Tr = read_tr(root / "sequences" / "00" / "calib.txt");
  std::vector<double> stamps;
  {
    std::ifstream f(root / "sequences" / "00" / "times.txt");
    for (double t = 0; f >> t;) stamps.push_back(t);
  }
  ASSERT_GE(gt_cam.size(), 50U);
  ASSERT_GE(stamps.size(), 50U);
  // As snow_odometry runs KITTI odometry: the 0.205 deg correction, and no deskew because the
  // odometry release's scans are already motion-compensated (SequenceInfo::motion_compensated).
  OdometryConfig cfg;
  cfg.vertical_correction_deg = 0.205;
  cfg.deskew = false;
  LidarOdometry odo(cfg);
  OdometryConfig hard_cfg = cfg;  // the soft band and the fallback velocity off
  hard_cfg.degeneracy_soft_threshold = 0;
  hard_cfg.fallback_velocity_frames = 1;
  LidarOdometry hard(hard_cfg);
  for (int i = 0; i < 50; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.bin", i);
    const auto cloud = read_bin(root / "sequences" / "00" / "velodyne" / name);
    const auto r = odo.register_frame(cloud, stamps[static_cast<std::size_t>(i)]);
    EXPECT_EQ(r.icp_weak_directions + r.icp_degenerate_directions, 0) << "frame " << i;
    hard.register_frame(cloud, stamps[static_cast<std::size_t>(i)]);
  }
  // KITTI 00 is well-conditioned (smallest eigenvalue 0.0095, above the soft band): bit-identical.
  for (std::size_t i = 0; i < odo.poses().size(); ++i) {
    EXPECT_EQ(odo.poses()[i].matrix(), hard.poses()[i].matrix()) << i;  // bitwise
  }
  const Poses est_cam = snow::change_pose_frame(odo.poses(), Tr);
  const Poses gt(gt_cam.begin(), gt_cam.begin() + 50);
  snow::TrajectoryEvalOptions opt;
  opt.from_frame = 15;
  const auto m = snow::evaluate_trajectory(gt, est_cam, opt);
  // KISS-ICP scores ATE 0.091 m / final 0.54 m here, libsnow 0.096 m / 0.547 m: 96 % of the ATE
  // is along-track, from a 0.25 m step the OXTS ground truth takes over frames 40-49 that no
  // LiDAR estimate follows (docs/odometry.md). Bounds: 5 % above the measured values.
  EXPECT_LT(m.ate_rmse_m, 0.101) << m.report();
  EXPECT_LT(m.final_error_m, 0.575) << m.report();
  // Frames 15-39, before that step, the ground truth and the LiDAR agree: measured ATE 0.015 m
  // (0.025 m when the compensated scans are deskewed again).
  snow::TrajectoryEvalOptions before_step;
  before_step.from_frame = 15;
  before_step.to_frame = 39;
  const auto early = snow::evaluate_trajectory(gt, est_cam, before_step);
  EXPECT_LT(early.ate_rmse_m, 0.02) << early.report();
  const auto full = snow::evaluate_trajectory(gt, est_cam);
  EXPECT_LT(full.ate_rmse_m, 0.35) << full.report();  // GT is inconsistent over frames 0-15
}

}  // namespace

// --- libsnow's synthetic sequence (snow_synth's generator): 25 frames with motion in the sweep. --

#include "snow/synth.hpp"

namespace {

struct SynthRun {
  std::vector<snow::PointCloud> clouds;
  std::vector<double> stamps;
  Poses gt;
};

const SynthRun& synth_sequence() {
  static const SynthRun run = [] {
    snow::SynthConfig cfg;
    cfg.num_frames = 25;
    cfg.image_scale = 0.05;       // the camera is not used here
    cfg.lidar.num_columns = 1050;  // half the azimuth resolution keeps the test fast
    const snow::SynthScene scene(cfg);
    SynthRun r;
    for (std::size_t i = 0; i < scene.num_frames(); ++i) {
      snow::SynthFrame f = snow::render_frame(scene, i);
      r.clouds.push_back(std::move(f.cloud));
      r.stamps.push_back(f.stamp_s);
      r.gt.push_back(f.T_world_lidar);
    }
    return r;
  }();
  return run;
}

snow::TrajectoryMetrics run_synth(const OdometryConfig& cfg) {
  const SynthRun& s = synth_sequence();
  LidarOdometry odo(cfg);
  for (std::size_t i = 0; i < s.clouds.size(); ++i) odo.register_frame(s.clouds[i], s.stamps[i]);
  return snow::evaluate_trajectory(s.gt, odo.poses());
}

TEST(OdometrySnowSynth, DeskewedTrajectoryWithinBoundAndDeskewHelps) {
  // 25 frames, ~21.6 m at 9 m/s; the sweep ends are 0.9 m apart. Bound: twice KISS-ICP's
  // synthetic drift of ~0.2 %, 0.4 % of the path (8.6 cm), as final error and as ATE.
  // Measured at 1050 columns: 6.2 cm final, 5.3 cm ATE. At full resolution (2100 columns): 3.7 cm
  // final, 5.0 cm ATE; without deskewing 19 cm / 12 cm; the KISS-ICP configuration (deskewed with
  // the point times) 29 cm / 13 cm.
  OdometryConfig cfg = synthetic_config();
  const auto with = run_synth(cfg);
  EXPECT_GT(with.path_length_m, 20.0);
  EXPECT_LT(with.final_error_m, 0.004 * with.path_length_m) << with.report();
  EXPECT_LT(with.ate_rmse_m, 0.004 * with.path_length_m) << with.report();
  cfg.deskew = false;
  const auto without = run_synth(cfg);
  EXPECT_LT(with.ate_rmse_m, 0.75 * without.ate_rmse_m) << with.report() << without.report();
  EXPECT_LT(with.final_error_m, without.final_error_m) << with.report() << without.report();
}

TEST(OdometrySnowSynth, OscillationDampingEndsLimitCycles) {
  // At full resolution frames 4 and 6 ran to max_num_iterations (500) with plain Gauss-Newton:
  // the correspondences flipped between two sets (docs/odometry.md). With the damping no frame
  // needs more than a fraction of that.
  const SynthRun& s = synth_sequence();
  LidarOdometry odo(synthetic_config());
  int most = 0;
  for (std::size_t i = 0; i < s.clouds.size(); ++i) {
    const auto r = odo.register_frame(s.clouds[i], s.stamps[i]);
    most = std::max(most, r.icp_iterations);
    EXPECT_EQ(r.icp_degenerate_directions, 0) << "frame " << i;  // a well-conditioned street
    if (i > 0) {
      EXPECT_GT(r.icp_min_eigenvalue, OdometryConfig{}.degeneracy_threshold) << "frame " << i;
    }
  }
  EXPECT_LT(most, 200);
}

TEST(OdometryConfig, JsonKeysAreTheTopLevelKeys) {
  EXPECT_EQ(snow::json_keys(R"({"deskew": false, "voxel_size_m": 0.5, "x": {"deskew": 1}})", "c.json"),
            (std::set<std::string>{"deskew", "voxel_size_m", "x"}));
  EXPECT_TRUE(snow::json_keys("{}", "c.json").empty());
  EXPECT_THROW((void)snow::json_keys("[1, 2]", "c.json"), snow::ConfigError);
  EXPECT_THROW((void)snow::json_keys("{", "c.json"), snow::ConfigError);
}

TEST(OdometryConfig, ApplySequenceDefaultsTakesTheSensorFactsExceptNamedKeys) {
  using snow::SequenceInfo;
  using snow::apply_sequence_defaults;
  SequenceInfo kitti;
  kitti.motion_compensated = true;
  kitti.sweep_period_s = 0.1036;
  kitti.vertical_correction_deg = 0.205;
  OdometryConfig c;
  apply_sequence_defaults(c, kitti);
  EXPECT_FALSE(c.deskew);
  EXPECT_DOUBLE_EQ(c.sweep_period_s, 0.1036);
  EXPECT_DOUBLE_EQ(c.azimuth_zero_time_s, 0.0);
  EXPECT_DOUBLE_EQ(c.vertical_correction_deg, 0.205);

  SequenceInfo nuscenes;
  nuscenes.sweep_period_s = 0.05;
  nuscenes.azimuth_zero_time_s = -0.025;
  OdometryConfig user;
  user.deskew = true;
  user.vertical_correction_deg = 0.1;
  user.azimuth_zero_time_s = 0.01;
  apply_sequence_defaults(user, nuscenes, {"vertical_correction_deg", "azimuth_zero_time_s"});
  EXPECT_TRUE(user.deskew);  // not motion-compensated: left as it was
  EXPECT_DOUBLE_EQ(user.sweep_period_s, 0.05);
  EXPECT_DOUBLE_EQ(user.azimuth_zero_time_s, 0.01);    // named: kept
  EXPECT_DOUBLE_EQ(user.vertical_correction_deg, 0.1);  // named: kept

  OdometryConfig named_deskew;
  apply_sequence_defaults(named_deskew, kitti, {"deskew"});
  EXPECT_TRUE(named_deskew.deskew);
  SequenceInfo no_period;
  no_period.sweep_period_s = 0;
  OdometryConfig keeps;
  apply_sequence_defaults(keeps, no_period);
  EXPECT_DOUBLE_EQ(keeps.sweep_period_s, OdometryConfig{}.sweep_period_s);
}

}  // namespace

// --- Degeneracy: a road tunnel (docs/odometry.md, "Degeneracy-aware ICP"). ---

namespace {

struct TunnelSequence {
  std::vector<snow::PointCloud> clouds;
  Poses gt;
};

// Constant 15 m/s straight along the tunnel axis (+x). `portal_x_m` < -40: deep inside from the
// start, nothing in range varies along the axis.
TunnelSequence make_tunnel_sequence(double portal_x_m, int frames) {
  TunnelSequence s;
  const auto scene = snow::test::make_tunnel_scene(portal_x_m);
  const snow::test::EgoMotion ego = snow::test::tunnel_ego();
  const snow::test::LidarModel lidar = snow::test::tunnel_lidar();
  std::mt19937 rng(31);
  const Eigen::Isometry3d T0_inv = ego.T_world_lidar(0.0).inverse();
  for (int i = 0; i < frames; ++i) {
    s.clouds.push_back(snow::test::simulate_sweep(scene, ego, lidar, i * kPeriod, false, rng));
    s.gt.push_back(T0_inv * ego.T_world_lidar(i * kPeriod));
  }
  return s;
}

OdometryConfig tunnel_config() {
  OdometryConfig cfg = synthetic_config();
  cfg.max_range_m = 40;
  cfg.deskew = false;
  return cfg;
}

// Along-track error (estimate - ground truth, x) per frame. The first step comes from an exact
// external prior (a speedometer), then constant velocity; or the prior on the first
// `prior_frames` frames. `weak_frames` / `flagged_one` count the frames with a direction in the
// soft band / exactly one degenerate direction (from frame 2 on).
std::vector<double> along_track_errors(const TunnelSequence& seq, const OdometryConfig& cfg,
                                       int prior_frames, int* flagged_one = nullptr,
                                       int* weak_frames = nullptr) {
  LidarOdometry odo(cfg);
  const int frames = static_cast<int>(seq.clouds.size());
  for (int i = 0; i < frames; ++i) {
    const auto k = static_cast<std::size_t>(i);
    std::optional<Eigen::Isometry3d> prior;
    if (i > 0 && i <= prior_frames) prior = seq.gt[k - 1].inverse() * seq.gt[k];
    const auto r = odo.register_frame(seq.clouds[k], i * kPeriod, prior);
    if (flagged_one != nullptr && i >= 2 && r.icp_degenerate_directions == 1) ++*flagged_one;
    if (weak_frames != nullptr && r.icp_weak_directions > 0) ++*weak_frames;
  }
  std::vector<double> err;
  for (int i = 0; i < frames; ++i) {
    const auto k = static_cast<std::size_t>(i);
    err.push_back(odo.poses()[k].translation().x() - seq.gt[k].translation().x());
  }
  return err;
}

OdometryConfig plain_tunnel_config() {
  OdometryConfig cfg = tunnel_config();
  cfg.degeneracy_threshold = 0;
  return cfg;
}

TEST(OdometryTunnel, DegeneracyAwareKeepsThePredictionWherePlainIcpSlides) {
  // Deep inside the tunnel nothing in range varies along the axis. Plain ICP slides along the
  // axis by metres; the degeneracy-aware ICP keeps the prediction along it. Measured: plain
  // +35.7 m (CV) / -28.4 m (prior) at frame 39, aware -0.36 m / -0.017 m (hard threshold alone,
  // without the soft band and the fallback velocity: -0.46 m / -0.017 m).
  const int frames = 40;
  const auto seq = make_tunnel_sequence(-200.0, frames);
  int flagged = 0;
  const auto aware_cv = along_track_errors(seq, tunnel_config(), 1, &flagged);
  const auto plain_cv = along_track_errors(seq, plain_tunnel_config(), 1);
  const auto aware_prior = along_track_errors(seq, tunnel_config(), frames);
  const auto plain_prior = along_track_errors(seq, plain_tunnel_config(), frames);
  EXPECT_GT(std::abs(plain_cv.back()), 5.0);
  EXPECT_GT(std::abs(plain_prior.back()), 5.0);
  // Constant velocity from an exact first step: ideally 0; 1 % of the 58.5 m path.
  EXPECT_LT(std::abs(aware_cv.back()), 0.6);
  for (int i = 0; i < frames; ++i) {
    EXPECT_LT(std::abs(aware_prior[static_cast<std::size_t>(i)]), 0.03) << "frame " << i;
  }
  // The along-axis direction is flagged, alone, on (nearly) every frame from frame 2 on.
  EXPECT_GE(flagged, frames - 2 - 3);
}

TEST(OdometryTunnel, EntryFromTheForecourtBeatsPlainIcp) {
  // Entering the tunnel 5 m ahead (make_tunnel_scene(5)): the forecourt behind constrains the
  // axis less and less, frames 10-30 are weakly constrained (eigenvalue 0.005-0.01) and their
  // steps are biased by up to +-0.5 m. With the hard threshold alone the last such step was frozen
  // into the constant velocity: -7.65 m at frame 39 (prior on every frame: -0.91 m), plain ICP
  // -1.66 m (-1.11 m). The soft band and the fallback velocity: measured -0.77 m (-0.67 m).
  // Bounds: ~1.4x / 1.25x the measured values, below plain ICP's and the hard threshold's.
  const int frames = 40;
  const auto seq = make_tunnel_sequence(5.0, frames);
  int weak = 0;
  const auto aware_cv = along_track_errors(seq, tunnel_config(), 1, nullptr, &weak);
  const auto plain_cv = along_track_errors(seq, plain_tunnel_config(), 1);
  const auto aware_prior = along_track_errors(seq, tunnel_config(), frames);
  const auto plain_prior = along_track_errors(seq, plain_tunnel_config(), frames);
  EXPECT_GE(weak, 3);  // the soft band engaged
  EXPECT_LT(std::abs(aware_cv.back()), 1.1);
  EXPECT_LT(std::abs(aware_cv.back()), 0.7 * std::abs(plain_cv.back()));
  EXPECT_LT(std::abs(aware_prior.back()), 0.85);
  EXPECT_LT(std::abs(aware_prior.back()), std::abs(plain_prior.back()));
  for (int i = 0; i < frames; ++i) {  // no runaway on the way either
    EXPECT_LT(std::abs(aware_cv[static_cast<std::size_t>(i)]), 1.1) << "frame " << i;
  }
  OdometryConfig two_threads = tunnel_config();
  two_threads.num_threads = 2;
  EXPECT_EQ(along_track_errors(seq, two_threads, 1), aware_cv);  // bitwise, every frame
}

}  // namespace
