// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <cmath>
#include <numbers>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "snow/trajectory_eval.hpp"

namespace {

using Poses = std::vector<Eigen::Isometry3d>;

Eigen::Isometry3d pose(double x, double y, double z, double yaw_rad = 0) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, z);
  return T;
}

Poses straight(int n, double step_m) {
  Poses p;
  for (int i = 0; i < n; ++i) p.push_back(pose(i * step_m, 0, 0));
  return p;
}

TEST(TrajectoryEval, PerfectEstimateUpToRigidTransformScoresZero) {
  Poses gt;
  for (int i = 0; i < 20; ++i) gt.push_back(pose(i, 0.1 * i * i, 0.01 * i, 0.05 * i));
  const Eigen::Isometry3d offset = pose(5, -3, 2, 0.7);
  Poses est;
  for (const auto& P : gt) est.push_back(offset * P);
  const auto m = snow::evaluate_trajectory(gt, est);
  EXPECT_NEAR(m.ate_rmse_m, 0, 1e-9);
  EXPECT_NEAR(m.rpe_frame_trans_rmse_m, 0, 1e-9);
  EXPECT_NEAR(m.final_error_m, 0, 1e-9);  // re-anchoring removes the offset
  EXPECT_NEAR(m.final_rot_error_deg, 0, 1e-6);
}

TEST(TrajectoryEval, HandComputedStraightLineWithOneLongStep) {
  // gt x = 0,1,2,3; est x = 0,1,2,3.3.
  const Poses gt = straight(4, 1.0);
  Poses est = gt;
  est[3] = pose(3.3, 0, 0);
  const auto m = snow::evaluate_trajectory(gt, est);
  EXPECT_DOUBLE_EQ(m.path_length_m, 3.0);
  // Final error 0.3 m = 10 % of the path.
  EXPECT_NEAR(m.final_error_m, 0.3, 1e-12);
  EXPECT_NEAR(m.final_error_pct, 10.0, 1e-9);
  EXPECT_NEAR(m.final_error_xyz_m.x(), 0.3, 1e-12);
  // Per-frame errors 0, 0, 0.3 -> RMSE sqrt(0.09 / 3).
  EXPECT_NEAR(m.rpe_frame_trans_rmse_m, std::sqrt(0.03), 1e-12);
  // Collinear points: the best alignment shifts by the mean difference 0.075 along x, leaving
  // residuals -0.075 (x3) and 0.225: RMSE sqrt((3 * 0.075^2 + 0.225^2) / 4).
  EXPECT_NEAR(m.ate_rmse_m, std::sqrt((3 * 0.075 * 0.075 + 0.225 * 0.225) / 4), 1e-9);
  EXPECT_NEAR(m.ate_max_m, 0.225, 1e-9);
  // Every residual lies along the track.
  EXPECT_NEAR(m.ate_along_track_rmse_m, m.ate_rmse_m, 1e-9);
  EXPECT_NEAR(m.ate_cross_track_rmse_m, 0, 1e-6);
  EXPECT_NEAR(m.final_error_local_m.x(), 0.3, 1e-12);  // the last pose is unrotated
  EXPECT_EQ(m.rpe_distance_pairs, 0U);  // shorter than 10 m
  EXPECT_FALSE(m.kitti_t_err_pct.has_value());
}

TEST(TrajectoryEval, HandComputedCrossTrackResidualsAndLocalFinalError) {
  // gt x = 0..4; est y = a, -a, 0, -a, a: zero mean and uncorrelated with x, so the alignment
  // leaves them as they are (up to a turn about the track, which keeps their norms). All of it is
  // cross-track: RMSE sqrt(4 a^2 / 5).
  const double a = 0.1;
  const Poses gt = straight(5, 1.0);
  Poses est;
  const double ys[] = {a, -a, 0, -a, a};
  for (int i = 0; i < 5; ++i) est.push_back(pose(i, ys[i], 0));
  snow::TrajectoryEvalOptions opt;
  opt.reanchor = false;
  const auto m = snow::evaluate_trajectory(gt, est, opt);
  EXPECT_NEAR(m.ate_rmse_m, std::sqrt(4 * a * a / 5), 1e-9);
  EXPECT_NEAR(m.ate_cross_track_rmse_m, std::sqrt(4 * a * a / 5), 1e-9);
  EXPECT_NEAR(m.ate_along_track_rmse_m, 0, 1e-9);

  // A turn: the last gt pose faces +y (yaw 90 deg) and the estimate ends 0.2 m further along
  // world x, i.e. 0.2 m to the gt's right (local -y), and 0.05 m high.
  Poses gt2 = {pose(0, 0, 0), pose(1, 0, 0), pose(2, 0, 0, std::numbers::pi / 4), pose(2.5, 1, 0, std::numbers::pi / 2)};
  Poses est2 = gt2;
  est2.back().translation() += Eigen::Vector3d(0.2, 0, 0.05);
  const auto m2 = snow::evaluate_trajectory(gt2, est2, opt);
  EXPECT_NEAR(m2.final_error_local_m.x(), 0, 1e-12);
  EXPECT_NEAR(m2.final_error_local_m.y(), -0.2, 1e-12);
  EXPECT_NEAR(m2.final_error_local_m.z(), 0.05, 1e-12);
  EXPECT_NEAR(m2.final_error_xyz_m.x(), 0.2, 1e-12);
  // The split is exact: along^2 + cross^2 = ATE^2.
  EXPECT_NEAR(m2.ate_along_track_rmse_m * m2.ate_along_track_rmse_m +
                  m2.ate_cross_track_rmse_m * m2.ate_cross_track_rmse_m,
              m2.ate_rmse_m * m2.ate_rmse_m, 1e-12);
  EXPECT_GT(m2.ate_along_track_rmse_m, 0);
  EXPECT_GT(m2.ate_cross_track_rmse_m, 0);
  // A ground truth that does not move: all of the residual is cross-track, nothing is NaN.
  const Poses still(3, pose(1, 1, 0));
  Poses jitter = still;
  jitter[1].translation() += Eigen::Vector3d(0, 0.3, 0);
  const auto m3 = snow::evaluate_trajectory(still, jitter, opt);
  EXPECT_NEAR(m3.ate_along_track_rmse_m, 0, 1e-12);
  EXPECT_NEAR(m3.ate_cross_track_rmse_m, m3.ate_rmse_m, 1e-12);
  EXPECT_FALSE(std::isnan(m3.ate_rmse_m));
}

TEST(TrajectoryEval, ScaleErrorGivesMatchingDistanceRpeAndKittiMetric) {
  // 1 m steps over 300 m; the estimate moves 1 % too far: every segment has 1 % error.
  const Poses gt = straight(301, 1.0);
  const Poses est = straight(301, 1.01);
  const auto m = snow::evaluate_trajectory(gt, est);
  // Segments of 10 m: frames i -> i+10, error 0.1 m each, 291 of them.
  EXPECT_EQ(m.rpe_distance_pairs, 291U);
  EXPECT_NEAR(m.rpe_distance_trans_rmse_m, 0.1, 1e-9);
  EXPECT_NEAR(m.rpe_distance_trans_mean_pct, 1.0, 1e-9);
  EXPECT_NEAR(m.rpe_distance_rot_mean_deg, 0.0, 1e-9);
  ASSERT_TRUE(m.kitti_t_err_pct.has_value());
  // KITTI devkit: last frame is the first with distance > first + len, so segments are len+1 m
  // long (error 0.01 (len + 1)) divided by len.
  double sum = 0;
  std::size_t count = 0;
  for (std::size_t first = 0; first < 301; first += 10) {
    for (double len : {100.0, 200.0, 300.0}) {
      if (first + static_cast<std::size_t>(len) + 1 > 300) continue;
      sum += 0.01 * (len + 1) / len;
      ++count;
    }
  }
  EXPECT_EQ(m.kitti_segments, count);
  EXPECT_NEAR(*m.kitti_t_err_pct, 100 * sum / static_cast<double>(count), 1e-9);
  EXPECT_NEAR(*m.kitti_r_err_deg_per_100m, 0.0, 1e-9);
  EXPECT_NEAR(m.final_error_m, 3.0, 1e-9);
}

TEST(TrajectoryEval, HandComputedRotationError) {
  // gt: straight 4 m along x; est: same positions, heading off by 0.01 rad from frame 2.
  const Poses gt = straight(5, 1.0);
  Poses est = gt;
  for (std::size_t i = 2; i < est.size(); ++i) est[i] = pose(static_cast<double>(i), 0, 0, 0.01);
  const auto m = snow::evaluate_trajectory(gt, est);
  EXPECT_NEAR(m.final_rot_error_deg, 0.01 * 180 / std::numbers::pi, 1e-9);
  // Per-frame relative errors: step 1->2 has 0.01 rad rotation and the step 2->3 is taken in a
  // heading rotated by 0.01 rad: translation error |R(-0.01) * (1,0,0) - (1,0,0)| = 2 sin(0.005).
  const double rot = 0.01 * 180 / std::numbers::pi;
  EXPECT_NEAR(m.rpe_frame_rot_rmse_deg, std::sqrt(rot * rot / 4), 1e-9);
  const double t = 2 * std::sin(0.005);
  EXPECT_NEAR(m.rpe_frame_trans_rmse_m, std::sqrt(2 * t * t / 4), 1e-9);
}

TEST(TrajectoryEval, SubRangeIsReanchoredAtItsFirstFrame) {
  // The estimate is wrong by 1 m over frames 0-5, then exact in its steps: re-anchored at 5,
  // frames 5..9 have no error.
  const Poses gt = straight(10, 1.0);
  Poses est = gt;
  for (std::size_t i = 5; i < est.size(); ++i) est[i] = pose(static_cast<double>(i) + 1.0, 0, 0);
  snow::TrajectoryEvalOptions opt;
  opt.from_frame = 5;
  const auto m = snow::evaluate_trajectory(gt, est, opt);
  EXPECT_EQ(m.num_poses, 5U);
  EXPECT_NEAR(m.final_error_m, 0, 1e-12);
  EXPECT_NEAR(m.ate_rmse_m, 0, 1e-9);
  opt.from_frame = 0;
  opt.to_frame = 6;
  const auto m2 = snow::evaluate_trajectory(gt, est, opt);
  EXPECT_EQ(m2.num_poses, 7U);
  EXPECT_NEAR(m2.final_error_m, 1.0, 1e-12);
  opt.to_frame = 10;
  EXPECT_THROW((void)snow::evaluate_trajectory(gt, est, opt), std::invalid_argument);
  EXPECT_THROW((void)snow::evaluate_trajectory(gt, Poses(3), {}), std::invalid_argument);
}

TEST(TrajectoryEval, UmeyamaRecoversRigidTransform) {
  const Eigen::Isometry3d T = pose(1, 2, 3, 0.4);
  std::vector<Eigen::Vector3d> src = {{0, 0, 0}, {1, 0, 0}, {0, 2, 0}, {0, 0, 3}, {1, 1, 1}};
  std::vector<Eigen::Vector3d> dst;
  for (const auto& p : src) dst.push_back(T * p);
  EXPECT_TRUE(snow::umeyama_alignment(src, dst).isApprox(T, 1e-12));
}

TEST(TrajectoryEval, ChangePoseFrameConjugates) {
  const Eigen::Isometry3d Tr = pose(0.3, -0.1, 0.2, 1.2);
  const Poses lidar = {pose(0, 0, 0), pose(1, 0.5, 0, 0.1)};
  const Poses cam = snow::change_pose_frame(lidar, Tr);
  EXPECT_TRUE(cam[0].isApprox(Eigen::Isometry3d::Identity()));
  EXPECT_TRUE(cam[1].isApprox(Tr * lidar[1] * Tr.inverse()));
  const Poses back = snow::change_pose_frame(cam, Tr.inverse());
  EXPECT_TRUE(back[1].isApprox(lidar[1]));
}

TEST(TrajectoryEval, JsonHasEveryMetricAndNullForUndefinedKitti) {
  const auto m = snow::evaluate_trajectory(straight(4, 1.0), straight(4, 1.1));
  const auto j = nlohmann::json::parse(snow::to_json(m));
  EXPECT_NEAR(j.at("final_error_m").get<double>(), 0.3, 1e-9);
  EXPECT_TRUE(j.at("kitti_t_err_pct").is_null());
  EXPECT_EQ(j.at("num_poses").get<int>(), 4);
  for (const char* key : {"ate_rmse_m", "rpe_frame_trans_rmse_m", "rpe_distance_trans_rmse_m",
                          "final_error_xyz_m", "final_error_local_m", "ate_along_track_rmse_m",
                          "ate_cross_track_rmse_m", "path_length_m", "kitti_r_err_deg_per_100m"}) {
    EXPECT_TRUE(j.contains(key)) << key;
  }
}

}  // namespace
