// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// map_crispness (ground-truth-free registration quality) and `snow_eval crispness`. The KITTI test
// uses ../shared/data/kitti-odometry (KITTI odometry, CC BY-NC-SA 3.0) and skips without it.
#include <cstdio>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "snow/atomic_file.hpp"
#include "snow/map_crispness.hpp"
#include "support/test_support.hpp"

namespace {

using snow::test::run_tool;
using snow::test::TempDir;

// Three sweeps sampling the plane z = 0 on a 5 cm grid (3 x 3 m), each with N(0, sigma) noise in z;
// sweep 2 is lifted by `offset_m`.
void plane_sweeps(double sigma_m, double offset_m, std::vector<Eigen::Vector3d>& points,
                  std::vector<std::uint32_t>& sweep) {
  std::mt19937 rng(7);
  std::normal_distribution<double> noise(0.0, sigma_m);
  for (std::uint32_t s = 0; s < 3; ++s) {
    for (int i = 0; i < 60; ++i) {
      for (int j = 0; j < 60; ++j) {
        // Interleaved grids (each sweep offset by 1/3 cell), as sweeps from different positions.
        const double x = 0.05 * i + 0.0167 * s;
        const double y = 0.05 * j + 0.0167 * s;
        points.emplace_back(x, y, noise(rng) + (s == 2 ? offset_m : 0.0));
        sweep.push_back(s);
      }
    }
  }
}

TEST(MapCrispness, PlaneThicknessIsTheNoiseAndGrowsWithMisregistration) {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::uint32_t> sweep;
  plane_sweeps(0.01, 0.0, points, sweep);
  const snow::MapCrispness aligned = snow::map_crispness(points, sweep);
  EXPECT_EQ(aligned.num_points, points.size());
  ASSERT_GT(aligned.num_neighborhoods, 100U);
  // sqrt of the smallest eigenvalue of a noisy plane's covariance: the noise, slightly less
  // (the eigen-decomposition picks the thinnest direction).
  EXPECT_GT(aligned.mean_thickness_m, 0.009);
  EXPECT_LT(aligned.mean_thickness_m, 0.0105);

  points.clear();
  sweep.clear();
  plane_sweeps(0.01, 0.05, points, sweep);
  const snow::MapCrispness lifted = snow::map_crispness(points, sweep);
  // One sweep of three 5 cm off adds 0.05 * sqrt(2) / 3 = 2.36 cm in quadrature: 2.56 cm.
  EXPECT_GT(lifted.mean_thickness_m, 0.023);
  EXPECT_LT(lifted.mean_thickness_m, 0.028);
  EXPECT_GT(lifted.mean_map_entropy, aligned.mean_map_entropy + 0.5);
  EXPECT_NE(lifted.report().find("neighbourhoods"), std::string::npos);
}

TEST(MapCrispness, NeighbourhoodsOfOneSweepAndEmptyInputDoNotCount) {
  std::vector<Eigen::Vector3d> points;
  std::vector<std::uint32_t> sweep;
  plane_sweeps(0.01, 0.0, points, sweep);
  const std::vector<std::uint32_t> one_sweep(points.size(), 0U);
  EXPECT_EQ(snow::map_crispness(points, one_sweep).num_neighborhoods, 0U);
  const snow::MapCrispness empty = snow::map_crispness({}, {});
  EXPECT_EQ(empty.num_neighborhoods, 0U);
  EXPECT_EQ(empty.mean_thickness_m, 0.0);
  EXPECT_ANY_THROW((void)snow::map_crispness(points, {}));  // one sweep index per point
}

TEST(SnowEvalCrispness, KittiScansAreSharperWithoutDeskewing) {
  const auto root = snow::test::data_root() / "kitti-odometry";
  SNOW_REQUIRE_PATH(root / "sequences" / "00" / "velodyne" / "000049.bin");
  TempDir dir;
  const auto poses = dir.path() / "est.txt";
  const auto r = run_tool("snow_odometry", {"--dataloader", "kitti", "--sequence", "00", root.string(),
                                            "--output", poses.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto crisp = [&](const std::string& scale) {
    const auto json = dir.path() / ("c" + scale + ".json");
    const auto e = run_tool("snow_eval", {"crispness", "--dataloader", "kitti", "--sequence", "00",
                                          root.string(), "--est", poses.string(), "--from", "15",
                                          "--to", "35", "--deskew-scale", scale, "--json", json.string()});
    EXPECT_EQ(e.exit_code, 0) << e.err;
    return nlohmann::json::parse(snow::read_file(json));
  };
  const auto raw = crisp("0");
  const auto deskewed = crisp("1");
  EXPECT_EQ(raw.at("vertical_correction_deg").get<double>(), 0.205);  // snow_odometry's default
  EXPECT_GT(raw.at("num_neighborhoods").get<std::size_t>(), 10000U);
  // The odometry release is already motion-compensated: deskewing it again blurs the map
  // (measured 3.35 vs 3.69 cm over frames 15-49, docs/odometry.md).
  EXPECT_LT(raw.at("mean_thickness_m").get<double>() + 0.002, deskewed.at("mean_thickness_m").get<double>());
  const auto bad = run_tool("snow_eval", {"crispness", "--dataloader", "kitti", "--sequence", "00",
                                          root.string(), "--est", poses.string(), "--from", "40",
                                          "--to", "20"});
  EXPECT_NE(bad.exit_code, 0);
}

}  // namespace
