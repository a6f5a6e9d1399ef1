// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/icp.hpp"

#include <algorithm>
#include <cmath>

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>

#include "detail/icp_internal.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

using Vector6d = Eigen::Matrix<double, 6, 1>;
using Matrix6d = Eigen::Matrix<double, 6, 6>;

Eigen::Matrix3d hat(const Eigen::Vector3d& w) {
  Eigen::Matrix3d m;
  m << 0, -w.z(), w.y(), w.z(), 0, -w.x(), -w.y(), w.x(), 0;
  return m;
}

// Fixed chunk size: the reduction order depends only on the source size, never on threads.
constexpr std::size_t kChunkPoints = 64;

// Consecutive reversing updates (> 120 degrees) that count as an oscillation. One or two happen
// in ordinary convergence (a correspondence set overshoots); a limit cycle repeats them.
constexpr int kOscillationReversals = 3;

struct ChunkSums {
  Matrix6d JTJ = Matrix6d::Zero();
  Vector6d JTr = Vector6d::Zero();
  Matrix6d info = Matrix6d::Zero();  // degeneracy analysis (first iteration only), see below
  double sq_dist = 0;
  double sq_range = 0;  // sum of |source point|^2 over the matched points (sensor frame)
  std::size_t count = 0;
  std::size_t planes = 0;
};

// The scaled parameterisation of the degeneracy analysis (Zhang, Kaess & Singh, ICRA 2016):
// y = [rho_c, L omega], rho_c the translation of a rotation about the sensor position c
// (rho_c = rho - c x omega for the map-frame left twist dx = [rho, omega]), L the characteristic
// range. About the map origin, rotation couples with translation by |c| (hundreds of metres into
// a drive), and radians are not metres; in y every coordinate is a displacement in metres at the
// points. Returns M with dx = M y.
Matrix6d map_twist_from_scaled(const Eigen::Vector3d& c, double L) {
  Matrix6d M = Matrix6d::Identity();
  M.topRightCorner<3, 3>() = hat(c) / L;
  M.bottomRightCorner<3, 3>() = Eigen::Matrix3d::Identity() / L;
  return M;
}

// Degeneracy of one solve, fixed at its first iteration (as LOAM's solution remapping), so the
// degenerate components of the estimate stay at the guess for the whole solve.
struct Degeneracy {
  Matrix6d M = Matrix6d::Identity();                // dx = M y
  Matrix6d M_inv = Matrix6d::Identity();            // y = M^-1 dx
  Eigen::Matrix<double, 6, Eigen::Dynamic> V_well;  // well-conditioned eigenvectors, y coordinates
  bool any = false;
  // Weak directions (eigenvalue in [threshold, soft threshold)): a prior towards the guess,
  // 1/2 y^T P y in the scaled coordinates, y the displacement from the guess.
  Matrix6d P = Matrix6d::Zero();
  bool weak = false;
};

}  // namespace

Eigen::Isometry3d se3_exp(const Vector6d& xi) {
  const Eigen::Vector3d rho = xi.head<3>();
  const Eigen::Vector3d omega = xi.tail<3>();
  const double theta2 = omega.squaredNorm();
  const double theta = std::sqrt(theta2);
  const Eigen::Matrix3d W = hat(omega);
  Eigen::Matrix3d R;
  Eigen::Matrix3d V;
  if (theta < 1e-8) {
    R = Eigen::Matrix3d::Identity() + W + 0.5 * W * W;
    V = Eigen::Matrix3d::Identity() + 0.5 * W + W * W / 6.0;
  } else {
    const double s = std::sin(theta);
    const double c = std::cos(theta);
    R = Eigen::Matrix3d::Identity() + (s / theta) * W + ((1 - c) / theta2) * W * W;
    V = Eigen::Matrix3d::Identity() + ((1 - c) / theta2) * W +
        ((theta - s) / (theta2 * theta)) * W * W;
  }
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = V * rho;
  return T;
}

Vector6d se3_log(const Eigen::Isometry3d& T) {
  const Eigen::AngleAxisd aa(T.rotation());
  const double theta = aa.angle();
  const Eigen::Vector3d omega = aa.axis() * theta;
  const Eigen::Matrix3d W = hat(omega);
  Eigen::Matrix3d V_inv;
  if (theta < 1e-8) {
    V_inv = Eigen::Matrix3d::Identity() - 0.5 * W + W * W / 12.0;
  } else {
    const double half = 0.5 * theta;
    V_inv = Eigen::Matrix3d::Identity() - 0.5 * W +
            (1.0 - half * std::cos(half) / std::sin(half)) / (theta * theta) * W * W;
  }
  Vector6d xi;
  xi.head<3>() = V_inv * T.translation();
  xi.tail<3>() = omega;
  return xi;
}

std::optional<IcpResidual> icp_residual_from_string(const std::string& name) {
  if (name == "point_to_point") return IcpResidual::kPointToPoint;
  if (name == "plane_aware") return IcpResidual::kPlaneAware;
  return std::nullopt;
}

std::string to_string(IcpResidual residual) {
  return residual == IcpResidual::kPointToPoint ? "point_to_point" : "plane_aware";
}

namespace detail {

IcpResult align_points_to_map(const std::vector<Eigen::Vector3d>& source, const VoxelHashMap& map,
                              const Eigen::Isometry3d& T_map_source_guess, const IcpConfig& config,
                              ChunkRunner& runner, const Eigen::Isometry3d* T_map_source_anchor) {
  SNOW_CHECK(config.max_correspondence_distance_m > 0,
             "align_points_to_map: max_correspondence_distance_m must be > 0");
  SNOW_CHECK(config.kernel_scale_m > 0, "align_points_to_map: kernel_scale_m must be > 0");
  IcpResult result;
  result.T_map_source = T_map_source_guess;
  if (map.empty() || source.empty()) return result;

  const std::size_t num_chunks = (source.size() + kChunkPoints - 1) / kChunkPoints;
  std::vector<ChunkSums> sums(num_chunks);
  const double max_dist = config.max_correspondence_distance_m;
  const double s = config.kernel_scale_m;
  const double s2 = s * s;
  const bool plane_aware = config.residual == IcpResidual::kPlaneAware;

  // degeneracy_threshold 0 = plain Gauss-Newton: no analysis, so no soft band either.
  const bool analyse_degeneracy = config.degeneracy_threshold > 0;
  Degeneracy degeneracy;
  double mu = 0;  // Marquardt damping, 0 = Gauss-Newton
  Vector6d last_dx = Vector6d::Zero();
  int reversals = 0;  // consecutive updates turning back on the previous one
  Vector6d y_acc = Vector6d::Zero();  // displacement from the guess, scaled coordinates
  for (int iter = 0; iter < config.max_num_iterations; ++iter) {
    const Eigen::Isometry3d T = result.T_map_source;
    const bool analyse = analyse_degeneracy && iter == 0;
    runner.for_each_chunk(num_chunks, [&](std::size_t c) {
      ChunkSums acc;
      const std::size_t end = std::min(source.size(), (c + 1) * kChunkPoints);
      for (std::size_t i = c * kChunkPoints; i < end; ++i) {
        const Eigen::Vector3d p = T * source[i];
        const auto nn = map.nearest(p, max_dist, config.max_search_rings);
        if (!nn) continue;
        const Eigen::Vector3d r = p - nn->point;
        acc.sq_dist += r.squaredNorm();
        acc.sq_range += source[i].squaredNorm();
        ++acc.count;
        if (analyse && nn->fit_normal) {
          // Localisability (X-ICP, Tuna et al. 2023): what the correspondence constrains is its
          // surface's normal, also where the solver uses point-to-point (the nearest map point
          // slides along a surface, so point-to-point rows claim tangential information that
          // the scene does not have: at a tunnel's wall-floor edges, for one).
          const Eigen::Vector3d& n = *nn->fit_normal;
          const double rn = n.dot(r);
          Vector6d J;
          J.head<3>() = n;
          J.tail<3>() = p.cross(n);
          acc.info.noalias() += s2 / ((s + rn * rn) * (s + rn * rn)) * J * J.transpose();
        }
        if (plane_aware && nn->normal) {
          // Point-to-plane: r_n = n . r, J = [n^T, (p x n)^T].
          const Eigen::Vector3d& n = *nn->normal;
          const double rn = n.dot(r);
          Vector6d J;
          J.head<3>() = n;
          J.tail<3>() = p.cross(n);
          const double w = s2 / ((s + rn * rn) * (s + rn * rn));
          acc.JTJ.noalias() += w * J * J.transpose();
          acc.JTr.noalias() += w * rn * J;
          ++acc.planes;
        } else {
          // Point-to-point (KISS-ICP eq. 7): J = [I, -[p]x].
          const double w = s2 / ((s + r.squaredNorm()) * (s + r.squaredNorm()));
          Eigen::Matrix<double, 3, 6> J;
          J.leftCols<3>().setIdentity();
          J.rightCols<3>() = -hat(p);
          acc.JTJ.noalias() += w * J.transpose() * J;
          acc.JTr.noalias() += w * J.transpose() * r;
        }
      }
      sums[c] = acc;
    });
    ChunkSums total;
    for (const auto& cs : sums) {  // fixed order: deterministic for every thread count
      total.JTJ += cs.JTJ;
      total.JTr += cs.JTr;
      total.sq_dist += cs.sq_dist;
      total.sq_range += cs.sq_range;
      total.info += cs.info;
      total.count += cs.count;
      total.planes += cs.planes;
    }
    result.iterations = iter + 1;
    result.num_correspondences = total.count;
    result.num_plane_residuals = total.planes;
    result.rmse_m = total.count > 0 ? std::sqrt(total.sq_dist / static_cast<double>(total.count)) : 0;
    if (total.count < 6) break;  // under-determined: keep the current estimate
    const double n = static_cast<double>(total.count);
    if (iter == 0) {
      result.scale_range_m = std::max(std::sqrt(total.sq_range / n), 1e-3);
      degeneracy.M = map_twist_from_scaled(T.translation(), result.scale_range_m);
      degeneracy.M_inv = degeneracy.M.inverse();
    }
    if (analyse) {
      // Eigen-decomposition of the information per correspondence in the scaled
      // parameterisation; directions below the threshold keep the guess.
      const Eigen::SelfAdjointEigenSolver<Matrix6d> eig(degeneracy.M.transpose() * total.info *
                                                        degeneracy.M / n);
      result.min_eigenvalue = eig.eigenvalues()(0);  // ascending
      int k = 0;
      while (k < 6 && eig.eigenvalues()(k) < config.degeneracy_threshold) {
        result.degenerate_directions.push_back(eig.eigenvectors().col(k));
        ++k;
      }
      result.num_degenerate_directions = k;
      degeneracy.any = k > 0;
      degeneracy.V_well = eig.eigenvectors().rightCols(6 - k);
      if (k == 6) break;  // nothing is constrained: keep the guess
      // Soft band: a direction v with eigenvalue lambda in [t, u) gets a prior towards the guess,
      // 1/2 beta (v^T y)^2, that scales the solver's own estimate along v by
      // alpha = (lambda - t) / (u - t): beta = h (1 / alpha - 1), h = 1 / (v^T H^-1 v) the
      // solver's curvature along v with the other directions free (in the well-conditioned
      // subspace). alpha -> 0 at the threshold is the hard constraint, alpha -> 1 at u plain
      // Gauss-Newton: continuous. Fixed at the first iteration, like the subspace.
      const double t = config.degeneracy_threshold;
      const double u = config.degeneracy_soft_threshold;
      if (k < 6 && eig.eigenvalues()(k) < u) {
        const Eigen::MatrixXd& V = degeneracy.V_well;
        const Eigen::MatrixXd H_w = V.transpose() * degeneracy.M.transpose() * total.JTJ * degeneracy.M * V;
        const Eigen::LDLT<Eigen::MatrixXd> H_w_ldlt(H_w);
        for (int j = k; j < 6 && eig.eigenvalues()(j) < u; ++j) {
          const Vector6d v = eig.eigenvectors().col(j);
          const Eigen::VectorXd e = Eigen::VectorXd::Unit(6 - k, j - k);
          double h = 1.0 / H_w_ldlt.solve(e)(j - k);
          if (!(h > 0 && std::isfinite(h))) h = H_w(j - k, j - k);
          const double alpha = (eig.eigenvalues()(j) - t) / (u - t);
          const double beta = h * (1.0 / std::max(alpha, 1e-9) - 1.0);
          degeneracy.P.noalias() += beta * v * v.transpose();
          degeneracy.weak = true;
          ++result.num_weak_directions;
        }
        // Continuing an earlier solve: the prior is on the displacement from its start.
        if (degeneracy.weak && T_map_source_anchor != nullptr) {
          y_acc = degeneracy.M_inv * se3_log(T * T_map_source_anchor->inverse());
        }
      }
    }
    // Gauss-Newton; restricted to the well-conditioned subspace when a direction is degenerate
    // (Zhang et al.'s solution remapping); damped when the iteration oscillates (Marquardt,
    // H + mu diag(H), in the scaled coordinates, or in the well-conditioned eigenbasis).
    const auto solve = [&](double damping) -> Vector6d {
      if (!degeneracy.any && !degeneracy.weak && damping == 0) {
        return total.JTJ.ldlt().solve(-total.JTr);
      }
      const Matrix6d& M = degeneracy.M;
      const Eigen::MatrixXd V = degeneracy.any ? degeneracy.V_well
                                               : Eigen::Matrix<double, 6, Eigen::Dynamic>(
                                                     Matrix6d::Identity());
      const Eigen::MatrixXd B = M * V;
      Eigen::MatrixXd H_w = B.transpose() * total.JTJ * B;
      Eigen::VectorXd g_w = B.transpose() * total.JTr;
      if (degeneracy.weak) {  // the prior on the displacement from the guess, y_acc + y
        H_w.noalias() += V.transpose() * degeneracy.P * V;
        g_w.noalias() += V.transpose() * (degeneracy.P * y_acc);
      }
      H_w.diagonal() *= 1.0 + damping;
      const Eigen::VectorXd y_w = H_w.ldlt().solve(-g_w);
      return B * y_w;
    };
    Vector6d dx = solve(mu);
    const bool reversed = iter > 0 && dx.dot(last_dx) < -0.5 * dx.norm() * last_dx.norm();
    reversals = reversed ? reversals + 1 : 0;
    if (config.damp_oscillation && reversals >= kOscillationReversals) {
      // The updates keep turning back: the correspondences flip between two sets, a limit
      // cycle that plain Gauss-Newton repeats up to max_num_iterations.
      mu = mu > 0 ? 2 * mu : 1.0;
      dx = solve(mu);
      ++result.damped_iterations;
    } else if (mu > 0) {
      mu = mu < 1.0 / 16 ? 0 : 0.25 * mu;
    }
    if (!dx.allFinite()) break;
    last_dx = dx;
    if (degeneracy.weak) y_acc.noalias() += degeneracy.M_inv * dx;
    result.T_map_source = se3_exp(dx) * result.T_map_source;
    if (dx.norm() < config.convergence_criterion) {
      result.converged = true;
      break;
    }
  }
  // Re-orthonormalise the rotation against drift from many small compositions.
  const Eigen::Quaterniond q(result.T_map_source.rotation());
  result.T_map_source.linear() = q.normalized().toRotationMatrix();
  return result;
}

IcpResult align_points_to_map_continued(const std::vector<Eigen::Vector3d>& source,
                                        const VoxelHashMap& map,
                                        const Eigen::Isometry3d& T_map_source_guess,
                                        const IcpConfig& config,
                                        const Eigen::Isometry3d& T_map_source_anchor) {
  ChunkRunner runner(config.num_threads);
  return align_points_to_map(source, map, T_map_source_guess, config, runner, &T_map_source_anchor);
}

}  // namespace detail

IcpResult align_points_to_map(const std::vector<Eigen::Vector3d>& source, const VoxelHashMap& map,
                              const Eigen::Isometry3d& T_map_source_guess,
                              const IcpConfig& config) {
  detail::ChunkRunner runner(config.num_threads);
  return detail::align_points_to_map(source, map, T_map_source_guess, config, runner);
}

}  // namespace snow
