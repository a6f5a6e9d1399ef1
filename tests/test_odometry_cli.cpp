// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// End-to-end tests of snow_odometry and snow_eval.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <random>
#include <sstream>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "odometry_test_scene.hpp"
#include "snow/atomic_file.hpp"
#include "snow/io.hpp"
#include "snow/voxel_map.hpp"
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

// Writes `frames` compensated sweeps of the test street as .bin files below `folder` (0.1 s
// apart; reversed: the same stretch driven backwards, half a frame off) and returns the ground
// truth in the frame of the forward pass's first pose.
std::vector<Eigen::Isometry3d> write_street(const std::filesystem::path& folder, int frames,
                                            bool reversed, unsigned seed) {
  const auto scene = snow::test::make_street_scene();
  const snow::test::EgoMotion ego;
  const snow::test::LidarModel lidar;
  std::mt19937 rng(seed);
  std::vector<Eigen::Isometry3d> gt;
  const Eigen::Isometry3d T0_inv = ego.T_world_lidar(0).inverse();
  for (int i = 0; i < frames; ++i) {
    const double t = reversed ? 0.1 * (frames - 1) - 0.05 - 0.1 * i : 0.1 * i;
    char name[32];
    std::snprintf(name, sizeof(name), "%06d.bin", i);
    snow::write_cloud_bin(folder / name, snow::test::simulate_sweep(scene, ego, lidar, t, false, rng));
    gt.push_back(T0_inv * ego.T_world_lidar(t));
  }
  return gt;
}

TEST(SnowOdometryCli, MapExportIsDeterministicAndLocalisesAReversedPass) {
  TempDir dir;
  write_street(dir.path() / "fwd", 12, false, 5);
  const auto gt_rev = write_street(dir.path() / "rev", 12, true, 6);
  const auto cfg = dir.write("cfg.json", R"({"deskew": false})");  // compensated sweeps
  const auto map = dir.path() / "map.ply";
  const auto map2 = dir.path() / "map2.ply";
  const auto run_fwd = [&](const std::filesystem::path& out, const char* threads) {
    return run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "fwd").string(), "--output",
                                      (dir.path() / "fwd.txt").string(), "--config", cfg.string(),
                                      "--map", out.string(), "--threads", threads});
  };
  const auto r = run_fwd(map, "1");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("map "), std::string::npos) << r.err;
  ASSERT_EQ(run_fwd(map2, "2").exit_code, 0);
  const std::string bytes = snow::read_file(map);
  EXPECT_EQ(bytes, snow::read_file(map2));  // byte-identical across thread counts
  EXPECT_EQ(bytes.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0U);
  const auto cloud = snow::read_cloud(map).cloud;
  ASSERT_GT(cloud.size(), 10000U);
  // A coarser voxel keeps fewer points.
  const auto coarse = dir.path() / "coarse.ply";
  ASSERT_EQ(run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "fwd").string(), "--output",
                                       (dir.path() / "fwd.txt").string(), "--config", cfg.string(),
                                       "--map", coarse.string(), "--map-voxel-m", "0.5"})
                .exit_code,
            0);
  EXPECT_LT(snow::read_cloud(coarse).cloud.size(), cloud.size() / 2);

  // --map-bev alone: the bird's-eye view of the same map, no PLY. Deterministic; the trajectory
  // (white) is drawn on the map.
  const auto bev = dir.path() / "bev.png";
  const auto run_bev = [&](const char* threads) {
    return run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "fwd").string(), "--output",
                                      (dir.path() / "fwd.txt").string(), "--config", cfg.string(),
                                      "--map-bev", bev.string(), "--map-bev-px-m", "0.2", "--threads", threads});
  };
  ASSERT_EQ(run_bev("1").exit_code, 0);
  const std::string bev_bytes = snow::read_file(bev);
  ASSERT_EQ(run_bev("2").exit_code, 0);
  EXPECT_EQ(bev_bytes, snow::read_file(bev));
  {
    const cv::Mat3b img = cv::imread(bev.string(), cv::IMREAD_COLOR);
    ASSERT_FALSE(img.empty());
    int coloured = 0;
    int white = 0;
    for (int v = 0; v < img.rows; ++v) {
      for (int u = 0; u < img.cols; ++u) {
        coloured += img(v, u) != cv::Vec3b(0, 0, 0) ? 1 : 0;
        white += img(v, u) == cv::Vec3b(255, 255, 255) ? 1 : 0;
      }
    }
    // Ground and walls cover about 3 % of the scene's 176 m x 156 m extent (20k pixels at 0.2 m);
    // the 1.1 m path leaves a line of white pixels.
    EXPECT_GT(coloured, img.rows * img.cols / 50) << img.cols << "x" << img.rows;
    EXPECT_GT(white, 3);
  }
  // A bad pixel size is a usage error; a PNG path that is a folder fails and writes no poses.
  const auto bev_fail = dir.path() / "bev_fail.txt";
  EXPECT_EQ(run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "fwd").string(), "--output",
                                       bev_fail.string(), "--map-bev", bev.string(), "--map-bev-px-m", "0"})
                .exit_code,
            2);
  const auto rf = run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "fwd").string(), "--output",
                                             bev_fail.string(), "--config", cfg.string(), "--map-bev",
                                             dir.path().string()});
  EXPECT_NE(rf.exit_code, 0);
  EXPECT_FALSE(std::filesystem::exists(bev_fail)) << rf.err;

  // Localise the reversed pass in the map from 0.4 m and 2 deg off its true start.
  const Eigen::Vector3d t0 = gt_rev.front().translation();
  const double yaw0_deg = std::atan2(gt_rev.front().linear()(1, 0), gt_rev.front().linear()(0, 0)) * 180.0 / std::numbers::pi;
  char pose[160];
  std::snprintf(pose, sizeof(pose), "%.6f %.6f %.6f 0 0 %.6f", t0.x() + 0.3, t0.y() - 0.25, t0.z(), yaw0_deg + 2.0);
  const auto loc = dir.path() / "loc.txt";
  const auto loc_map = dir.path() / "loc_map.ply";  // a map re-exported in the prior map's frame
  const auto loc_diag = dir.path() / "loc.tsv";
  const auto rl = run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "rev").string(), "--output",
                                             loc.string(), "--config", cfg.string(), "--prior-map",
                                             map.string(), "--initial-pose", pose, "--threads", "1",
                                             "--map", loc_map.string(), "--diagnostics", loc_diag.string()});
  ASSERT_EQ(rl.exit_code, 0) << rl.err;
  EXPECT_NE(rl.err.find("localisation: 12 localised, 0 outside the map, 0 lost of 12 frames"), std::string::npos) << rl.err;
  {
    // The diagnostics end with the localisation columns; every frame of this pass is localised.
    std::istringstream tsv(snow::read_file(loc_diag));
    std::string line;
    std::getline(tsv, line);
    EXPECT_NE(line.find("\tlocalisation\tmap_coverage\tinlier_rms_m\tinlier_plane_rms_m\tprior_correction_m\tprior_correction_deg"),
              std::string::npos) << line;
    int rows = 0;
    while (std::getline(tsv, line)) {
      ++rows;
      EXPECT_NE(line.find("\tlocalised\t"), std::string::npos) << line;
    }
    EXPECT_EQ(rows, 12);
  }
  {
    // A start 90 deg off (the first 3 frames of the pass): placed at frame 0 by the global
    // relocalisation; with it off, never localised: exit 4, a message, nothing written.
    std::snprintf(pose, sizeof(pose), "%.6f %.6f %.6f 0 0 %.6f", t0.x(), t0.y(), t0.z(), yaw0_deg + 90.0);
    std::filesystem::create_directories(dir.path() / "rev3");
    for (const char* name : {"000000.bin", "000001.bin", "000002.bin"}) {
      std::filesystem::copy_file(dir.path() / "rev" / name, dir.path() / "rev3" / name);
    }
    const auto found = dir.path() / "found.txt";
    const auto found_diag = dir.path() / "found.tsv";
    const auto rfound = run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "rev3").string(), "--output",
                                               found.string(), "--config", cfg.string(), "--prior-map",
                                               map.string(), "--initial-pose", pose, "--threads", "1",
                                               "--diagnostics", found_diag.string()});
    ASSERT_EQ(rfound.exit_code, 0) << rfound.err;
    EXPECT_NE(rfound.err.find("localisation: 3 localised, 0 outside the map, 0 lost of 3 frames (1 placed by global relocalisation)"),
              std::string::npos) << rfound.err;
    EXPECT_NE(rfound.err.find("frame 0 relocalised globally"), std::string::npos) << rfound.err;
    const auto placed = snow::read_poses_kitti(found);
    const auto right = snow::read_poses_kitti(loc);
    ASSERT_EQ(placed.size(), 3U);
    for (std::size_t i = 0; i < 3; ++i) EXPECT_LT((placed[i].translation() - right[i].translation()).norm(), 0.05) << i;
    std::istringstream tsv(snow::read_file(found_diag));
    std::string line;
    std::getline(tsv, line);
    EXPECT_NE(line.find("\tweak_directions\trelocalisation\trelocalise_ms"), std::string::npos) << line;
    std::getline(tsv, line);
    EXPECT_NE(line.find("\tlocalised\t"), std::string::npos) << line;
    EXPECT_NE(line.find("\trelocalised\t"), std::string::npos) << line;

    const auto local_cfg = dir.write("local.json", R"({"deskew": false, "localisation_relocalise_interval_frames": 0})");
    const auto lost = dir.path() / "lost.txt";
    const auto rx = run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "rev3").string(), "--output",
                                               lost.string(), "--config", local_cfg.string(), "--prior-map",
                                               map.string(), "--initial-pose", pose, "--threads", "1"});
    EXPECT_EQ(rx.exit_code, 4) << rx.err;
    EXPECT_NE(rx.err.find("no frame was localised in " + map.string()), std::string::npos) << rx.err;
    EXPECT_NE(rx.err.find("global relocalisation is off"), std::string::npos) << rx.err;
    EXPECT_NE(rx.err.find("frame 0 lost"), std::string::npos) << rx.err;  // the library's warning
    EXPECT_FALSE(std::filesystem::exists(lost));
  }
  {
    // Its points lie on the prior map's surfaces: median point-to-plane distance (where the
    // nearest map voxel is planar) 7.6 mm measured, against 0.14 m to the nearest point (sampling).
    snow::VoxelHashMap prior;
    std::vector<Eigen::Vector3d> pts;
    for (const auto& q : cloud.xyz) pts.push_back(q.cast<double>());
    prior.add_points(pts);
    std::vector<double> d;
    for (const auto& q : snow::read_cloud(loc_map).cloud.xyz) {
      const auto n = prior.nearest(q.cast<double>(), 2.0, 2);
      if (!n) {
        d.push_back(2.0);
      } else if (n->normal) {
        d.push_back(std::abs(n->normal->dot(q.cast<double>() - n->point)));
      }
    }
    ASSERT_GT(d.size(), 5000U);
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
    EXPECT_LT(d[d.size() / 2], 0.03);
  }
  const auto est = snow::read_poses_kitti(loc);
  ASSERT_EQ(est.size(), gt_rev.size());
  // Poses are in the map frame (no re-anchoring): within the map's own error (a few cm over
  // this 12 m stretch) plus the localisation's 2 cm, at the start as at the end.
  for (std::size_t i = 0; i < est.size(); ++i) {
    EXPECT_LT((est[i].translation() - gt_rev[i].translation()).norm(), 0.08) << i;
  }
  // The same start as 12 KITTI numbers gives the same poses.
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd((yaw0_deg + 2.0) * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(t0.x() + 0.3, t0.y() - 0.25, t0.z());
  std::string kitti;
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 4; ++col) {
      char num[40];
      std::snprintf(num, sizeof(num), "%.9f ", T.matrix()(row, col));
      kitti += num;
    }
  }
  const auto loc2 = dir.path() / "loc2.txt";
  ASSERT_EQ(run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "rev").string(), "--output",
                                       loc2.string(), "--config", cfg.string(), "--prior-map",
                                       map.string(), "--initial-pose", kitti, "--threads", "1"})
                .exit_code,
            0);
  const auto est2 = snow::read_poses_kitti(loc2);
  for (std::size_t i = 0; i < est.size(); ++i) {
    EXPECT_LT((est[i].translation() - est2[i].translation()).norm(), 1e-4) << i;
  }
}

TEST(SnowOdometryCli, RejectsBadPriorMapAndInitialPoseWritingNothing) {
  TempDir dir;
  write_street(dir.path() / "scans", 2, false, 5);
  const auto out = dir.path() / "poses.txt";
  const auto map_out = dir.path() / "map.ply";
  const auto base = [&](std::vector<std::string> extra) {
    std::vector<std::string> args = {"--dataloader", "cloud", (dir.path() / "scans").string(),
                                     "--output", out.string(), "--map", map_out.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return run_tool("snow_odometry", args);
  };
  const auto expect_fails = [&](std::vector<std::string> extra, int code, const std::string& named) {
    const auto r = base(extra);
    EXPECT_EQ(r.exit_code, code) << r.err;
    EXPECT_NE(r.err.find(named), std::string::npos) << r.err;
    EXPECT_FALSE(std::filesystem::exists(out));
    EXPECT_FALSE(std::filesystem::exists(map_out));
  };
  expect_fails({"--prior-map", (dir.path() / "missing.ply").string()}, 3, "missing.ply");
  const auto corrupt = dir.write("corrupt.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 1000\n"
                                                "property float x\nproperty float y\nproperty float z\n"
                                                "end_header\nshort");
  expect_fails({"--prior-map", corrupt.string()}, 3, "corrupt.ply");
  const auto garbage = dir.write("garbage.ply", "not a ply file\n");
  expect_fails({"--prior-map", garbage.string()}, 3, "garbage.ply");
  const auto empty = dir.write("empty.ply", "ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\n"
                                            "property float y\nproperty float z\nend_header\n");
  expect_fails({"--prior-map", empty.string()}, 3, "empty.ply");
  const auto good = dir.write("good.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n"
                                           "property float y\nproperty float z\nend_header\n1 2 3\n");
  expect_fails({"--prior-map", good.string(), "--initial-pose", "1 2 x 0 0 0"}, 2, "--initial-pose");
  expect_fails({"--prior-map", good.string(), "--initial-pose", "1 2 3 0 0"}, 2, "--initial-pose");
  expect_fails({"--prior-map", good.string(), "--initial-pose", "1 0 0 0 0 2 0 0 0 0 1 0"}, 2, "rotation");
  expect_fails({"--initial-pose", "0 0 0 0 0 0"}, 2, "--prior-map");
  expect_fails({"--prior-map", good.string(), "--slam"}, 2, "--slam");
  expect_fails({"--map-voxel-m", "0"}, 2, "--map-voxel-m");
  const auto r = run_tool("snow_odometry", {"--dataloader", "cloud", (dir.path() / "scans").string(),
                                            "--output", out.string(), "--map-voxel-m", "0.3"});
  EXPECT_EQ(r.exit_code, 2) << r.err;  // --map-voxel-m needs --map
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
  // The split that says so: along-track 0.093, cross-track 0.027 m (heading, lateral, vertical).
  EXPECT_GT(j.at("ate_along_track_rmse_m").get<double>(), 3 * j.at("ate_cross_track_rmse_m").get<double>())
      << e.out;
  EXPECT_LT(j.at("ate_cross_track_rmse_m").get<double>(), 0.04) << e.out;
  // Per-frame rotation error: 0.10 deg; deskewing the compensated scans again doubles it (0.21).
  EXPECT_LT(j.at("rpe_frame_rot_rmse_deg").get<double>(), 0.15) << e.out;
}

TEST(SnowOdometryCli, KittiMapExportAndLocalisationInIt) {
  const auto root = snow::test::data_root() / "kitti-odometry";
  SNOW_REQUIRE_PATH(root / "sequences" / "00" / "velodyne" / "000049.bin");
  SNOW_REQUIRE_PATH(root / "poses" / "00.txt");
  TempDir dir;
  const auto odo = dir.path() / "odo.txt";
  const auto map = dir.path() / "map.ply";
  const auto r = run_tool("snow_odometry", {"--dataloader", "kitti", "--sequence", "00", root.string(),
                                            "--output", odo.string(), "--map", map.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto cloud = snow::read_cloud(map).cloud;
  EXPECT_GT(cloud.size(), 100000U);  // measured 153,513 at 0.2 m
  // Localise the same 50 frames in the map from frame 0's pose (the map frame's origin).
  const auto loc = dir.path() / "loc.txt";
  const auto rl = run_tool("snow_odometry", {"--dataloader", "kitti", "--sequence", "00", root.string(),
                                             "--output", loc.string(), "--prior-map", map.string()});
  ASSERT_EQ(rl.exit_code, 0) << rl.err;
  const auto json = dir.path() / "m.json";
  const auto eval = [&](const std::filesystem::path& est) {
    const auto e = run_tool("snow_eval", {"odometry", "--gt", (root / "poses" / "00.txt").string(),
                                          "--est", est.string(), "--calib",
                                          (root / "sequences" / "00" / "calib.txt").string(),
                                          "--gt-frame", "camera", "--from", "15", "--json", json.string()});
    EXPECT_EQ(e.exit_code, 0) << e.err;
    return nlohmann::json::parse(snow::read_file(json));
  };
  const auto jo = eval(odo);
  const auto jl = eval(loc);
  // The map carries the odometry's own trajectory error, so localising the same frames in it
  // reproduces the odometry (docs/odometry.md: 0.096 m vs 0.096 m ATE on 15-49).
  EXPECT_LT(jl.at("ate_rmse_m").get<double>(), 0.101);
  EXPECT_NEAR(jl.at("final_error_m").get<double>(), jo.at("final_error_m").get<double>(), 0.05);
  const auto poses = snow::read_poses_kitti(loc);
  ASSERT_EQ(poses.size(), 50U);
  EXPECT_LT(poses.front().translation().norm(), 0.05);  // frame 0 registered near the origin
}

}  // namespace
