// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// End-to-end tests of snow_odometry and snow_eval.
#include <cstdio>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "odometry_test_scene.hpp"
#include "snow/atomic_file.hpp"
#include "snow/io.hpp"
#include "support/test_support.hpp"

namespace {

using snow::test::run_tool;
using snow::test::TempDir;

std::string kitti_line(double x, double y, double z) {
  char buf[200];
  std::snprintf(buf, sizeof(buf), "1 0 0 %g 0 1 0 %g 0 0 1 %g\n", x, y, z);
  return buf;
}

TEST(SnowEvalCli, HandComputedMetricsAndJson) {
  TempDir dir;
  const auto gt = dir.write("gt.txt", kitti_line(0, 0, 0) + kitti_line(1, 0, 0) +
                                          kitti_line(2, 0, 0) + kitti_line(3, 0, 0));
  const auto est = dir.write("est.txt", kitti_line(0, 0, 0) + kitti_line(1, 0, 0) +
                                            kitti_line(2, 0, 0) + kitti_line(3.3, 0, 0));
  const auto json = dir.path() / "m.json";
  const auto r = run_tool("snow_eval", {"odometry", "--gt", gt.string(), "--est", est.string(),
                                        "--json", json.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("final error 0.3000 m"), std::string::npos) << r.out;
  const auto j = nlohmann::json::parse(snow::read_file(json));
  EXPECT_NEAR(j.at("final_error_m").get<double>(), 0.3, 1e-9);
  EXPECT_NEAR(j.at("ate_rmse_m").get<double>(), std::sqrt((3 * 0.075 * 0.075 + 0.225 * 0.225) / 4), 1e-9);
  // Re-anchored at frame 2: only the last step differs (0.3 m over 1 m).
  const auto r2 = run_tool("snow_eval", {"odometry", "--gt", gt.string(), "--est", est.string(),
                                         "--from", "2", "--json", json.string()});
  ASSERT_EQ(r2.exit_code, 0) << r2.err;
  const auto j2 = nlohmann::json::parse(snow::read_file(json));
  EXPECT_EQ(j2.at("num_poses").get<int>(), 2);
  EXPECT_NEAR(j2.at("final_error_m").get<double>(), 0.3, 1e-9);
  EXPECT_NEAR(j2.at("path_length_m").get<double>(), 1.0, 1e-12);
}

TEST(SnowEvalCli, CameraGroundTruthIsComparedInTheCameraFrame) {
  // KITTI-like Tr (x_lidar -> z_cam); the estimate is in the LiDAR frame, GT in the camera frame.
  TempDir dir;
  const auto calib = dir.write("calib.txt", "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nTr: 0 -1 0 0.1 0 0 -1 -0.2 1 0 0 -0.3\n");
  const auto gt = dir.write("gt.txt", kitti_line(0, 0, 0) + kitti_line(0, 0, 1) + kitti_line(0, 0, 2));
  const auto est = dir.write("est.txt", kitti_line(0, 0, 0) + kitti_line(1, 0, 0) + kitti_line(2, 0, 0));
  const auto ok = run_tool("snow_eval", {"odometry", "--gt", gt.string(), "--est", est.string(),
                                         "--calib", calib.string(), "--gt-frame", "camera"});
  ASSERT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_NE(ok.out.find("final error 0.0000 m"), std::string::npos) << ok.out;
  const auto no_calib = run_tool("snow_eval", {"odometry", "--gt", gt.string(), "--est",
                                               est.string(), "--gt-frame", "camera"});
  EXPECT_EQ(no_calib.exit_code, 2) << no_calib.err;
}

TEST(SnowEvalCli, RejectsBadInput) {
  TempDir dir;
  const auto gt = dir.write("gt.txt", kitti_line(0, 0, 0) + kitti_line(1, 0, 0));
  const auto longer = dir.write("est.txt", kitti_line(0, 0, 0) + kitti_line(1, 0, 0) + kitti_line(2, 0, 0));
  const auto bad = dir.write("bad.txt", "1 2 3\n");
  EXPECT_EQ(run_tool("snow_eval", {"odometry", "--gt", gt.string(), "--est", longer.string()}).exit_code, 3);
  const auto r = run_tool("snow_eval", {"odometry", "--gt", gt.string(), "--est", bad.string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("bad.txt"), std::string::npos) << r.err;
  EXPECT_EQ(run_tool("snow_eval", {"odometry", "--gt", gt.string()}).exit_code, 2);
  EXPECT_EQ(run_tool("snow_eval", {"odometry", "--gt", gt.string(), "--est", gt.string(), "--from", "5"}).exit_code, 2);
  EXPECT_EQ(run_tool("snow_eval", {}).exit_code, 2);
}

TEST(SnowOdometryCli, SyntheticFolderEndToEndAndEvaluated) {
  // 12 compensated synthetic sweeps as a folder of .bin clouds ("cloud" dataloader, 0.1 s
  // apart), odometry, then snow_eval against the known trajectory.
  TempDir dir;
  const auto scene = snow::test::make_street_scene();
  const snow::test::EgoMotion ego;
  const snow::test::LidarModel lidar;
  std::mt19937 rng(3);
  std::vector<Eigen::Isometry3d> gt;
  const Eigen::Isometry3d T0_inv = ego.T_world_lidar(0).inverse();
  for (int i = 0; i < 12; ++i) {
    char name[32];
    std::snprintf(name, sizeof(name), "scans/%06d.bin", i);
    snow::write_cloud_bin(dir.path() / name,
                          snow::test::simulate_sweep(scene, ego, lidar, 0.1 * i, false, rng));
    gt.push_back(T0_inv * ego.T_world_lidar(0.1 * i));
  }
  snow::write_poses_kitti(dir.path() / "gt.txt", gt);
  const auto poses = dir.path() / "poses.txt";
  const auto diag = dir.path() / "diag.tsv";
  const auto r = run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "scans").string(),
                                            "--output", poses.string(), "--diagnostics", diag.string(),
                                            "--threads", "1"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto est = snow::read_poses_kitti(poses);
  ASSERT_EQ(est.size(), 12U);
  EXPECT_TRUE(est[0].isApprox(Eigen::Isometry3d::Identity()));
  EXPECT_LT((est.back().translation() - gt.back().translation()).norm(), 0.1);
  EXPECT_NE(snow::read_file(diag).find("icp_ms"), std::string::npos);
  // Same input, same output, byte for byte (also with another thread count).
  const auto poses2 = dir.path() / "poses2.txt";
  ASSERT_EQ(run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "scans").string(),
                                       "--output", poses2.string(), "--threads", "2"})
                .exit_code,
            0);
  EXPECT_EQ(snow::read_file(poses), snow::read_file(poses2));
  const auto e = run_tool("snow_eval", {"odometry", "--gt", (dir.path() / "gt.txt").string(),
                                        "--est", poses.string()});
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_NE(e.out.find("ATE"), std::string::npos);
  // TUM output has the stamps.
  const auto tum = dir.path() / "poses.tum";
  ASSERT_EQ(run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "scans").string(),
                                       "--output", tum.string(), "--format", "tum"})
                .exit_code,
            0);
  std::vector<double> stamps;
  EXPECT_EQ(snow::read_poses_tum(tum, &stamps).size(), 12U);
}

TEST(SnowOdometryCli, RejectsUnknownConfigKeyNamingIt) {
  TempDir dir;
  const auto cfg = dir.write("cfg.json", R"({"voxel_sise_m": 1.0})");
  const auto out = dir.path() / "poses.txt";
  const auto r = run_tool("snow_odometry", {"--dataloader", "cloud", dir.path().string(), "--output",
                                            out.string(), "--config", cfg.string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("voxel_sise_m"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(out));
  const auto r2 = run_tool("snow_odometry", {"--dataloader", "cloud", dir.path().string(), "--output",
                                             out.string(), "--format", "ply"});
  EXPECT_EQ(r2.exit_code, 2);
  const auto r3 = run_tool("snow_odometry", {"--dataloader", "nope", dir.path().string(), "--output",
                                             out.string()});
  EXPECT_EQ(r3.exit_code, 3) << r3.err;
}

TEST(SnowOdometryCli, KittiCameraFramePosesEvaluate) {
  const auto root = snow::test::data_root() / "kitti-odometry";
  SNOW_REQUIRE_PATH(root / "sequences" / "00" / "velodyne" / "000049.bin");
  SNOW_REQUIRE_PATH(root / "poses" / "00.txt");
  TempDir dir;
  const auto poses = dir.path() / "cam.txt";
  const auto r = run_tool("snow_odometry", {"--dataloader", "kitti", "--sequence", "00", root.string(),
                                            "--output", poses.string(), "--frame", "camera"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto json = dir.path() / "m.json";
  const auto e = run_tool("snow_eval", {"odometry", "--gt", (root / "poses" / "00.txt").string(),
                                        "--est", poses.string(), "--gt-frame", "camera",
                                        "--est-frame", "camera", "--from", "15", "--json",
                                        json.string()});
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const auto j = nlohmann::json::parse(snow::read_file(json));
  // KISS-ICP: 0.091 m; libsnow 0.096 m, without deskewing the already compensated scans (the
  // ATE is the ground truth's along-track step at frames 40-49, docs/odometry.md).
  EXPECT_LT(j.at("ate_rmse_m").get<double>(), 0.101) << e.out;
  // Per-frame rotation error: 0.10 deg; deskewing the compensated scans again doubles it (0.21).
  EXPECT_LT(j.at("rpe_frame_rot_rmse_deg").get<double>(), 0.15) << e.out;
}

}  // namespace
