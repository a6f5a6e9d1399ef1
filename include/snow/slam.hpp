// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <optional>
#include <cstdint>
#include <string>
#include <unordered_set>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include "snow/odometry.hpp"
#include "snow/types.hpp"

namespace snow {

/// Loop-closure detection and verification (KISS-SLAM / MapClosures style; docs/slam.md).
struct LoopClosureConfig {
  double bev_resolution_m = 0.5;    ///< BEV density image pixel size
  double min_density = 0.05;        ///< normalised densities below this are zeroed
  int orb_features = 500;           ///< ORB features per BEV image
  int orb_fast_threshold = 20;      ///< FAST threshold of the ORB detector
  int max_hamming_distance = 50;    ///< descriptor matches farther than this are dropped
  double ransac_inlier_px = 3.0;    ///< 2-D RANSAC inlier radius, pixels
  int ransac_trials = 688;          ///< 2-point RANSAC trials (deterministic seed)
  int min_inliers = 8;              ///< fewer RANSAC inliers: no candidate
  int skip_recent_submaps = 3;      ///< the newest submaps are never loop candidates
  /// Coarse-to-fine ICP refinement of the 2-D RANSAC guess: plane-aware ICP against the match
  /// submap with the correspondence gate halved from `icp_coarse_distance_m` down to
  /// `icp_max_distance_m` (the BEV guess can be off by a metre or more: a single fine gate then
  /// locks onto the wrong wall).
  double icp_coarse_distance_m = 3.0;
  double icp_max_distance_m = 0.5;  ///< gate of the last (finest) ICP stage and of verification
  /// Voxel of the match submap's ICP map (plane normals); stages with a wider gate use voxels
  /// as large as their gate (one ring of neighbours covers it).
  double icp_voxel_m = 1.0;
  std::size_t max_icp_source_points = 20000;  ///< query points used by ICP (deterministic stride)
  double min_overlap = 0.4;         ///< voxel overlap |A∩B| / min(|A|, |B|) to accept
  double overlap_voxel_m = 1.0;     ///< voxel size of the overlap test
  /// RMS of the final-stage residuals (point-to-plane where the map is planar, else
  /// point-to-point) above this rejects the closure.
  double max_icp_rmse_m = 0.15;
  double min_icp_inlier_fraction = 0.3;  ///< query points within the final gate, at least
  /// Standard deviations added to the ICP covariance of the loop edge (sigma^2 H^-1 is
  /// over-confident: submap points are correlated and not noise-only), metres and degrees.
  double sigma_floor_m = 0.1;
  double sigma_floor_deg = 0.5;
};

/// Pose-graph SLAM on top of LidarOdometry.
struct SlamConfig {
  OdometryConfig odometry;
  double splitting_distance_m = 100.0;  ///< a new submap starts after this straight-line distance
  double submap_voxel_m = 0.5;          ///< voxel size of the stored submap points
  std::size_t max_submap_points = 400000;  ///< cap on stored points per submap (voxelised)
  LoopClosureConfig loop;
  /// Odometry-edge standard deviations per metre travelled between the two submap origins
  /// (translation metres per metre, rotation degrees per metre): the information of an
  /// odometry edge is the inverse of diag(sigma_t^2 I, sigma_r^2 I) with sigma = rate x length.
  double odometry_sigma_m_per_m = 0.01;
  double odometry_sigma_deg_per_m = 0.01;
  /// Cauchy loss scale on loop edges, in standard deviations of the edge (whitened residual).
  double loop_loss_scale = 3.0;
  /// After an optimisation, a loop edge whose squared whitened residual (6 DoF chi^2) exceeds
  /// this is inconsistent with the rest of the graph: the worst such closure is dropped and the
  /// graph re-optimised (until none is left).
  double max_loop_chi2 = 50.0;
  int max_solver_iterations = 50;       ///< Ceres iterations per optimisation
  double loop_information_scale = 1.0;  ///< multiplies the information of loop edges
  /// Spread each submap's correction over its frames (SE(3) interpolation between the
  /// corrections of its origin and of the next submap's, by path length). false: every frame
  /// of a submap moves with the submap origin.
  bool interpolate_corrections = true;
};

/// Throws ConfigError naming the first out-of-range field.
void validate(const SlamConfig& config);

/// An accepted loop closure between two submaps.
struct LoopClosure {
  std::size_t query_submap = 0;     ///< the newer submap
  std::size_t match_submap = 0;     ///< the older submap
  Eigen::Isometry3d T_match_query = Eigen::Isometry3d::Identity();  ///< relative pose
  /// Information (inverse covariance) of the edge residual [translation (m), rotation (rad)]
  /// as `PoseGraphEdge` defines it: from the ICP Gauss-Newton Hessian, sigma^2 H^-1, plus the
  /// configured floors.
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();
  int inliers = 0;                  ///< 2-D RANSAC inliers
  double overlap = 0;               ///< voxel overlap after ICP
  double icp_rmse_m = 0;            ///< RMS of the final-stage ICP residuals
  double icp_inlier_fraction = 0;   ///< query points with a correspondence in the final gate
  double chi2 = 0;                  ///< squared whitened residual after the last optimisation
};

/// Result of verifying one submap pair (also for rejected candidates).
struct LoopCandidate {
  bool accepted = false;
  std::string reason;               ///< why it was rejected ("12 inliers < 8" ...), empty if accepted
  LoopClosure closure;
};

/// A submap: voxelised points in its local frame and its pose.
struct Submap {
  std::size_t first_frame = 0;
  std::size_t last_frame = 0;
  Eigen::Isometry3d T_world_submap = Eigen::Isometry3d::Identity();  ///< odometry (uncorrected)
  std::vector<Eigen::Vector3d> points_submap;  ///< voxelised, submap frame
};

/// Detects and verifies a loop between two submaps: BEV density images, ORB matches, 2-D RANSAC
/// (rigid, 2-point Kabsch), lifted to 3-D and refined with coarse-to-fine plane-aware ICP;
/// accepted on the final ICP residual, inlier fraction and voxel overlap. Place recognition is
/// global (no pose prior). The closure carries the ICP-derived information matrix.
/// Deterministic.
LoopCandidate detect_loop(const Submap& query, const Submap& match, const LoopClosureConfig& config = {});

/// One relative-pose constraint of the pose graph. Residual e = [t_ab - t_meas; 2 vec(q_meas^-1
/// q_ab)] with T_ab = T_from^-1 T_to: translation in the `from` frame (metres), rotation error in
/// the `to` frame (radians, small-angle).
struct PoseGraphEdge {
  std::size_t from = 0;
  std::size_t to = 0;
  Eigen::Isometry3d T_from_to = Eigen::Isometry3d::Identity();
  bool robust = false;      ///< loop edges get a robust (Cauchy) loss
  double weight = 1.0;      ///< scales `information`
  Eigen::Matrix<double, 6, 6> information = Eigen::Matrix<double, 6, 6>::Identity();  ///< of e
};

/// Squared whitened residual e^T (weight information) e of `edge` at the given node poses.
double edge_chi2(const PoseGraphEdge& edge, const std::vector<Eigen::Isometry3d>& poses);

/// Optimises node poses (node 0 fixed) over SE(3) with Ceres (quaternion manifold). Returns the
/// optimised poses. `loss_scale` is the Cauchy scale of robust edges (whitened units).
std::vector<Eigen::Isometry3d> optimize_pose_graph(const std::vector<Eigen::Isometry3d>& initial,
                                                   const std::vector<PoseGraphEdge>& edges,
                                                   double loss_scale = 1.0, int max_iterations = 50);

/// What one `LidarSlam::register_frame` did.
struct SlamFrameResult {
  OdometryFrameResult odometry;        ///< the odometry's own result (uncorrected)
  /// Best estimate of this frame's pose now: the odometry pose moved by the correction of its
  /// submap (the newest optimisation). Later closures may still revise it (`poses()`).
  Eigen::Isometry3d T_world_lidar = Eigen::Isometry3d::Identity();
  std::size_t submap = 0;              ///< submap the frame belongs to
  bool new_submap = false;             ///< a submap was closed before this frame
  std::optional<LoopClosure> closure;  ///< accepted closure found at this frame, if any
  /// Poses of earlier frames changed in this call (a closure re-optimised the graph, or the
  /// odometry's start-up refinement revised them): re-read `poses()`.
  bool poses_revised = false;
};

/// KISS-SLAM-style SLAM: odometry, submaps every `splitting_distance_m`, loop closure between
/// submaps and a pose graph re-optimised after every accepted closure. Frame poses are corrected
/// through their submap. Not thread-safe.
class LidarSlam {
 public:
  explicit LidarSlam(SlamConfig config = {});

  /// Registers the next frame.
  SlamFrameResult register_frame(const Frame& frame);

  /// Corrected T_world_lidar of every registered frame.
  [[nodiscard]] std::vector<Eigen::Isometry3d> poses() const;
  /// Uncorrected odometry poses of every registered frame.
  [[nodiscard]] const std::vector<Eigen::Isometry3d>& odometry_poses() const { return odometry_poses_; }
  [[nodiscard]] const std::vector<LoopClosure>& closures() const { return closures_; }
  /// The odometry underneath (its last_frame_points(), revised_frame_points(), local map).
  [[nodiscard]] const LidarOdometry& odometry() const { return odometry_; }
  [[nodiscard]] const std::vector<Submap>& submaps() const { return submaps_; }
  /// Forces closing the current submap and a final loop search (call at the end of a sequence).
  /// Returns true when that changed the poses.
  bool finish();

 private:
  void add_frame_points(std::size_t frame, const std::vector<Eigen::Vector3d>& points_lidar);
  bool search_loops(std::size_t query);
  void optimize();
  [[nodiscard]] std::vector<Eigen::Isometry3d> submap_corrections() const;

  SlamConfig config_;
  LidarOdometry odometry_;
  std::vector<Eigen::Isometry3d> odometry_poses_;   // per frame
  std::vector<double> path_m_;                      // per frame: odometry path length so far
  std::vector<std::size_t> frame_submap_;           // per frame
  /// Frames whose points wait for the odometry's start-up refinement (their poses change).
  std::vector<std::pair<std::size_t, std::vector<Eigen::Vector3d>>> pending_;
  std::unordered_set<std::int64_t> open_keys_;      // voxels of the open submap
  std::vector<Submap> submaps_;                     // closed submaps and the open one (last)
  std::vector<Eigen::Isometry3d> corrected_submaps_;  // per submap, after optimisation
  std::vector<LoopClosure> closures_;
  bool open_ = false;
};

}  // namespace snow
