// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "odometry_test_scene.hpp"
#include "snow/deskew.hpp"
#include "snow/icp.hpp"
#include "snow/voxel_map.hpp"

namespace {

using snow::IcpConfig;
using snow::IcpResidual;
using snow::VoxelHashMap;
using Vec3 = Eigen::Vector3d;
using Vector6d = Eigen::Matrix<double, 6, 1>;

std::vector<Vec3> to_double(const snow::PointCloud& c) {
  std::vector<Vec3> out;
  for (const auto& p : c.xyz) out.push_back(p.cast<double>());
  return out;
}

double rotation_deg(const Eigen::Isometry3d& T) {
  return Eigen::AngleAxisd(T.rotation()).angle() * 180.0 / std::numbers::pi;
}

// One compensated sweep of the street scene, in the sensor frame.
std::vector<Vec3> street_sweep(double stamp_s, unsigned seed) {
  const auto scene = snow::test::make_street_scene();
  snow::test::EgoMotion ego;
  snow::test::LidarModel lidar;
  std::mt19937 rng(seed);
  return to_double(snow::test::simulate_sweep(scene, ego, lidar, stamp_s, false, rng));
}

class IcpRecovery : public ::testing::TestWithParam<IcpResidual> {};

TEST_P(IcpRecovery, RecoversKnownTransformOfNoisyCroppedCopy) {
  // Target: a sweep, all of it in the map. Source: the same cloud moved by a known transform,
  // with 1 cm noise added, a 90 degree sector removed (partial overlap) and downsampled.
  const std::vector<Vec3> target = street_sweep(0.0, 1);
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  T_target_source.linear() =
      (Eigen::AngleAxisd(0.05, Vec3::UnitZ()) * Eigen::AngleAxisd(0.01, Vec3::UnitX())).toRotationMatrix();
  T_target_source.translation() = Vec3(0.8, -0.3, 0.1);
  std::vector<Vec3> source;
  std::mt19937 rng(2);
  std::normal_distribution<double> noise(0.0, 0.01);
  for (const Vec3& p_target : target) {
    const Vec3 p_source = T_target_source.inverse() * p_target;
    if (p_source.x() > 0 && std::abs(p_source.y()) < p_source.x()) continue;  // crop front sector
    source.push_back(p_source + Vec3(noise(rng), noise(rng), noise(rng)));
  }
  ASSERT_GT(source.size(), 5000U);

  VoxelHashMap map(snow::VoxelMapConfig{.voxel_size_m = 1.0, .max_points_per_voxel = 100000,
                                         .min_point_distance_m = 0.0});
  map.add_points(target);
  IcpConfig cfg;
  cfg.residual = GetParam();
  cfg.max_correspondence_distance_m = 3.0;
  cfg.kernel_scale_m = 1.0;
  cfg.max_search_rings = 2;
  const auto result = snow::align_points_to_map(snow::voxel_downsample(source, 1.5), map,
                                                Eigen::Isometry3d::Identity(), cfg);
  const Eigen::Isometry3d error = T_target_source.inverse() * result.T_map_source;
  EXPECT_TRUE(result.converged);
  // 1 cm noise averaged over ~600 correspondences: millimetres.
  EXPECT_LT(error.translation().norm(), 0.005);
  EXPECT_LT(rotation_deg(error), 0.02);
  EXPECT_GT(result.num_correspondences, 500U);
  if (GetParam() == IcpResidual::kPlaneAware) {
    EXPECT_GT(result.num_plane_residuals, result.num_correspondences / 4);
  }
}

INSTANTIATE_TEST_SUITE_P(Residuals, IcpRecovery,
                         ::testing::Values(IcpResidual::kPointToPoint, IcpResidual::kPlaneAware));

// Two street sweeps 0.1 s apart: the later one (1.5 m voxels) against a map of the first
// (0.5 m), from a guess 0.9 m ahead.
struct StreetPair {
  std::vector<Vec3> source;
  VoxelHashMap map;
  Eigen::Isometry3d guess = Eigen::Isometry3d::Identity();
};

StreetPair street_pair() {
  StreetPair p;
  p.source = snow::voxel_downsample(street_sweep(0.1, 4), 1.5);
  p.map.add_points(snow::voxel_downsample(street_sweep(0.0, 1), 0.5));
  p.guess.translation() = Vec3(0.9, 0, 0);
  return p;
}

TEST(Icp, IdenticalResultForEveryThreadCount) {
  const StreetPair pair = street_pair();
  const std::vector<Vec3>& source = pair.source;
  const VoxelHashMap& map = pair.map;
  const Eigen::Isometry3d& guess = pair.guess;
  IcpConfig cfg;
  cfg.residual = IcpResidual::kPlaneAware;
  std::vector<Eigen::Matrix4d> results;
  for (int threads : {1, 2, 3, 0}) {
    cfg.num_threads = threads;
    results.push_back(snow::align_points_to_map(source, map, guess, cfg).T_map_source.matrix());
  }
  for (std::size_t i = 1; i < results.size(); ++i) {
    EXPECT_EQ(results[i], results[0]) << "thread setting " << i;  // bitwise
  }
}

// Deep in a tunnel (portal 200 m behind, beyond range): walls, floor and ceiling constrain
// everything but the translation along the axis (x). Map: five sweeps at exact poses (a single
// sweep constrains the roll too weakly); the guess 0.4 m off along the axis, 0.18 m across.
struct TunnelPair {
  std::vector<Vec3> source;
  VoxelHashMap map;
  Eigen::Isometry3d T_target_source = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d guess = Eigen::Isometry3d::Identity();
};

TunnelPair tunnel_pair() {
  const auto scene = snow::test::make_tunnel_scene(-200.0);
  const snow::test::EgoMotion ego = snow::test::tunnel_ego();
  const snow::test::LidarModel lidar = snow::test::tunnel_lidar();
  std::mt19937 rng(8);
  TunnelPair p;
  const Eigen::Isometry3d T_world_target = ego.T_world_lidar(0.0);
  for (int k = -4; k <= 0; ++k) {
    const Eigen::Isometry3d T_target_k = T_world_target.inverse() * ego.T_world_lidar(0.1 * k);
    std::vector<Vec3> sweep = snow::voxel_downsample(
        to_double(snow::test::simulate_sweep(scene, ego, lidar, 0.1 * k, false, rng)), 0.5);
    for (auto& q : sweep) q = T_target_k * q;
    p.map.add_points(sweep);
  }
  p.source = snow::voxel_downsample(
      to_double(snow::test::simulate_sweep(scene, ego, lidar, 0.1, false, rng)), 1.5);
  p.T_target_source = T_world_target.inverse() * ego.T_world_lidar(0.1);
  p.guess = p.T_target_source;
  p.guess.translation() += Vec3(0.4, 0.15, -0.1);
  return p;
}

IcpConfig tunnel_icp_config() {
  IcpConfig cfg;
  cfg.residual = IcpResidual::kPlaneAware;
  cfg.max_correspondence_distance_m = 2.0;
  cfg.kernel_scale_m = 0.5;
  return cfg;
}

TEST(IcpDegeneracy, FlagsExactlyTheTunnelAxisAndKeepsTheGuessAlongIt) {
  const TunnelPair pair = tunnel_pair();
  const std::vector<Vec3>& source = pair.source;
  const VoxelHashMap& map = pair.map;
  const Eigen::Isometry3d& T_target_source = pair.T_target_source;
  const Eigen::Isometry3d& guess = pair.guess;
  const IcpConfig cfg = tunnel_icp_config();
  const auto aware = snow::align_points_to_map(source, map, guess, cfg);
  ASSERT_EQ(aware.num_degenerate_directions, 1) << "min eigenvalue " << aware.min_eigenvalue;
  ASSERT_EQ(aware.degenerate_directions.size(), 1U);
  EXPECT_GT(std::abs(aware.degenerate_directions[0](0)), 0.99);  // [t, L omega]: t_x
  EXPECT_LT(aware.min_eigenvalue, cfg.degeneracy_threshold);
  EXPECT_GT(aware.scale_range_m, 5.0);
  EXPECT_TRUE(aware.converged);
  // Along the axis the guess is kept; across it the walls and the floor correct it.
  EXPECT_NEAR(aware.T_map_source.translation().x(), guess.translation().x(), 0.01);
  EXPECT_NEAR(aware.T_map_source.translation().y(), T_target_source.translation().y(), 0.02);
  EXPECT_NEAR(aware.T_map_source.translation().z(), T_target_source.translation().z(), 0.02);
  EXPECT_LT(rotation_deg(T_target_source.inverse() * aware.T_map_source), 0.1);
}

TEST(IcpDegeneracy, SoftBandIsContinuousAcrossTheThresholdAndAtItsTop) {
  // The axis eigenvalue lambda of the tunnel pair; thresholds placed around it. Just above the
  // hard threshold (alpha -> 0) the soft band keeps the guess like the hard threshold; at the
  // band's top (alpha -> 1) it is plain Gauss-Newton; in between the axis moves part of the way.
  const TunnelPair pair = tunnel_pair();
  IcpConfig cfg = tunnel_icp_config();
  const double lambda = snow::align_points_to_map(pair.source, pair.map, pair.guess, cfg).min_eigenvalue;
  ASSERT_GT(lambda, 0);
  const auto x_moved = [&](double threshold, double soft_threshold, int* weak) {
    cfg.degeneracy_threshold = threshold;
    cfg.degeneracy_soft_threshold = soft_threshold;
    const auto r = snow::align_points_to_map(pair.source, pair.map, pair.guess, cfg);
    if (weak != nullptr) *weak = r.num_weak_directions;
    return r.T_map_source.translation().x() - pair.guess.translation().x();
  };
  int weak = 0;
  const double hard = x_moved(lambda * (1 + 1e-9), 0, nullptr);          // degenerate: kept
  const double soft_bottom = x_moved(lambda * (1 - 1e-9), 2 * lambda, &weak);  // alpha ~ 1e-9
  EXPECT_EQ(weak, 1);
  const double plain = x_moved(0.5 * lambda, 0, nullptr);               // nothing degenerate
  const double soft_top = x_moved(0.5 * lambda, lambda * (1 + 1e-9), &weak);  // alpha ~ 1
  EXPECT_EQ(weak, 1);
  EXPECT_NEAR(hard, 0, 0.01);
  EXPECT_NEAR(soft_bottom, hard, 1e-3);
  EXPECT_NEAR(soft_top, plain, 1e-3);
  EXPECT_GT(std::abs(plain), 0.05);  // plain ICP slides along the axis
  // In between, the axis moves monotonically with alpha (alpha = 1/4, 1/2, 3/4).
  double last = soft_bottom;
  for (const double top : {2.5, 1.5, 7.0 / 6.0}) {
    const double moved = x_moved(0.5 * lambda, top * lambda, &weak);
    EXPECT_GT(std::abs(moved), std::abs(last)) << top;
    last = moved;
  }
  EXPECT_LT(std::abs(last), std::abs(plain));
}

TEST(IcpDegeneracy, WellConditionedSceneIsUnchanged) {
  // A street sweep is constrained in every direction: the analysis flags nothing, and the
  // result is bit-identical to plain Gauss-Newton without damping.
  const StreetPair pair = street_pair();
  const std::vector<Vec3>& source = pair.source;
  const VoxelHashMap& map = pair.map;
  const Eigen::Isometry3d& guess = pair.guess;
  IcpConfig cfg;
  cfg.residual = IcpResidual::kPlaneAware;
  cfg.degeneracy_soft_threshold = 0.008;  // LidarOdometry's soft band
  const auto aware = snow::align_points_to_map(source, map, guess, cfg);
  cfg.degeneracy_threshold = 0;
  cfg.damp_oscillation = false;
  const auto plain = snow::align_points_to_map(source, map, guess, cfg);
  EXPECT_EQ(aware.num_degenerate_directions, 0);
  EXPECT_EQ(aware.num_weak_directions, 0);
  EXPECT_GT(aware.min_eigenvalue, 0.008);
  EXPECT_EQ(aware.damped_iterations, 0);
  EXPECT_EQ(aware.T_map_source.matrix(), plain.T_map_source.matrix());  // bitwise
  EXPECT_EQ(aware.iterations, plain.iterations);
}

TEST(Icp, EmptyMapOrSourceReturnsGuess) {
  Eigen::Isometry3d guess = Eigen::Isometry3d::Identity();
  guess.translation() = Vec3(1, 2, 3);
  VoxelHashMap map;
  const auto r = snow::align_points_to_map({Vec3(1, 1, 1)}, map, guess);
  EXPECT_EQ(r.iterations, 0);
  EXPECT_TRUE(r.T_map_source.isApprox(guess));
  map.add_points({Vec3(0, 0, 0)});
  const auto r2 = snow::align_points_to_map({}, map, guess);
  EXPECT_EQ(r2.iterations, 0);
  EXPECT_TRUE(r2.T_map_source.isApprox(guess));
}

TEST(Se3, ExpLogRoundTrip) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (int i = 0; i < 100; ++i) {
    Vector6d xi;
    for (int k = 0; k < 6; ++k) xi(k) = u(rng) * (k < 3 ? 5.0 : 1.5);
    if (i == 0) xi.tail<3>().setZero();
    if (i == 1) xi.tail<3>() = Vec3(1e-10, 0, 0);
    const Vector6d back = snow::se3_log(snow::se3_exp(xi));
    EXPECT_LT((back - xi).norm(), 1e-9) << xi.transpose();
  }
  // exp of a pure rotation about z by 90 degrees with translation along the arc.
  Vector6d xi = Vector6d::Zero();
  xi(5) = std::numbers::pi / 2;
  xi(0) = std::numbers::pi / 2;  // unit-radius arc of length pi/2
  const Eigen::Isometry3d T = snow::se3_exp(xi);
  EXPECT_NEAR(T.translation().x(), 1.0, 1e-12);
  EXPECT_NEAR(T.translation().y(), 1.0, 1e-12);
}

TEST(VoxelDownsample, KeepsFirstPointPerVoxelInInputOrder) {
  const std::vector<Vec3> pts = {Vec3(0.1, 0.1, 0.1), Vec3(0.9, 0.9, 0.9), Vec3(1.1, 0, 0),
                                 Vec3(-0.1, 0, 0), Vec3(0.5, 0.5, 0.5), Vec3(1.9, 0.2, 0.3)};
  const auto idx = snow::voxel_downsample_indices(pts, 1.0);
  EXPECT_EQ(idx, (std::vector<std::size_t>{0, 2, 3}));
  EXPECT_TRUE(snow::voxel_downsample({}, 1.0).empty());
}

TEST(VoxelHashMap, NearestMatchesBruteForceWithinSearchedShells) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  std::vector<Vec3> pts;
  for (int i = 0; i < 3000; ++i) pts.emplace_back(u(rng), u(rng), 0.3 * u(rng));
  VoxelHashMap map(snow::VoxelMapConfig{.voxel_size_m = 1.0, .max_points_per_voxel = 1000,
                                         .min_point_distance_m = 0.0});
  map.add_points(pts);
  ASSERT_EQ(map.num_points(), pts.size());
  for (int rings : {1, 2, 3}) {
    // Every point closer than rings * voxel lies in a searched shell, so the search is exact.
    const double max_d = rings * 1.0;
    for (int q = 0; q < 500; ++q) {
      const Vec3 query(u(rng) * 1.2, u(rng) * 1.2, u(rng));
      double best = max_d;
      for (const auto& p : pts) best = std::min(best, (p - query).norm());
      const auto nn = map.nearest(query, max_d, rings);
      if (best >= max_d) {
        EXPECT_FALSE(nn.has_value());
      } else {
        ASSERT_TRUE(nn.has_value());
        EXPECT_DOUBLE_EQ(nn->distance_m, best);
      }
    }
  }
}

TEST(VoxelHashMap, CapsPointsPerVoxelAndRemovesFarVoxels) {
  VoxelHashMap map(snow::VoxelMapConfig{.voxel_size_m = 1.0, .max_points_per_voxel = 4});
  std::vector<Vec3> pts;
  for (int i = 0; i < 10; ++i) pts.emplace_back(0.05 + 0.09 * i, 0.5, 0.5);  // 9 cm apart
  pts.emplace_back(50.5, 0.5, 0.5);
  map.add_points(pts);
  // Min spacing sqrt(1/4) = 0.5 m keeps points 0 and 6 of the row; the far voxel keeps its point.
  EXPECT_EQ(map.num_voxels(), 2U);
  EXPECT_EQ(map.num_points(), 3U);
  map.remove_far(Vec3::Zero(), 10.0);
  EXPECT_EQ(map.num_voxels(), 1U);
  const auto nn = map.nearest(Vec3(50.5, 0.5, 0.5), 5.0, 3);
  EXPECT_FALSE(nn.has_value());
  EXPECT_TRUE(map.nearest(Vec3(0.1, 0.5, 0.5), 1.0, 1).has_value());
}

TEST(VoxelHashMap, EstimatesGroundNormal) {
  VoxelHashMap map;
  std::vector<Vec3> pts;
  for (int i = 0; i < 5; ++i) {
    for (int j = 0; j < 5; ++j) pts.emplace_back(0.1 + 0.22 * i, 0.1 + 0.22 * j, 0.3);
  }
  map.add_points(pts);
  const auto nn = map.nearest(Vec3(0.5, 0.5, 0.6), 1.0, 1);
  ASSERT_TRUE(nn.has_value());
  ASSERT_TRUE(nn->normal.has_value());
  EXPECT_NEAR(std::abs(nn->normal->z()), 1.0, 1e-9);
}

TEST(Deskew, AzimuthTimesSpanTheSweepClockwise) {
  const std::vector<Vec3> pts = {Vec3(-1, 1e-9, 0), Vec3(0, 1, 0), Vec3(1, 0, 0), Vec3(0, -1, 0),
                                 Vec3(-1, -1e-9, 0)};
  const auto t = snow::azimuth_point_times(pts, 0.1);
  EXPECT_NEAR(t[0], -0.05, 1e-6);  // behind, start of sweep
  EXPECT_NEAR(t[1], -0.025, 1e-12);
  EXPECT_NEAR(t[2], 0.0, 1e-12);  // forward: the stamp
  EXPECT_NEAR(t[3], 0.025, 1e-12);
  EXPECT_NEAR(t[4], 0.05, 1e-6);
  const auto ccw = snow::azimuth_point_times(pts, 0.1, snow::SpinDirection::kCounterClockwise);
  EXPECT_NEAR(ccw[1], 0.025, 1e-12);
}

TEST(Deskew, AzimuthTimesShiftByThePhase) {
  // nuScenes LIDAR_TOP (x right, y forward), stamped at the end of a 0.05 s clockwise sweep that
  // starts and ends at -x: +x is crossed at -T/2, the front (+y) at -3T/4, the back (-y) at -T/4.
  const std::vector<Vec3> pts = {Vec3(-1, 1e-9, 0), Vec3(0, 1, 0), Vec3(1, 0, 0), Vec3(0, -1, 0),
                                 Vec3(-1, -1e-9, 0), Vec3(1, -1, 0)};
  const double period_s = 0.05;
  const auto t = snow::azimuth_point_times(pts, period_s, snow::SpinDirection::kClockwise, -0.025);
  EXPECT_NEAR(t[0], -0.05, 1e-6);  // left, start of the sweep
  EXPECT_NEAR(t[1], -0.0375, 1e-12);  // front
  EXPECT_NEAR(t[2], -0.025, 1e-12);   // right: the phase
  EXPECT_NEAR(t[3], -0.0125, 1e-12);  // back
  EXPECT_NEAR(t[4], 0.0, 1e-6);       // left again, end of the sweep: the stamp
  EXPECT_NEAR(t[5], -0.01875, 1e-12); // back right, azimuth -pi/4
  // The phase is a pure shift: every time moves by the same amount, the default is no shift.
  const auto t0 = snow::azimuth_point_times(pts, period_s);
  const auto ccw = snow::azimuth_point_times(pts, period_s, snow::SpinDirection::kCounterClockwise, 0.01);
  const auto ccw0 = snow::azimuth_point_times(pts, period_s, snow::SpinDirection::kCounterClockwise);
  for (std::size_t i = 0; i < pts.size(); ++i) {
    EXPECT_NEAR(t[i] - t0[i], -0.025, 1e-15) << i;
    EXPECT_NEAR(ccw[i] - ccw0[i], 0.01, 1e-15) << i;
  }
  EXPECT_THROW((void)snow::azimuth_point_times(pts, period_s, snow::SpinDirection::kClockwise,
                                               std::numeric_limits<double>::quiet_NaN()),
               std::invalid_argument);
}

TEST(Deskew, UndoesConstantVelocitySkew) {
  // Scene points seen from a sensor moving at 10 m/s with 0.3 rad/s yaw: point i is measured at
  // time t_i from pose exp(xi t_i). Deskewing to t = 0 must give the points seen from pose 0.
  Vector6d xi;
  xi << 10, 0.2, 0, 0, 0, 0.3;
  std::vector<Vec3> world;
  std::vector<double> times;
  for (int i = 0; i < 200; ++i) {
    world.emplace_back(10 * std::cos(0.1 * i), 10 * std::sin(0.1 * i), 0.01 * i - 1);
    times.push_back(-0.05 + 0.1 * i / 199.0);
  }
  std::vector<Vec3> measured;
  for (std::size_t i = 0; i < world.size(); ++i) {
    measured.push_back(snow::se3_exp(xi * times[i]).inverse() * world[i]);
  }
  const auto fixed = snow::deskew_points(measured, times, xi, 0.0);
  for (std::size_t i = 0; i < world.size(); ++i) EXPECT_LT((fixed[i] - world[i]).norm(), 1e-9);
  // Reference time at the sweep end: points are expressed in the end pose.
  const auto at_end = snow::deskew_points(measured, times, xi, 0.05);
  const Eigen::Isometry3d T_end_0 = snow::se3_exp(xi * 0.05).inverse();
  for (std::size_t i = 0; i < world.size(); ++i) {
    EXPECT_LT((at_end[i] - T_end_0 * world[i]).norm(), 1e-9);
  }
}

TEST(Deskew, VerticalCorrectionTiltsBeamsUpByTheAngle) {
  const std::vector<Vec3> pts = {Vec3(10, 0, 0), Vec3(3, -4, -1), Vec3(0, 0, 2)};
  const auto out = snow::apply_vertical_angle_correction(pts, 0.205);
  for (std::size_t i = 0; i < 2; ++i) {
    EXPECT_NEAR(out[i].norm(), pts[i].norm(), 1e-12);
    const double angle = std::acos(out[i].normalized().dot(pts[i].normalized())) * 180 / std::numbers::pi;
    EXPECT_NEAR(angle, 0.205, 1e-9);
    const double el_in = std::atan2(pts[i].z(), pts[i].head<2>().norm());
    const double el_out = std::atan2(out[i].z(), out[i].head<2>().norm());
    EXPECT_GT(el_out, el_in);
    EXPECT_NEAR(std::atan2(out[i].y(), out[i].x()), std::atan2(pts[i].y(), pts[i].x()), 1e-12);
  }
  EXPECT_EQ(out[2], pts[2]);  // on the axis: unchanged
}

}  // namespace
