// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// The LiDAR clustering stage around HDBSCAN*: range limits, ground removal (against
// SemanticKITTI labels), voxel downsampling, prompt sampling, and the snow_cluster CLI.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "snow/cluster.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {

// A 10 % slope rising along +x, 1.73 m below the sensor at the origin, with two boxes on it.
PointCloud sloped_scene(std::uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1, 1);
  PointCloud c;
  const auto ground_z = [](float x) { return -1.73F + 0.10F * x; };
  for (float x = -20; x <= 30; x += 0.25F) {
    for (float y = -15; y <= 15; y += 0.25F) {
      c.xyz.emplace_back(x + 0.05F * u(rng), y + 0.05F * u(rng), ground_z(x) + 0.02F * u(rng));
    }
  }
  // A car-sized box at x = 10 and a pole at x = 20, on the slope.
  for (int i = 0; i < 1500; ++i) {
    const float x = 10 + 2.0F * u(rng);
    c.xyz.emplace_back(x, 3 + 0.9F * u(rng), ground_z(10) + 0.3F + 0.7F * (u(rng) + 1));
  }
  for (int i = 0; i < 400; ++i) {
    c.xyz.emplace_back(20 + 0.1F * u(rng), -4 + 0.1F * u(rng), ground_z(20) + 0.4F + 1.5F * (u(rng) + 1));
  }
  return c;
}

TEST(GroundMask, RemovesASlopedGroundAndKeepsObjectsOnIt) {
  const PointCloud c = sloped_scene(1);
  const std::vector<bool> g = ground_mask(c.xyz);
  const std::size_t num_ground = c.size() - 1900;
  std::size_t ground_hits = 0;
  for (std::size_t i = 0; i < num_ground; ++i) ground_hits += g[i] ? 1U : 0U;
  std::size_t object_hits = 0;
  for (std::size_t i = num_ground; i < c.size(); ++i) object_hits += g[i] ? 1U : 0U;
  EXPECT_GE(static_cast<double>(ground_hits), 0.99 * static_cast<double>(num_ground));
  EXPECT_EQ(object_hits, 0U);
}

TEST(GroundMask, DisabledKeepsEverything) {
  const PointCloud c = sloped_scene(2);
  GroundRemovalConfig cfg;
  cfg.enabled = false;
  const std::vector<bool> g = ground_mask(c.xyz, cfg);
  EXPECT_EQ(std::count(g.begin(), g.end(), true), 0);
}

TEST(GroundMask, MatchesSemanticKittiGroundClasses) {
  const auto root = test::data_root() / "kitti-odometry" / "sequences" / "00";
  SNOW_REQUIRE_PATH(root / "labels" / "000000.label");
  const CloudReadResult scan = read_cloud(root / "velodyne" / "000000.bin");
  const std::vector<std::uint32_t> labels = read_labels(root / "labels" / "000000.label");
  ASSERT_EQ(scan.cloud.size(), labels.size());
  const std::set<std::uint32_t> ground_classes{40, 44, 48, 49, 60, 72};  // road ... terrain
  const std::vector<bool> g = ground_mask(scan.cloud.xyz);
  std::size_t tp = 0, fp = 0, fn = 0, car_removed = 0, cars = 0;
  for (std::size_t i = 0; i < labels.size(); ++i) {
    const std::uint32_t cls = labels[i] & 0xFFFFU;
    const bool truth = ground_classes.count(cls) != 0;
    tp += (g[i] && truth) ? 1U : 0U;
    fp += (g[i] && !truth) ? 1U : 0U;
    fn += (!g[i] && truth) ? 1U : 0U;
    if (cls == 10) {
      ++cars;
      car_removed += g[i] ? 1U : 0U;
    }
  }
  const double precision = static_cast<double>(tp) / static_cast<double>(tp + fp);
  const double recall = static_cast<double>(tp) / static_cast<double>(tp + fn);
  RecordProperty("precision", std::to_string(precision));
  RecordProperty("recall", std::to_string(recall));
  EXPECT_GE(precision, 0.92);  // measured 0.936 (most misses: low vegetation, building bases)
  EXPECT_GE(recall, 0.93);     // measured 0.951
  // Car points lost to ground removal (wheels, bumpers close to the road).
  EXPECT_LE(static_cast<double>(car_removed), 0.06 * static_cast<double>(cars));  // measured 4 %
}

TEST(ClusterLidar, FindsMostSemanticKittiCars) {
  const auto root = test::data_root() / "kitti-odometry" / "sequences" / "00";
  SNOW_REQUIRE_PATH(root / "labels" / "000000.label");
  const CloudReadResult scan = read_cloud(root / "velodyne" / "000000.bin");
  const std::vector<std::uint32_t> labels = read_labels(root / "labels" / "000000.label");
  LidarClusterConfig cfg;
  cfg.hdbscan.min_cluster_size = 10;
  cfg.hdbscan.min_samples = 5;
  const LidarClusterResult r = cluster_lidar(scan.cloud, cfg);
  ASSERT_EQ(r.labels.size(), scan.cloud.size());
  EXPECT_GT(r.num_clusters, 100U);
  // Cars (class 10) by instance; found = some cluster with IoU >= 0.5.
  std::map<std::uint32_t, std::vector<std::size_t>> cars;
  for (std::size_t i = 0; i < labels.size(); ++i) {
    if ((labels[i] & 0xFFFFU) == 10) cars[labels[i] >> 16].push_back(i);
  }
  ASSERT_EQ(cars.size(), 13U);
  int found = 0;
  for (const auto& [id, pts] : cars) {
    std::map<int, std::size_t> overlap;
    for (std::size_t i : pts) {
      if (r.labels[i] >= 0) ++overlap[r.labels[i]];
    }
    double best = 0;
    for (const auto& [c, inter] : overlap) {
      const double uni = static_cast<double>(pts.size() + r.clusters[static_cast<std::size_t>(c)].size() - inter);
      best = std::max(best, static_cast<double>(inter) / uni);
    }
    found += best >= 0.5 ? 1 : 0;
  }
  RecordProperty("cars_found", found);
  EXPECT_GE(found, 10);
  // Bookkeeping: roles and labels agree, clusters list exactly the clustered points.
  std::size_t clustered = 0;
  for (std::size_t i = 0; i < r.labels.size(); ++i) {
    EXPECT_EQ(r.labels[i] >= 0, r.roles[i] == PointRole::kClustered);
    clustered += r.labels[i] >= 0 ? 1U : 0U;
  }
  std::size_t listed = 0;
  for (const auto& c : r.clusters) listed += c.size();
  EXPECT_EQ(listed, clustered);
}

TEST(ClusterLidar, RangeLimitsAndEmptyInput) {
  PointCloud c;
  for (int i = 0; i < 50; ++i) c.xyz.emplace_back(1.0F + 0.01F * static_cast<float>(i), 0, 0);
  for (int i = 0; i < 50; ++i) c.xyz.emplace_back(10.0F + 0.01F * static_cast<float>(i), 0, 0);
  for (int i = 0; i < 50; ++i) c.xyz.emplace_back(0, 20.0F + 0.01F * static_cast<float>(i), 0);
  for (int i = 0; i < 50; ++i) c.xyz.emplace_back(70.0F + 0.01F * static_cast<float>(i), 0, 0);
  LidarClusterConfig cfg;
  cfg.ground.enabled = false;
  cfg.min_range_m = 2.0;
  cfg.max_range_m = 60.0;
  const LidarClusterResult r = cluster_lidar(c, cfg);
  for (std::size_t i = 0; i < 200; ++i) {
    const bool out = i < 50 || i >= 150;
    EXPECT_EQ(r.roles[i] == PointRole::kOutOfRange, out) << i;
    if (out) {
      EXPECT_EQ(r.labels[i], -1);
    }
  }
  EXPECT_EQ(r.num_clustered_points, 100U);
  ASSERT_EQ(r.num_clusters, 2U);
  EXPECT_EQ(r.clusters[0].front(), 50U);
  EXPECT_EQ(r.clusters[1].front(), 100U);

  const LidarClusterResult empty = cluster_lidar(PointCloud{}, cfg);
  EXPECT_TRUE(empty.labels.empty());
  EXPECT_EQ(empty.num_clusters, 0U);

  cfg.max_range_m = 1.0;
  EXPECT_THROW((void)cluster_lidar(c, cfg), ConfigError);
}

TEST(ClusterLidar, VoxelDownsamplingMapsLabelsBackToEveryPoint) {
  std::mt19937 rng(4);
  std::normal_distribution<float> g(0, 0.3F);
  PointCloud c;
  for (int i = 0; i < 3000; ++i) c.xyz.emplace_back(5 + g(rng), g(rng), g(rng));
  for (int i = 0; i < 3000; ++i) c.xyz.emplace_back(-5 + g(rng), 8 + g(rng), g(rng));
  LidarClusterConfig cfg;
  cfg.ground.enabled = false;
  cfg.voxel.voxel_size_m = 0.2;
  cfg.hdbscan.min_cluster_size = 10;
  cfg.hdbscan.min_samples = 5;
  const LidarClusterResult r = cluster_lidar(c, cfg);
  EXPECT_LT(r.num_clustered_points, 1500U);
  EXPECT_EQ(r.num_clusters, 2U);
  // Points of one voxel share a label; the two blobs differ.
  std::map<std::array<long, 3>, int> voxel_label;
  for (std::size_t i = 0; i < c.size(); ++i) {
    const std::array<long, 3> key{std::lround(std::floor(c.xyz[i].x() / 0.2F)),
                                  std::lround(std::floor(c.xyz[i].y() / 0.2F)),
                                  std::lround(std::floor(c.xyz[i].z() / 0.2F))};
    const auto [it, inserted] = voxel_label.try_emplace(key, r.labels[i]);
    EXPECT_EQ(it->second, r.labels[i]);
  }
  EXPECT_EQ(r.labels[0], 0);
  std::size_t second = 0;
  for (std::size_t i = 3000; i < 6000; ++i) second += r.labels[i] == 1 ? 1U : 0U;
  EXPECT_GT(second, 2700U);
}

// Points on a grid: `nx` x `nz` at 0.1 m spacing in x and z from (x0, y, z0).
void add_grid(PointCloud& c, float x0, float y, float z0, int nx, int nz) {
  for (int i = 0; i < nx; ++i) {
    for (int k = 0; k < nz; ++k) {
      c.xyz.emplace_back(x0 + 0.1F * static_cast<float>(i), y, z0 + 0.1F * static_cast<float>(k));
    }
  }
}

// nuScenes-like settings (configs/nuscenes.json) with a reference blob 20 m away, so that the
// objects under test are not the root of the hierarchy (EOM never selects the root).
LidarClusterConfig sparse_lidar_config(double vertical_scale) {
  LidarClusterConfig cfg;
  cfg.ground.enabled = false;
  cfg.min_range_m = 0.0;
  cfg.hdbscan.min_cluster_size = 6;
  cfg.hdbscan.min_samples = 3;
  cfg.hdbscan.cluster_selection_epsilon_m = 0.5;
  cfg.vertical_scale = vertical_scale;
  return cfg;
}

TEST(ClusterLidar, VerticalScaleJoinsRingStripesButNotSideBySideObjects) {
  // Two ring-like stripes 5 m long, 0.8 m apart in z (above the 0.5 m epsilon).
  PointCloud stripes;
  add_grid(stripes, 10, 5, 0.0F, 50, 1);
  add_grid(stripes, 10, 5, 0.8F, 50, 1);
  add_grid(stripes, 10, 25, 0.0F, 5, 5);  // reference blob
  const auto stripe_labels = [&](double scale) {
    const LidarClusterResult r = cluster_lidar(stripes, sparse_lidar_config(scale));
    std::set<int> lower(r.labels.begin(), r.labels.begin() + 50);
    std::set<int> upper(r.labels.begin() + 50, r.labels.begin() + 100);
    EXPECT_EQ(lower.size(), 1U) << scale;
    EXPECT_EQ(upper.size(), 1U) << scale;
    EXPECT_GE(*lower.begin(), 0) << scale;
    EXPECT_GE(*upper.begin(), 0) << scale;
    return std::pair{*lower.begin(), *upper.begin()};
  };
  const auto [lower_1, upper_1] = stripe_labels(1.0);
  EXPECT_NE(lower_1, upper_1);  // two clusters at 1.0
  const auto [lower_05, upper_05] = stripe_labels(0.5);
  EXPECT_EQ(lower_05, upper_05);  // one at 0.5

  // Two 0.5 m x 1.5 m blobs side by side, 0.8 m apart horizontally: still two at 0.5.
  PointCloud blobs;
  add_grid(blobs, 10, 5, 0.0F, 5, 15);
  add_grid(blobs, 11.2F, 5, 0.0F, 5, 15);  // 10.4 + 0.8
  add_grid(blobs, 10, 25, 0.0F, 5, 5);
  const LidarClusterResult r = cluster_lidar(blobs, sparse_lidar_config(0.5));
  ASSERT_EQ(r.num_clusters, 3U);
  std::set<int> first(r.labels.begin(), r.labels.begin() + 75);
  std::set<int> second(r.labels.begin() + 75, r.labels.begin() + 150);
  ASSERT_EQ(first.size(), 1U);
  ASSERT_EQ(second.size(), 1U);
  EXPECT_NE(*first.begin(), *second.begin());
  EXPECT_GE(*first.begin(), 0);
  EXPECT_GE(*second.begin(), 0);
  // The points themselves are untouched; only z in (0, 1] is accepted.
  EXPECT_FLOAT_EQ(blobs.xyz[14].z(), 1.4F);
  EXPECT_THROW((void)cluster_lidar(blobs, sparse_lidar_config(0.0)), ConfigError);
  EXPECT_THROW((void)cluster_lidar(blobs, sparse_lidar_config(1.5)), ConfigError);
}

TEST(SamplePrompts, DeterministicSpreadSubsetOfTheCluster) {
  std::vector<Eigen::Vector3f> pts;
  std::vector<std::size_t> cluster;
  for (int i = 0; i < 400; ++i) {
    pts.emplace_back(0.01F * static_cast<float>(i), 0.1F * std::sin(static_cast<float>(i)), 0);
    if (i % 2 == 0) cluster.push_back(static_cast<std::size_t>(i));
  }
  const auto a = sample_prompts(pts, cluster, 4, 7);
  const auto b = sample_prompts(pts, cluster, 4, 7);
  const auto c = sample_prompts(pts, cluster, 4, 8);
  EXPECT_EQ(a, b);
  EXPECT_NE(a, c);
  ASSERT_EQ(a.size(), 4U);
  // One prompt per quarter of the object along its long (x) axis.
  for (std::size_t s = 0; s < 4; ++s) {
    EXPECT_TRUE(std::binary_search(cluster.begin(), cluster.end(), a[s]));
    const float x = pts[a[s]].x();
    EXPECT_GE(x, 1.0F * static_cast<float>(s) - 0.02F);
    EXPECT_LE(x, 1.0F * static_cast<float>(s + 1));
  }
  EXPECT_EQ(std::set<std::size_t>(a.begin(), a.end()).size(), 4U);
  // Small clusters give all their points.
  const std::vector<std::size_t> small{3, 1, 2};
  EXPECT_EQ(sample_prompts(pts, small, 4, 0), (std::vector<std::size_t>{1, 2, 3}));
  const std::vector<std::size_t> bad{1000};
  EXPECT_THROW((void)sample_prompts(pts, bad, 4, 0), std::invalid_argument);
}

TEST(SamplePrompts, EveryMemberCanBeDrawn) {
  std::vector<Eigen::Vector3f> pts;
  std::vector<std::size_t> cluster;
  for (int i = 0; i < 40; ++i) {
    pts.emplace_back(static_cast<float>(i), 0, 0);
    cluster.push_back(static_cast<std::size_t>(i));
  }
  std::vector<int> hits(40, 0);
  for (std::uint64_t seed = 0; seed < 400; ++seed) {
    for (std::size_t i : sample_prompts(pts, cluster, 4, seed)) ++hits[i];
  }
  for (int h : hits) EXPECT_GT(h, 10);  // expected 40 each
}

// ---------------------------------------------------------------------------------------------

std::vector<int> read_ints(const std::filesystem::path& p) {
  std::ifstream f(p);
  std::vector<int> v;
  int x = 0;
  while (f >> x) v.push_back(x);
  return v;
}

TEST(SnowClusterCli, WritesOneLabelPerInputPointLikeTheLibrary) {
  test::TempDir dir;
  std::mt19937 rng(9);
  std::normal_distribution<float> g(0, 0.2F);
  std::ostringstream text;
  std::vector<Eigen::Vector3f> pts;
  for (int b = 0; b < 3; ++b) {
    for (int i = 0; i < 60; ++i) {
      pts.emplace_back(static_cast<float>(4 * b) + g(rng), g(rng), g(rng));
    }
  }
  for (const auto& p : pts) text << p.x() << ' ' << p.y() << ' ' << p.z() << '\n';
  const auto input = dir.write("cloud.txt", text.str());
  const auto output = dir.path() / "labels.txt";
  const test::CommandResult r = test::run_tool(
      "snow_cluster", {input.string(), "--output", output.string(), "--min-cluster-size", "10",
                       "--min-samples", "5", "--threads", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.err.find("3 clusters"), std::string::npos) << r.err;
  const std::vector<int> labels = read_ints(output);
  // The CLI reads the text back as float: compare with the library on the same floats.
  const CloudReadResult cloud = read_cloud(input);
  HdbscanConfig cfg;
  cfg.min_cluster_size = 10;
  cfg.min_samples = 5;
  EXPECT_EQ(labels, cluster_hdbscan(cloud.cloud.xyz, cfg).labels);
  EXPECT_EQ(labels.size(), pts.size());
}

TEST(SnowClusterCli, MatchesTheMultiwayReferenceOnKitti) {
  const auto dir = test::reference_root() / "hdbscan";
  SNOW_REQUIRE_PATH(dir / "kitti00_000000_ng.bin");
  test::TempDir tmp;
  const auto output = tmp.path() / "labels.txt";
  const test::CommandResult r = test::run_tool(
      "snow_cluster", {(dir / "kitti00_000000_ng.bin").string(), "--output", output.string(),
                       "--min-cluster-size", "10", "--min-samples", "5", "--selection", "eom",
                       "--epsilon", "0.5"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const std::vector<int> got = read_ints(output);
  const std::vector<int> want = read_ints(dir / "kitti00_000000_ng.mcs10_ms5_eom_eps0.5.multiway.labels");
  ASSERT_EQ(got.size(), want.size());
  std::map<int, int> ab, ba;
  std::size_t bad = 0;
  for (std::size_t i = 0; i < got.size(); ++i) {
    if ((got[i] < 0) != (want[i] < 0)) {
      ++bad;
    } else if (got[i] >= 0) {
      if (ab.try_emplace(got[i], want[i]).first->second != want[i]) ++bad;
      if (ba.try_emplace(want[i], got[i]).first->second != got[i]) ++bad;
    }
  }
  EXPECT_EQ(bad, 0U);
}

TEST(SnowClusterCli, RejectsBadArgumentsAndInputsWithoutOutput) {
  test::TempDir dir;
  const auto input = dir.write("cloud.txt", "0 0 0\n1 0 0\n2 0 0\n");
  const auto output = dir.path() / "labels.txt";
  // Missing required option, bad selection, bad min cluster size: usage/config errors.
  EXPECT_EQ(test::run_tool("snow_cluster", {input.string(), "--output", output.string(),
                                            "--min-samples", "5"}).exit_code, 2);
  EXPECT_EQ(test::run_tool("snow_cluster", {input.string(), "--output", output.string(),
                                            "--min-cluster-size", "5", "--min-samples", "5",
                                            "--selection", "best"}).exit_code, 2);
  EXPECT_EQ(test::run_tool("snow_cluster", {input.string(), "--output", output.string(),
                                            "--min-cluster-size", "1", "--min-samples", "5"})
                .exit_code, 3);
  // Unreadable inputs.
  EXPECT_EQ(test::run_tool("snow_cluster", {(dir.path() / "missing.bin").string(), "--output",
                                            output.string(), "--min-cluster-size", "5",
                                            "--min-samples", "5"}).exit_code, 3);
  const auto broken = dir.write("broken.txt", "0 0 0\n1 zero 0\n");
  EXPECT_EQ(test::run_tool("snow_cluster", {broken.string(), "--output", output.string(),
                                            "--min-cluster-size", "5", "--min-samples", "5"})
                .exit_code, 3);
  EXPECT_FALSE(std::filesystem::exists(output));
  // A tiny valid cloud: all noise, still one line per point.
  ASSERT_EQ(test::run_tool("snow_cluster", {input.string(), "--output", output.string(),
                                            "--min-cluster-size", "5", "--min-samples", "5"})
                .exit_code, 0);
  EXPECT_EQ(read_ints(output), (std::vector<int>{-1, -1, -1}));
}

}  // namespace
}  // namespace snow
