// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// SNOW stage 1: HDBSCAN* object proposals from LiDAR (SNOW §3.1), with the LiDAR preprocessing
// around it. Algorithm notes: docs/hdbscan.md and reference/hdbscan.md.
#include "snow/cluster.hpp"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <numeric>
#include <sstream>
#include <string>
#include <thread>
#include <unordered_map>

#include <Eigen/Eigenvalues>

#include "detail/hdbscan.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

template <typename T>
std::string to_text(T value) {
  std::ostringstream s;
  s << value;
  return s.str();
}

// More workers than cores only adds contention (and TBB warns about it).
std::size_t effective_threads(std::size_t threads) {
  const std::size_t cores = std::max<std::size_t>(1, std::thread::hardware_concurrency());
  return threads == 0 ? cores : std::min(threads, cores);
}

HdbscanResult run_hdbscan(std::span<const detail::Point3> points, const HdbscanConfig& config) {
  validate(config);
  const std::size_t n = points.size();
  SNOW_CHECK(n < detail::kNoIndex, "too many points for HDBSCAN (at most 2^32 - 2)");
  HdbscanResult result;
  if (n < 2) {
    result.labels.assign(n, -1);
    if (config.compute_probabilities) result.probabilities.assign(n, 0.0);
    return result;
  }
  // hdbscan 0.8: min_samples defaults to min_cluster_size, is clamped to n - 1, and 0 becomes 1.
  std::size_t min_samples = config.min_samples == 0 ? config.min_cluster_size : config.min_samples;
  min_samples = std::max<std::size_t>(1, std::min(min_samples, n - 1));
  const std::size_t threads = effective_threads(config.threads);

  auto t0 = Clock::now();
  const detail::KdTree tree = detail::build_kdtree(points);
  result.timings.tree_s = seconds_since(t0);
  t0 = Clock::now();
  const detail::CoreDistances core = detail::core_distances(tree, min_samples, threads);
  result.timings.knn_s = seconds_since(t0);
  t0 = Clock::now();
  std::vector<detail::MstEdge> mst = detail::boruvka_mst(tree, core, threads);
  result.timings.mst_s = seconds_since(t0);
  t0 = Clock::now();
  detail::Extraction ex = detail::extract_clusters(n, std::move(mst), config);
  result.timings.extract_s = seconds_since(t0);
  result.labels = std::move(ex.labels);
  result.probabilities = std::move(ex.probabilities);
  result.num_clusters = ex.num_clusters;
  return result;
}

// splitmix64: a tiny, platform-independent generator (std distributions are not portable).
std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}

}  // namespace

void validate(const HdbscanConfig& config, std::string_view path) {
  if (config.min_cluster_size < 2) {
    throw ConfigError(std::string(path) + ".min_cluster_size must be >= 2, got " +
                      to_text(config.min_cluster_size));
  }
  if (!(config.cluster_selection_epsilon_m >= 0.0) ||
      !std::isfinite(config.cluster_selection_epsilon_m)) {
    throw ConfigError(std::string(path) + ".cluster_selection_epsilon_m must be finite and >= 0, got " +
                      to_text(config.cluster_selection_epsilon_m));
  }
}

void validate(const LidarClusterConfig& config) {
  validate(config.hdbscan, "cluster.hdbscan");
  if (!(config.min_range_m >= 0.0) || !(config.max_range_m > config.min_range_m)) {
    throw ConfigError("cluster.min_range_m / max_range_m must satisfy 0 <= min < max, got " +
                      to_text(config.min_range_m) + " / " + to_text(config.max_range_m));
  }
  const GroundRemovalConfig& g = config.ground;
  if (!(g.cell_size_m > 0.0) || !std::isfinite(g.cell_size_m)) {
    throw ConfigError("cluster.ground.cell_size_m must be > 0, got " + to_text(g.cell_size_m));
  }
  if (g.window_radius_cells < 0 || g.window_radius_cells > 16) {
    throw ConfigError("cluster.ground.window_radius_cells must be in [0, 16], got " +
                      to_text(g.window_radius_cells));
  }
  if (!std::isfinite(g.height_threshold_m) || !std::isfinite(g.sensor_height_m) ||
      !(g.max_slope >= 0.0) || !(g.slope_margin_m >= 0.0)) {
    throw ConfigError("cluster.ground: height_threshold_m, sensor_height_m must be finite and "
                      "max_slope, slope_margin_m >= 0");
  }
  if (!(config.voxel.voxel_size_m >= 0.0) || !std::isfinite(config.voxel.voxel_size_m)) {
    throw ConfigError("cluster.voxel.voxel_size_m must be finite and >= 0, got " +
                      to_text(config.voxel.voxel_size_m));
  }
  if (!(config.vertical_scale > 0.0) || !(config.vertical_scale <= 1.0)) {
    throw ConfigError("cluster.vertical_scale must be in (0, 1], got " +
                      to_text(config.vertical_scale));
  }
}

namespace {

// Points with a NaN or infinite coordinate have no distances: they are noise (-1, probability 0)
// and the others are clustered as if they were absent (the canonical numbering by smallest point
// index is kept, the index map being monotone).
HdbscanResult run_hdbscan_finite(std::span<const detail::Point3> points, const HdbscanConfig& config) {
  const auto finite = [](const detail::Point3& q) {
    return std::isfinite(q.x) && std::isfinite(q.y) && std::isfinite(q.z);
  };
  if (std::all_of(points.begin(), points.end(), finite)) return run_hdbscan(points, config);
  std::vector<detail::Point3> kept;
  std::vector<std::size_t> index;
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!finite(points[i])) continue;
    kept.push_back(points[i]);
    index.push_back(i);
  }
  HdbscanResult sub = run_hdbscan(kept, config);
  HdbscanResult out;
  out.num_clusters = sub.num_clusters;
  out.timings = sub.timings;
  out.labels.assign(points.size(), -1);
  for (std::size_t j = 0; j < index.size(); ++j) out.labels[index[j]] = sub.labels[j];
  if (!sub.probabilities.empty()) {
    out.probabilities.assign(points.size(), 0.0);
    for (std::size_t j = 0; j < index.size(); ++j) out.probabilities[index[j]] = sub.probabilities[j];
  }
  return out;
}

}  // namespace

HdbscanResult cluster_hdbscan(std::span<const Eigen::Vector3f> points, const HdbscanConfig& config) {
  std::vector<detail::Point3> p(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    p[i] = {static_cast<double>(points[i].x()), static_cast<double>(points[i].y()),
            static_cast<double>(points[i].z())};
  }
  return run_hdbscan_finite(p, config);
}

HdbscanResult cluster_hdbscan(std::span<const Eigen::Vector3d> points, const HdbscanConfig& config) {
  std::vector<detail::Point3> p(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) p[i] = {points[i].x(), points[i].y(), points[i].z()};
  return run_hdbscan_finite(p, config);
}

std::vector<std::vector<std::size_t>> cluster_members(const std::vector<int>& labels,
                                                      std::size_t num_clusters) {
  std::vector<std::vector<std::size_t>> members(num_clusters);
  for (std::size_t i = 0; i < labels.size(); ++i) {
    if (labels[i] < 0) continue;
    const auto c = static_cast<std::size_t>(labels[i]);
    SNOW_CHECK(c < num_clusters, "label out of range");
    members[c].push_back(i);
  }
  return members;
}

std::vector<bool> ground_mask(std::span<const Eigen::Vector3f> points,
                              const GroundRemovalConfig& config) {
  std::vector<bool> ground(points.size(), false);
  if (!config.enabled || points.empty()) return ground;
  // Cell of each point; cells are keyed by (ix, iy) packed into 64 bits.
  const double inv = 1.0 / config.cell_size_m;
  const auto key_of = [](std::int64_t ix, std::int64_t iy) {
    return (static_cast<std::uint64_t>(ix) << 32) ^ (static_cast<std::uint64_t>(iy) & 0xFFFFFFFFULL);
  };
  std::vector<std::int64_t> cx(points.size());
  std::vector<std::int64_t> cy(points.size());
  std::unordered_map<std::uint64_t, double> lowest;
  lowest.reserve(points.size() / 4 + 16);
  for (std::size_t i = 0; i < points.size(); ++i) {
    cx[i] = static_cast<std::int64_t>(std::floor(static_cast<double>(points[i].x()) * inv));
    cy[i] = static_cast<std::int64_t>(std::floor(static_cast<double>(points[i].y()) * inv));
    const auto [it, inserted] = lowest.try_emplace(key_of(cx[i], cy[i]), points[i].z());
    if (!inserted) it->second = std::min(it->second, static_cast<double>(points[i].z()));
  }
  // Ground height per occupied cell: the lowest point in the window around it, when plausible.
  const int r = config.window_radius_cells;
  std::unordered_map<std::uint64_t, double> ground_z;
  ground_z.reserve(lowest.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    const std::uint64_t key = key_of(cx[i], cy[i]);
    if (ground_z.count(key) != 0) continue;
    double g = std::numeric_limits<double>::infinity();
    for (int dx = -r; dx <= r; ++dx) {
      for (int dy = -r; dy <= r; ++dy) {
        const auto it = lowest.find(key_of(cx[i] + dx, cy[i] + dy));
        if (it != lowest.end()) g = std::min(g, it->second);
      }
    }
    const double centre_x = (static_cast<double>(cx[i]) + 0.5) * config.cell_size_m;
    const double centre_y = (static_cast<double>(cy[i]) + 0.5) * config.cell_size_m;
    const double dist = std::hypot(centre_x, centre_y);
    const double highest_ground =
        -config.sensor_height_m + config.max_slope * dist + config.slope_margin_m;
    ground_z.emplace(key, g <= highest_ground ? g : std::numeric_limits<double>::quiet_NaN());
  }
  for (std::size_t i = 0; i < points.size(); ++i) {
    const double g = ground_z.at(key_of(cx[i], cy[i]));
    ground[i] = !std::isnan(g) && static_cast<double>(points[i].z()) < g + config.height_threshold_m;
  }
  return ground;
}

LidarClusterResult cluster_lidar(const PointCloud& cloud, const LidarClusterConfig& config) {
  validate(config);
  SNOW_CHECK(cloud.valid(), "point cloud channels have inconsistent sizes");
  const auto t0 = Clock::now();
  const std::size_t n = cloud.size();
  LidarClusterResult out;
  out.labels.assign(n, -1);
  out.roles.assign(n, PointRole::kNoise);

  std::vector<std::size_t> kept;
  std::vector<Eigen::Vector3f> kept_xyz;
  kept.reserve(n);
  kept_xyz.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double range = cloud.xyz[i].cast<double>().norm();
    if (!(range >= config.min_range_m && range <= config.max_range_m)) {  // also non-finite points
      out.roles[i] = PointRole::kOutOfRange;
      continue;
    }
    kept.push_back(i);
    kept_xyz.push_back(cloud.xyz[i]);
  }
  if (config.ground.enabled) {
    const std::vector<bool> ground = ground_mask(kept_xyz, config.ground);
    std::size_t w = 0;
    for (std::size_t j = 0; j < kept.size(); ++j) {
      if (ground[j]) {
        out.roles[kept[j]] = PointRole::kGround;
        continue;
      }
      kept[w] = kept[j];
      kept_xyz[w] = kept_xyz[j];
      ++w;
    }
    kept.resize(w);
    kept_xyz.resize(w);
  }

  // Voxel grid: cluster one centroid per occupied voxel, then map the labels back.
  std::vector<Eigen::Vector3d> samples;
  std::vector<std::uint32_t> sample_of;  // kept point -> sample
  if (config.voxel.voxel_size_m > 0.0) {
    const double inv = 1.0 / config.voxel.voxel_size_m;
    std::vector<std::array<std::int64_t, 3>> keys(kept.size());
    for (std::size_t j = 0; j < kept.size(); ++j) {
      for (int d = 0; d < 3; ++d) {
        keys[j][static_cast<std::size_t>(d)] =
            static_cast<std::int64_t>(std::floor(static_cast<double>(kept_xyz[j][d]) * inv));
      }
    }
    std::vector<std::uint32_t> order(kept.size());
    std::iota(order.begin(), order.end(), 0U);
    std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
      return keys[a] < keys[b] || (keys[a] == keys[b] && a < b);
    });
    sample_of.assign(kept.size(), 0);
    std::vector<std::size_t> counts;
    for (std::size_t s = 0; s < order.size(); ++s) {
      if (s == 0 || keys[order[s]] != keys[order[s - 1]]) {
        samples.emplace_back(Eigen::Vector3d::Zero());
        counts.push_back(0);
      }
      sample_of[order[s]] = static_cast<std::uint32_t>(samples.size() - 1);
      samples.back() += kept_xyz[order[s]].cast<double>();
      ++counts.back();
    }
    for (std::size_t s = 0; s < samples.size(); ++s) samples[s] /= static_cast<double>(counts[s]);
  } else {
    samples.resize(kept.size());
    for (std::size_t j = 0; j < kept.size(); ++j) samples[j] = kept_xyz[j].cast<double>();
  }
  if (config.vertical_scale != 1.0) {
    for (Eigen::Vector3d& p : samples) p.z() *= config.vertical_scale;
  }
  out.preprocess_s = seconds_since(t0);

  const HdbscanResult hr = cluster_hdbscan(std::span<const Eigen::Vector3d>(samples), config.hdbscan);
  out.timings = hr.timings;
  out.num_clustered_points = samples.size();
  std::vector<int> labels(n, -1);
  for (std::size_t j = 0; j < kept.size(); ++j) {
    labels[kept[j]] = hr.labels[sample_of.empty() ? j : sample_of[j]];
  }
  // Renumber by smallest index in the input cloud (voxel order is not input order).
  out.num_clusters = detail::canonicalize_labels(labels);
  for (std::size_t j = 0; j < kept.size(); ++j) {
    out.roles[kept[j]] = labels[kept[j]] >= 0 ? PointRole::kClustered : PointRole::kNoise;
  }
  out.labels = std::move(labels);
  out.clusters = cluster_members(out.labels, out.num_clusters);
  return out;
}

std::vector<std::size_t> sample_prompts(std::span<const Eigen::Vector3f> points,
                                        std::span<const std::size_t> cluster, std::size_t m,
                                        std::uint64_t seed) {
  for (std::size_t i : cluster) SNOW_CHECK(i < points.size(), "cluster index out of range");
  std::vector<std::size_t> members(cluster.begin(), cluster.end());
  std::sort(members.begin(), members.end());
  members.erase(std::unique(members.begin(), members.end()), members.end());
  if (members.size() <= m) return members;
  if (m == 0) return {};

  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t i : members) mean += points[i].cast<double>();
  mean /= static_cast<double>(members.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t i : members) {
    const Eigen::Vector3d d = points[i].cast<double>() - mean;
    cov += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  Eigen::Vector3d axis = eig.eigenvectors().col(2);
  // Fix the sign so that the order does not depend on the solver's choice.
  const Eigen::Index big = [&] {
    Eigen::Index i = 0;
    axis.cwiseAbs().maxCoeff(&i);
    return i;
  }();
  if (axis[big] < 0) axis = -axis;

  std::vector<std::pair<double, std::size_t>> order;
  order.reserve(members.size());
  for (std::size_t i : members) order.emplace_back((points[i].cast<double>() - mean).dot(axis), i);
  std::sort(order.begin(), order.end());

  std::uint64_t state = seed;
  std::vector<std::size_t> picked;
  picked.reserve(m);
  const std::size_t count = order.size();
  for (std::size_t s = 0; s < m; ++s) {
    const std::size_t begin = s * count / m;
    const std::size_t end = (s + 1) * count / m;
    const std::size_t offset = static_cast<std::size_t>(splitmix64(state) % (end - begin));
    picked.push_back(order[begin + offset].second);
  }
  return picked;
}

}  // namespace snow
