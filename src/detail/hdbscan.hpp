// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Internals of exact HDBSCAN* (src/cluster.cpp): KD-tree, core distances, Borůvka MST and the
// multiway cluster extraction. Exposed here so that tests can check each phase on its own.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "snow/cluster.hpp"

namespace snow::detail {

inline constexpr std::uint32_t kNoIndex = std::numeric_limits<std::uint32_t>::max();

/// One edge of the minimum spanning tree, in input point indices.
struct MstEdge {
  std::uint32_t a = 0;
  std::uint32_t b = 0;
  double weight = 0;  ///< mutual reachability distance
};

/// A 3-D point in double precision.
struct Point3 {
  double x = 0;
  double y = 0;
  double z = 0;
};

/// Squared Euclidean distance, summed in x, y, z order (the order the reference uses, so that
/// equal distances stay bit-identical).
inline double squared_distance(const Point3& p, const Point3& q) {
  const double dx = p.x - q.x;
  const double dy = p.y - q.y;
  const double dz = p.z - q.z;
  return dx * dx + dy * dy + dz * dz;
}

/// A KD-tree whose points are stored in tree order. Nodes are in pre-order: the left child of
/// node i is i + 1, the right child is `right`; a leaf has `right == 0`.
struct KdTree {
  struct Node {
    double lo[3];  ///< bounding box of the node's points
    double hi[3];
    std::uint32_t begin = 0;  ///< tree positions [begin, end)
    std::uint32_t end = 0;
    std::uint32_t right = 0;
    std::uint32_t depth = 0;
  };
  std::vector<Node> nodes;
  std::vector<Point3> points;         ///< tree order
  std::vector<std::uint32_t> index;   ///< tree position -> input index
  std::vector<double> xs, ys, zs;     ///< the same coordinates as arrays (vectorised loops)
  [[nodiscard]] std::size_t size() const { return points.size(); }
};

/// Median-split KD-tree on the widest dimension; leaves hold at most `leaf_size` points
/// (24: leaves of 12-24 points were fastest for k-NN and Borůvka on KITTI frames).
KdTree build_kdtree(std::span<const Point3> points, std::size_t leaf_size = 24);

/// Core distances and the first Borůvka round derived from the k-NN lists.
struct CoreDistances {
  std::vector<double> core;        ///< tree order: distance to the min_samples-th other point
  /// Tree order: a k-NN neighbour q with core(q) <= core(p), so that (p, q) weighs core(p),
  /// the lightest possible edge at p; kNoIndex when there is none.
  std::vector<std::uint32_t> seed;
  /// Tree order: the k = min_samples + 1 nearest neighbours of each point (itself included),
  /// row-major n x k, tree positions, ascending distance.
  std::vector<std::uint32_t> neighbours;
  std::size_t k = 0;
};

/// k nearest neighbours with k = min_samples + 1 (the point itself included).
CoreDistances core_distances(const KdTree& tree, std::size_t min_samples, std::size_t threads);

/// Exact MST of the mutual reachability graph by Borůvka with component-aware pruning.
/// Returns n - 1 edges (input indices), in no particular order.
std::vector<MstEdge> boruvka_mst(const KdTree& tree, const CoreDistances& core,
                                 std::size_t threads);

/// Cluster extraction from an exact MST: multiway hierarchy (all equal-weight edges merged at
/// once), condensed tree, stability, EOM/leaf selection, epsilon, labels and probabilities.
/// `min_samples` is not needed here. Labels are canonical (ids by smallest point index).
struct Extraction {
  std::vector<int> labels;
  std::vector<double> probabilities;
  std::size_t num_clusters = 0;
};
Extraction extract_clusters(std::size_t n, std::vector<MstEdge> mst, const HdbscanConfig& config);

/// Renumbers cluster ids in order of their smallest point index (noise stays -1).
std::size_t canonicalize_labels(std::vector<int>& labels);

}  // namespace snow::detail
