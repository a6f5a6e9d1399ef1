// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace snow {

/// What `evaluate_trajectory` measures and over which frames.
struct TrajectoryEvalOptions {
  std::size_t from_frame = 0;            ///< first frame evaluated (inclusive)
  std::optional<std::size_t> to_frame;   ///< last frame evaluated (inclusive); default the last
  /// Re-express both trajectories relative to their pose at `from_frame` (P' = P_from^-1 P).
  bool reanchor = true;
  double rpe_distance_m = 10.0;          ///< segment length of the distance-based RPE
  /// KITTI odometry segment lengths (devkit: 100..800 m) and first-frame step.
  std::vector<double> kitti_lengths_m = {100, 200, 300, 400, 500, 600, 700, 800};
  std::size_t kitti_step_frames = 10;
};

/// Trajectory error metrics (poses T_world_x of the same frames, same frame convention).
struct TrajectoryMetrics {
  std::size_t from_frame = 0;        ///< evaluated range, inclusive
  std::size_t to_frame = 0;
  std::size_t num_poses = 0;
  double path_length_m = 0;          ///< ground-truth path length over the range
  /// ATE: RMSE of positions after the SE(3) (no scale) Umeyama alignment of est onto gt.
  double ate_rmse_m = 0;
  double ate_mean_m = 0;
  double ate_max_m = 0;
  /// The aligned residuals split by the ground truth's direction of travel at each pose (central
  /// difference of its positions; one-sided at the ends): the along-track part (a speed-profile
  /// or scale error) and the cross-track part (heading, lateral and vertical error). Their squares
  /// add up to the ATE's. Where the ground truth does not move, the whole residual is cross-track.
  double ate_along_track_rmse_m = 0;
  double ate_cross_track_rmse_m = 0;
  Eigen::Isometry3d T_gt_est = Eigen::Isometry3d::Identity();  ///< that alignment
  /// RPE between consecutive frames: RMSE of translation (m) and rotation (deg) errors.
  double rpe_frame_trans_rmse_m = 0;
  double rpe_frame_rot_rmse_deg = 0;
  /// RPE over segments of `rpe_distance_m` of ground-truth path (0 pairs when the run is shorter).
  std::size_t rpe_distance_pairs = 0;
  double rpe_distance_trans_rmse_m = 0;
  double rpe_distance_trans_mean_pct = 0;  ///< mean translation error / segment length, %
  double rpe_distance_rot_mean_deg = 0;
  /// Final drift: last estimated position vs ground truth in the (re-anchored) gt frame, no alignment.
  Eigen::Vector3d final_error_xyz_m = Eigen::Vector3d::Zero();
  /// The same error on the axes of the ground truth's last pose, R_gt(last)^T (p_est - p_gt): in
  /// the sensor's own terms (KITTI camera frame: x right, y down, z forward; LiDAR: x forward,
  /// y left, z up).
  Eigen::Vector3d final_error_local_m = Eigen::Vector3d::Zero();
  double final_error_m = 0;
  double final_error_pct = 0;        ///< of the path length
  double final_rot_error_deg = 0;
  /// KITTI devkit metric; nullopt when no segment fits (path shorter than the shortest length).
  std::optional<double> kitti_t_err_pct;
  std::optional<double> kitti_r_err_deg_per_100m;
  std::size_t kitti_segments = 0;

  /// Multi-line human-readable summary.
  [[nodiscard]] std::string report() const;
};

/// Evaluates `est` against `gt` (same length, frame i of each is the same instant).
/// Throws std::invalid_argument (SNOW_CHECK) on mismatched sizes or an empty/invalid range.
TrajectoryMetrics evaluate_trajectory(const std::vector<Eigen::Isometry3d>& gt,
                                      const std::vector<Eigen::Isometry3d>& est,
                                      const TrajectoryEvalOptions& options = {});

/// Least-squares rigid transform T (no scale) minimising sum |dst_i - T src_i|^2 (Umeyama 1991).
Eigen::Isometry3d umeyama_alignment(const std::vector<Eigen::Vector3d>& src,
                                    const std::vector<Eigen::Vector3d>& dst);

/// Re-expresses poses of frame b in frame a: T_a_b * P * T_a_b^-1 per pose (KITTI camera <->
/// LiDAR: camera poses = to_frame(lidar poses, Tr)).
std::vector<Eigen::Isometry3d> change_pose_frame(const std::vector<Eigen::Isometry3d>& poses,
                                                 const Eigen::Isometry3d& T_a_b);

/// Metrics as a JSON object (fields named as in the struct; null where undefined).
std::string to_json(const TrajectoryMetrics& metrics);

}  // namespace snow
