// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

namespace snow {

namespace detail {
class ChunkRunner;
}  // namespace detail

/// Integer voxel coordinates of a point: floor(p / voxel_size_m) per axis.
using VoxelKey = Eigen::Vector3i;

/// Downsamples points to one per voxel of `voxel_size_m`: the first point of each voxel, in input
/// order (as KISS-ICP does), so the result is a subset of the input in input order.
/// Returns the indices of the kept points. O(n), serial, deterministic. Non-finite points (NaN or
/// infinite coordinates, as in organised clouds) are never kept.
std::vector<std::size_t> voxel_downsample_indices(const std::vector<Eigen::Vector3d>& points,
                                                  double voxel_size_m);

/// Same, returning the kept points.
std::vector<Eigen::Vector3d> voxel_downsample(const std::vector<Eigen::Vector3d>& points,
                                              double voxel_size_m);

/// Settings of a `VoxelHashMap`.
struct VoxelMapConfig {
  double voxel_size_m = 1.0;           ///< voxel edge length
  std::size_t max_points_per_voxel = 20;  ///< a full voxel accepts no more points
  /// A point is rejected when an existing point of its voxel is closer than this
  /// (KISS-ICP #382: sqrt(v^2 / max_points_per_voxel)). Negative = that default.
  double min_point_distance_m = -1.0;
  /// A voxel's plane is fitted to the map points of it and its 26 neighbours that lie within
  /// this radius of the voxel's first point (one voxel holds a single scan line too often).
  /// Negative = voxel_size_m.
  double normal_radius_m = -1.0;
  /// Minimum points in that neighbourhood before a plane normal is estimated.
  std::size_t min_points_for_normal = 6;
  /// A voxel is planar when its smallest PCA eigenvalue is below this fraction of the middle one.
  double planarity_ratio = 0.1;
};

/// Result of a nearest-neighbour query against a `VoxelHashMap`.
struct MapNeighbor {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();   ///< nearest map point, world frame
  double distance_m = 0;                              ///< distance from the query
  /// Unit plane normal of the point's voxel, when that voxel is planar (see VoxelMapConfig).
  std::optional<Eigen::Vector3d> normal;
  /// Unit direction of least spread of the voxel's neighbourhood (the PCA normal), also where the
  /// voxel is not planar; nullopt when too few points or when they spread along a line (middle
  /// PCA eigenvalue below planarity_ratio times the largest). For the ICP's degeneracy analysis.
  std::optional<Eigen::Vector3d> fit_normal;
};

/// Local map: a hash of voxels, each holding up to `max_points_per_voxel` world points
/// (KISS-ICP's voxel map, design from CT-ICP). Points are stored in double precision.
/// Nearest-neighbour search visits voxels ring by ring (Chebyshev shells) around the query and
/// prunes voxels whose box is farther than the best match so far, so the search is exact within
/// `max_distance_m` up to `max_rings` shells (KISS-ICP searches only the 27 voxels of ring 1).
/// Thread safety: const methods may run concurrently; mutators need exclusive access.
class VoxelHashMap {
 public:
  explicit VoxelHashMap(const VoxelMapConfig& config = {});

  /// Adds world points, each only if its voxel has room and no existing point is too close;
  /// non-finite points are skipped. Updates the plane normals of the voxels that changed.
  void add_points(const std::vector<Eigen::Vector3d>& points_world);
  /// libsnow internal: same, estimating the normals on `runner`'s threads, or, with
  /// `defer_normals`, only marking the voxels changed (see `refresh_normals_near`).
  void add_points(const std::vector<Eigen::Vector3d>& points_world, detail::ChunkRunner* runner,
                  bool defer_normals = false);
  /// Re-estimates the normals of the voxels holding the nearest map point of each query whose
  /// neighbourhood changed since their last estimate. Deterministic; `runner` may be null.
  void refresh_normals_near(const std::vector<Eigen::Vector3d>& queries_world,
                            double max_distance_m, int max_rings, detail::ChunkRunner* runner);
  /// Removes every voxel whose first point is at least `max_distance_m` from `origin_world`.
  void remove_far(const Eigen::Vector3d& origin_world, double max_distance_m);
  /// Removes everything.
  void clear();

  /// Nearest map point within `max_distance_m` of `query_world`, searching at most `max_rings`
  /// voxel shells (1 = the 27 voxels around the query). nullopt when none.
  [[nodiscard]] std::optional<MapNeighbor> nearest(const Eigen::Vector3d& query_world,
                                                   double max_distance_m, int max_rings) const;

  /// Every map point, voxel by voxel in insertion order (deterministic). For export and SLAM.
  [[nodiscard]] std::vector<Eigen::Vector3d> points() const;
  [[nodiscard]] std::size_t num_voxels() const { return voxels_.size(); }
  [[nodiscard]] std::size_t num_points() const;
  [[nodiscard]] bool empty() const { return voxels_.empty(); }
  [[nodiscard]] const VoxelMapConfig& config() const { return config_; }

 private:
  struct Voxel {
    VoxelKey key;
    std::vector<Eigen::Vector3d> points;
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
    bool planar = false;
    bool fitted = false;  // `normal` holds the PCA normal (planar or not)
    std::uint32_t modified_at = 0;  // update_counter_ of the last change
    std::uint32_t normal_at = 0;    // update_counter_ when the normal was estimated (0 = never)
  };
  struct Nearest {
    std::int64_t voxel = -1;
    const Eigen::Vector3d* point = nullptr;
    double distance2 = 0;
  };
  [[nodiscard]] Nearest nearest_impl(const Eigen::Vector3d& query, double max_distance_m,
                                     int max_rings) const;
  [[nodiscard]] bool normal_stale(const Voxel& voxel) const;
  [[nodiscard]] VoxelKey key_of(const Eigen::Vector3d& p) const;
  [[nodiscard]] std::int64_t find_slot(const VoxelKey& key) const;
  void insert_index(const VoxelKey& key, std::uint32_t voxel_index);
  void rebuild_index();
  void update_normal(Voxel& voxel, std::vector<Eigen::Vector3d>& scratch) const;

  VoxelMapConfig config_;
  double min_point_distance2_m2_ = 0;
  std::vector<Voxel> voxels_;
  // Open-addressing hash index (linear probing) from voxel key to position in `voxels_`.
  std::vector<std::uint64_t> slot_keys_;
  std::vector<std::uint32_t> slot_values_;
  std::size_t slot_mask_ = 0;
  std::uint32_t update_counter_ = 0;
};

}  // namespace snow
