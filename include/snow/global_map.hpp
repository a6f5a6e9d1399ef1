// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "snow/odometry.hpp"
#include "snow/types.hpp"

namespace snow {

/// Settings of a `GlobalMapBuilder`.
struct GlobalMapConfig {
  double voxel_size_m = 0.2;  ///< the map keeps one point per voxel of this edge length
};

/// Throws ConfigError naming the field ("global_map.voxel_size_m must be > 0, got 0").
void validate(const GlobalMapConfig& config);

/// Global map export (docs/odometry.md, "Global map export"): the points of every frame, as the
/// odometry used them (`LidarOdometry::last_frame_points()`: range-filtered, 0.5 voxel_size_m
/// downsampled, corrected, deskewed; LiDAR frame), placed with the *final* poses and
/// voxel-downsampled to one point per `voxel_size_m` voxel: the first point in frame order (then
/// point order), so the map is a subset of the frames' points, not centroids.
///
/// Memory is bounded by the map's voxel count, not the number of frames: a frame's points are
/// placed with the best pose estimate at the time they are added, and only the first point of
/// each voxel not yet occupied is kept (with its frame index and LiDAR-frame coordinates, 16
/// bytes); `map(final poses)` moves the kept points with the final poses and downsamples them
/// again. Where no pose is revised later this is exactly the downsampling of all frames with the
/// final poses. Where poses are revised after the points were added (SLAM loop closures), the
/// points are exactly where the final poses put them, but which point represents a voxel was
/// chosen under the earlier estimate (a point whose voxel was taken under that estimate is
/// missing, at most one voxel from a kept one). `add_odometry_frame` holds the odometry's
/// start-up frames (at most `startup_refine_frames` + 1) until its refinement revised their
/// poses and re-deskewed their points, and then takes those.
/// Not thread-safe; serial and deterministic (the map depends on neither the thread count of the
/// odometry nor on anything but the points, poses and order added).
class GlobalMapBuilder {
 public:
  /// Throws ConfigError on an invalid config.
  explicit GlobalMapBuilder(const GlobalMapConfig& config = {});

  /// Adds frame `frame`'s points (LiDAR frame) placed with `T_world_lidar`, the current best
  /// estimate of its pose. Frames must arrive in strictly increasing order (SNOW_CHECK).
  /// Non-finite points and points more than 2^20 voxels from the origin are skipped (counted).
  void add_frame(std::size_t frame, const std::vector<Eigen::Vector3d>& points_lidar,
                 const Eigen::Isometry3d& T_world_lidar);

  /// Adds the frame `odometry` just registered (call once after every `register_frame`, with its
  /// result): `odometry.last_frame_points()` placed with `T_world_lidar` (the frame's best pose:
  /// `result.T_world_lidar`, or `SlamFrameResult::T_world_lidar` under SLAM). Start-up frames
  /// wait until the start-up refinement ran (`result.revised_poses` > 0); then the revised frames
  /// are added with `odometry.revised_frame_points()` and `odometry.poses()`.
  void add_odometry_frame(const LidarOdometry& odometry, const OdometryFrameResult& result,
                          const Eigen::Isometry3d& T_world_lidar);

  /// The map: every kept point moved into the world by `T_world_lidar[its frame]` (the final
  /// poses, e.g. `LidarOdometry::poses()` or `LidarSlam::poses()`), then one point per voxel,
  /// the first in frame order. Frames still waiting for the start-up refinement are included.
  /// `T_world_lidar` must cover every frame added (SNOW_CHECK). O(kept points).
  [[nodiscard]] PointCloud map(const std::vector<Eigen::Isometry3d>& T_world_lidar) const;

  /// Points kept so far (an upper bound of the map's size).
  [[nodiscard]] std::size_t num_points() const { return entries_.size(); }
  /// Frames held back until the odometry's start-up refinement revises them.
  [[nodiscard]] std::size_t num_pending_frames() const { return pending_.size(); }
  /// Points skipped because they were non-finite or beyond the key range.
  [[nodiscard]] std::size_t num_skipped_points() const { return skipped_; }
  [[nodiscard]] const GlobalMapConfig& config() const { return config_; }

 private:
  struct Entry {
    std::uint32_t frame;
    Eigen::Vector3f p_lidar;
  };
  struct PendingFrame {
    std::size_t frame;
    std::vector<Eigen::Vector3d> points_lidar;
  };
  /// Open-addressing set of packed voxel keys (21 bits per axis), growing by doubling.
  class KeySet {
   public:
    bool insert(std::uint64_t key);
    [[nodiscard]] std::size_t size() const { return size_; }

   private:
    void grow();
    std::vector<std::uint64_t> slots_;
    std::size_t size_ = 0;
  };

  GlobalMapConfig config_;
  std::vector<Entry> entries_;  // frame order, then point order
  KeySet keys_;
  std::vector<PendingFrame> pending_;
  std::size_t skipped_ = 0;
  bool any_frame_ = false;
  std::size_t last_frame_ = 0;
};

}  // namespace snow
