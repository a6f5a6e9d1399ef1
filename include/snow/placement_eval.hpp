// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// Where a 4DSG window holds its objects, against the points they were made of and against the
// ground truth: per observation, the distance of its centroid to the centroid of its points under
// the run's (final) poses (consistency), and to the centroid of the ground-truth instance most of
// those points belong to, placed with the ground-truth pose (accuracy).

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "snow/fourdsg.hpp"

namespace snow {

/// One frame of a run for `evaluate_placement`: the scan and both labellings, in input order.
struct PlacementFrame {
  std::size_t frame_index = 0;        ///< `Frame::index`; observations refer to it
  std::vector<Eigen::Vector3f> xyz;   ///< the scan, LiDAR frame, metres
  /// The run's label per point: object id << 16 (`snow_run`'s labels/, SemanticKITTI layout).
  std::vector<std::uint32_t> est;
  std::vector<std::uint32_t> gt;      ///< ground-truth label per point: instance << 16 | class; instance 0 = none
  /// The run's pose of the frame (its world frame), e.g. the final SLAM estimate.
  Eigen::Isometry3d T_world_lidar = Eigen::Isometry3d::Identity();
  /// The ground-truth pose of the frame (the ground truth's world frame).
  Eigen::Isometry3d T_gtworld_lidar = Eigen::Isometry3d::Identity();
};

/// Configuration of `evaluate_placement`.
struct PlacementEvalConfig {
  /// An observation is scored against its majority ground-truth instance only when that instance
  /// holds at least this share of the observation's points; in (0, 1].
  double min_share = 0.5;
};

/// The placement of one observation.
struct ObservationPlacement {
  ObjectId object_id = 0;
  std::size_t frame_index = 0;
  std::size_t points = 0;         ///< points labelled with the object in the frame
  /// |c_world − centroid of those points under `T_world_lidar`|, metres (0 when `points` is 0).
  double consistency_m = 0;
  /// The ground-truth instance holding most of the points (ties: the lowest id); 0 when none does.
  std::uint32_t gt_instance = 0;
  std::size_t gt_votes = 0;       ///< points of the observation on `gt_instance`
  bool matched = false;           ///< `gt_votes` ≥ min_share · points (and an instance exists)
  /// When matched: |T_gtworld_world · c_world − centroid of the instance's points under
  /// `T_gtworld_lidar`|, metres.
  double error_m = 0;
};

/// Result of `evaluate_placement`.
struct PlacementEvalResult {
  std::size_t observations = 0;      ///< observations in the window
  std::size_t matched = 0;           ///< scored against a ground-truth instance
  std::size_t no_instance = 0;       ///< no point on any ground-truth instance
  std::size_t below_share = 0;       ///< majority instance below `min_share`
  std::size_t without_points = 0;    ///< no point labelled with the object in its frame
  double mean_error_m = 0;           ///< mean `error_m` over matched observations (0 when none)
  double max_consistency_m = 0;      ///< largest `consistency_m`
  std::size_t first_frame = 0;       ///< lowest frame with an observation (0 when none)
  std::size_t last_frame = 0;        ///< highest frame with an observation
  /// Every observation, by frame, then in the window's object order.
  std::vector<ObservationPlacement> per_observation;
};

/// Scores the placement of every observation of `graph` (see `PlacementEvalResult`). The run's
/// world frame maps onto the ground truth's by `T_gtworld_world` (e.g. through the first frame:
/// T_gtworld_lidar(0) · T_world_lidar(0)⁻¹). `frames` must hold every frame with an observation
/// (SNOW_CHECK), each with as many labels as points (SNOW_CHECK); `ConfigError` for a `min_share`
/// outside (0, 1]. Linear in the points of the frames.
PlacementEvalResult evaluate_placement(const FourDsg& graph, std::span<const PlacementFrame> frames,
                                       const Eigen::Isometry3d& T_gtworld_world,
                                       const PlacementEvalConfig& config = {});

/// The frames with an observation in `graph`, ascending, without duplicates.
std::vector<std::size_t> observed_frames(const FourDsg& graph);

}  // namespace snow
