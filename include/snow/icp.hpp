// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "snow/voxel_map.hpp"

namespace snow {

/// Residual used by the ICP.
enum class IcpResidual {
  kPointToPoint,  ///< KISS-ICP: r = T p - q (3 rows)
  /// Point-to-plane where the matched map voxel is planar (r = n . (T p - q), 1 row),
  /// point-to-point elsewhere. Constrains z through ground and wall planes.
  kPlaneAware,
};

/// Settings of one robust ICP alignment against a voxel map.
struct IcpConfig {
  double max_correspondence_distance_m = 6.0;  ///< gate on the nearest-neighbour distance
  double kernel_scale_m = 2.0;       ///< Geman-McClure scale: w = s^2 / (s + r^2)^2
  int max_num_iterations = 500;      ///< Gauss-Newton iterations at most
  double convergence_criterion = 1e-4;  ///< stop when |dx| (mixed m / rad) falls below
  int max_search_rings = 1;          ///< voxel shells searched per query (1 = 27 voxels)
  IcpResidual residual = IcpResidual::kPointToPoint;
  int num_threads = 1;               ///< 0 = all hardware threads; results do not depend on it
  /// Degeneracy threshold (Zhang, Kaess & Singh, ICRA 2016), dimensionless: a direction is
  /// degenerate when its eigenvalue of the scaled Gauss-Newton matrix, per correspondence, is
  /// below this. Scaled: the twist is taken about the sensor position (the guess's translation)
  /// with the rotation in metres at the RMS range of the matched points, [t_m, L*omega_m]; so an
  /// eigenvalue is the (kernel-weighted) number of correspondences that fully constrain that
  /// direction, divided by the number of correspondences. Degenerate directions keep the guess
  /// (solution remapping: the update is solved in the well-conditioned subspace only).
  /// 0 = off (plain Gauss-Newton). docs/odometry.md, "Degeneracy-aware ICP".
  double degeneracy_threshold = 0.005;
  /// Upper end of the soft band, dimensionless like `degeneracy_threshold`: a direction whose
  /// eigenvalue lambda lies in [degeneracy_threshold, degeneracy_soft_threshold) is weakly
  /// constrained and gets a prior towards the guess that scales the solver's step along it by
  /// alpha = (lambda - t) / (u - t) (in the quadratic model), continuous from "keeps the guess"
  /// at the threshold to plain Gauss-Newton at u. <= degeneracy_threshold = no band (the hard
  /// threshold only), the default here: a guess is not always a prediction worth pulling towards.
  /// LidarOdometry sets OdometryConfig::degeneracy_soft_threshold (0.008) where it has a motion
  /// prediction.
  double degeneracy_soft_threshold = 0.0;
  /// Marquardt damping on oscillation: when an update turns back by more than 120 degrees on the
  /// previous one (the correspondences flip between two sets), the system is damped,
  /// (H + mu diag(H)) dx = -g, mu doubling on every further reversal and decaying by 4x
  /// otherwise, so a limit cycle shrinks below the convergence criterion. false = plain GN.
  bool damp_oscillation = true;
};

/// Outcome of an ICP alignment.
struct IcpResult {
  Eigen::Isometry3d T_map_source = Eigen::Isometry3d::Identity();  ///< estimate
  int iterations = 0;                ///< Gauss-Newton iterations run
  bool converged = false;            ///< |dx| fell below the criterion
  std::size_t num_correspondences = 0;  ///< in the last iteration
  std::size_t num_plane_residuals = 0;  ///< of those, point-to-plane ones
  double rmse_m = 0;                 ///< RMS point-to-point distance of the last correspondences
  /// Smallest eigenvalue of the scaled Gauss-Newton matrix per correspondence at the first
  /// iteration (see IcpConfig::degeneracy_threshold); 0 when no iteration ran.
  double min_eigenvalue = 0;
  /// Directions at the first iteration whose eigenvalue fell below the threshold (kept at the guess).
  int num_degenerate_directions = 0;
  /// Their unit eigenvectors in the scaled parameterisation [t_m, L*omega_m], map-frame axes, the
  /// rotation about the sensor position; smallest eigenvalue first.
  std::vector<Eigen::Matrix<double, 6, 1>> degenerate_directions;
  /// Directions in the soft band (IcpConfig::degeneracy_soft_threshold), pulled towards the guess.
  int num_weak_directions = 0;
  double scale_range_m = 0;          ///< L: RMS range of the matched source points, sensor frame
  int damped_iterations = 0;         ///< iterations that used the oscillation damping
};

/// Aligns `source` points (source frame) to `map` starting from `T_map_source_guess`:
/// Gauss-Newton with a Geman-McClure kernel, T <- exp(dx) T (KISS-ICP §III-D); degenerate
/// directions keep the guess and oscillations are damped (IcpConfig).
/// An empty map or source returns the guess with zero iterations.
/// Deterministic: correspondences and normal equations are accumulated over a fixed chunking of
/// `source` and summed in chunk order, so the result is bit-identical for every thread count.
/// Uses its own tbb::task_arena of `config.num_threads`; no global thread state.
IcpResult align_points_to_map(const std::vector<Eigen::Vector3d>& source,
                              const VoxelHashMap& map,
                              const Eigen::Isometry3d& T_map_source_guess,
                              const IcpConfig& config = {});

/// SE(3) exponential of a twist (rotation vector omega, translation rho) = (rho, omega)
/// ordering [tx ty tz rx ry rz], as in Sophus.
Eigen::Isometry3d se3_exp(const Eigen::Matrix<double, 6, 1>& xi);
/// Inverse of `se3_exp`.
Eigen::Matrix<double, 6, 1> se3_log(const Eigen::Isometry3d& T);

/// Parses "point_to_point" / "plane_aware"; nullopt otherwise.
std::optional<IcpResidual> icp_residual_from_string(const std::string& name);
/// Name of a residual as accepted by `icp_residual_from_string`.
std::string to_string(IcpResidual residual);

}  // namespace snow
