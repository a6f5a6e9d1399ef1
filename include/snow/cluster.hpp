// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "snow/types.hpp"

namespace snow {

/// How flat clusters are chosen from the condensed tree.
enum class ClusterSelection {
  kEom,   ///< excess of mass (default): the most stable non-overlapping clusters
  kLeaf,  ///< the leaves of the condensed tree: many small, homogeneous clusters
};

/// Parameters of exact HDBSCAN*, with the semantics of scikit-learn-contrib `hdbscan` 0.8.x.
struct HdbscanConfig {
  /// Smallest group of points that counts as a cluster (>= 2).
  std::size_t min_cluster_size = 10;
  /// Neighbours that define the core distance, the point itself NOT counted (hdbscan-library
  /// convention; sklearn's `min_samples = K` equals `K - 1` here). 0 means "same as
  /// min_cluster_size". Clamped to n - 1 for tiny inputs.
  std::size_t min_samples = 0;
  ClusterSelection selection = ClusterSelection::kEom;
  /// Clusters born below this distance are merged into their nearest ancestor born above it
  /// (`cluster_selection_epsilon`), metres; 0 disables.
  double cluster_selection_epsilon_m = 0.0;
  /// Lets EOM return the root (all points) as one cluster.
  bool allow_single_cluster = false;
  /// EOM never selects a cluster with more points than this; 0 means unlimited.
  std::size_t max_cluster_size = 0;
  /// Also fill `HdbscanResult::probabilities`.
  bool compute_probabilities = true;
  /// Worker threads for the neighbour search and the MST; 0 = all hardware threads. The labels
  /// do not depend on it.
  std::size_t threads = 1;
};

/// Throws ConfigError naming the field (as `path.field`) when a value is out of range.
void validate(const HdbscanConfig& config, std::string_view path = "hdbscan");

/// Wall-clock time of each HDBSCAN phase, seconds.
struct HdbscanTimings {
  double tree_s = 0;     ///< KD-tree build
  double knn_s = 0;      ///< core distances (k nearest neighbours)
  double mst_s = 0;      ///< exact minimum spanning tree of the mutual reachability graph
  double extract_s = 0;  ///< multiway hierarchy, condensed tree, selection, labels
  [[nodiscard]] double total_s() const { return tree_s + knn_s + mst_s + extract_s; }
};

/// Output of `cluster_hdbscan`.
struct HdbscanResult {
  /// One label per input point, in input order: -1 is noise, clusters are 0..num_clusters-1,
  /// numbered by their smallest point index (canonical: independent of input order, MST
  /// engine and thread count).
  std::vector<int> labels;
  /// Membership strength in [0, 1] per point (0 for noise), as `hdbscan.probabilities_`.
  /// Empty when `compute_probabilities` is false.
  std::vector<double> probabilities;
  std::size_t num_clusters = 0;
  HdbscanTimings timings;
};

/// Exact, tie-aware HDBSCAN* of 3-D points (Euclidean, float64 distances).
///
/// Core distances come from a KD-tree, the exact MST of the mutual reachability graph from a
/// component-pruned Borůvka search (no n^2 memory), and the hierarchy merges all MST edges of
/// exactly equal weight at once (the multiway rule of the original HDBSCAN* definition), so the
/// labels do not depend on the input order or on which of several equal MSTs was found.
/// Memory O(n); time about O(n log n) for LiDAR-like data. Thread-safe (no shared state).
/// Points with a NaN or infinite coordinate are noise; the others get the labels they would get
/// without them.
[[nodiscard]] HdbscanResult cluster_hdbscan(std::span<const Eigen::Vector3f> points,
                                            const HdbscanConfig& config = {});
/// Same for double-precision coordinates (used as given, without rounding to float).
[[nodiscard]] HdbscanResult cluster_hdbscan(std::span<const Eigen::Vector3d> points,
                                            const HdbscanConfig& config = {});

/// Point indices of each cluster: `result[c]` lists, ascending, the points with label c.
[[nodiscard]] std::vector<std::vector<std::size_t>> cluster_members(const std::vector<int>& labels,
                                                                    std::size_t num_clusters);

/// Ground removal by a grid of lowest points, see docs/hdbscan.md.
///
/// The xy plane is cut into square cells. A cell's ground height is the lowest z among the cells
/// of a (2r+1)x(2r+1) window around it, so cells without ground returns (under a car) borrow the
/// ground of their neighbours, and the estimate follows slopes locally instead of assuming one
/// plane. A window minimum higher than the sensor-relative ground allowed by `max_slope` is
/// treated as "no ground seen" (a cell that holds only a canopy or a wall top). Points less than
/// `height_threshold_m` above the ground height are ground.
struct GroundRemovalConfig {
  bool enabled = true;
  double cell_size_m = 0.5;          ///< grid cell edge
  int window_radius_cells = 2;       ///< r: the window is (2r+1)^2 cells
  double height_threshold_m = 0.2;   ///< points below ground + this are ground
  double sensor_height_m = 1.73;     ///< sensor above the road (KITTI Velodyne: 1.73 m)
  /// Largest ground rise per metre of horizontal distance from the sensor (0.15 = 15 % grade).
  double max_slope = 0.15;
  double slope_margin_m = 0.5;       ///< extra tolerance on the rise allowed by `max_slope`
};

/// Voxel-grid downsampling before clustering: one representative (the centroid) per occupied
/// voxel is clustered, and every point takes the label of its voxel.
struct VoxelConfig {
  double voxel_size_m = 0.0;  ///< voxel edge; 0 disables downsampling
};

/// The LiDAR clustering stage of SNOW (stage 1): range limits, ground removal, optional voxel
/// downsampling, then HDBSCAN*. Note that with downsampling, `min_cluster_size` counts voxels.
struct LidarClusterConfig {
  double min_range_m = 0.0;  ///< points nearer than this (3-D distance to the sensor) are dropped
  double max_range_m = std::numeric_limits<double>::infinity();  ///< and those farther than this
  GroundRemovalConfig ground;
  VoxelConfig voxel;
  /// Factor on z in the coordinates HDBSCAN* sees (after voxelisation), in (0, 1]; the points
  /// themselves are untouched. Below 1 it shortens vertical distances, so the rings of a sparse
  /// LiDAR on one wall join while horizontally separated objects stay apart. 1 = isotropic.
  double vertical_scale = 1.0;
  HdbscanConfig hdbscan;
};

/// Throws ConfigError naming the field when a value is out of range.
void validate(const LidarClusterConfig& config);

/// What became of each input point in `cluster_lidar`.
enum class PointRole : std::uint8_t {
  kOutOfRange,  ///< outside [min_range_m, max_range_m], or a non-finite point
  kGround,      ///< removed as ground
  kNoise,       ///< clustered, HDBSCAN noise
  kClustered,   ///< member of a cluster
};

/// Output of `cluster_lidar`.
struct LidarClusterResult {
  std::vector<int> labels;        ///< per input point: cluster id, or -1 (noise, ground, range)
  std::vector<PointRole> roles;   ///< per input point
  std::size_t num_clusters = 0;
  /// Points of each cluster, ascending indices into the input cloud.
  std::vector<std::vector<std::size_t>> clusters;
  std::size_t num_clustered_points = 0;  ///< points (or voxels) given to HDBSCAN
  HdbscanTimings timings;
  double preprocess_s = 0;               ///< range filter, ground removal, voxelisation
};

/// Returns true for the points classified as ground (see GroundRemovalConfig), in input order.
/// Coordinates are in the LiDAR frame (z up, origin at the sensor).
[[nodiscard]] std::vector<bool> ground_mask(std::span<const Eigen::Vector3f> points,
                                            const GroundRemovalConfig& config = {});

/// Runs the stage on one sweep (LiDAR frame). Deterministic; thread count from `hdbscan.threads`.
[[nodiscard]] LidarClusterResult cluster_lidar(const PointCloud& cloud,
                                               const LidarClusterConfig& config = {});

/// Picks `m` representative prompt points of one cluster, deterministically for a given `seed`.
///
/// Stratified uniform sampling: the members are ordered along their principal axis (largest
/// spread), cut into `m` strata of equal count, and one member is drawn uniformly from each
/// stratum. Every member is drawn with probability ~m/|cluster| (as the uniform sampling of
/// SNOW), but the prompts always spread over the whole object. Returns indices into `points`
/// (a subset of `cluster`, in stratum order); all members when the cluster has at most `m`.
[[nodiscard]] std::vector<std::size_t> sample_prompts(std::span<const Eigen::Vector3f> points,
                                                      std::span<const std::size_t> cluster,
                                                      std::size_t m = 4, std::uint64_t seed = 0);

}  // namespace snow
