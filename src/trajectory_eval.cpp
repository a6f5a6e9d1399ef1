// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/trajectory_eval.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>

#include <Eigen/SVD>
#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

constexpr double kRadToDeg = 180.0 / std::numbers::pi;

double rotation_angle_rad(const Eigen::Matrix3d& R) {
  const double c = std::clamp(0.5 * (R.trace() - 1.0), -1.0, 1.0);
  return std::acos(c);
}

Eigen::Isometry3d relative_error(const Eigen::Isometry3d& gt_a, const Eigen::Isometry3d& gt_b,
                                 const Eigen::Isometry3d& est_a, const Eigen::Isometry3d& est_b) {
  return (gt_a.inverse() * gt_b).inverse() * (est_a.inverse() * est_b);
}

}  // namespace

Eigen::Isometry3d umeyama_alignment(const std::vector<Eigen::Vector3d>& src,
                                    const std::vector<Eigen::Vector3d>& dst) {
  SNOW_CHECK(src.size() == dst.size(), "umeyama_alignment: point counts differ");
  SNOW_CHECK(!src.empty(), "umeyama_alignment: no points");
  const auto n = static_cast<double>(src.size());
  Eigen::Vector3d mu_s = Eigen::Vector3d::Zero();
  Eigen::Vector3d mu_d = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < src.size(); ++i) {
    mu_s += src[i];
    mu_d += dst[i];
  }
  mu_s /= n;
  mu_d /= n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < src.size(); ++i) cov += (dst[i] - mu_d) * (src[i] - mu_s).transpose();
  cov /= n;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d S = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) S(2, 2) = -1;
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = svd.matrixU() * S * svd.matrixV().transpose();
  T.translation() = mu_d - T.linear() * mu_s;
  return T;
}

std::vector<Eigen::Isometry3d> change_pose_frame(const std::vector<Eigen::Isometry3d>& poses,
                                                 const Eigen::Isometry3d& T_a_b) {
  std::vector<Eigen::Isometry3d> out;
  out.reserve(poses.size());
  const Eigen::Isometry3d T_b_a = T_a_b.inverse();
  for (const auto& P : poses) out.push_back(T_a_b * P * T_b_a);
  return out;
}

TrajectoryMetrics evaluate_trajectory(const std::vector<Eigen::Isometry3d>& gt_all,
                                      const std::vector<Eigen::Isometry3d>& est_all,
                                      const TrajectoryEvalOptions& options) {
  SNOW_CHECK(gt_all.size() == est_all.size(),
             "evaluate_trajectory: " + std::to_string(gt_all.size()) + " ground-truth poses but " +
                 std::to_string(est_all.size()) + " estimated poses");
  SNOW_CHECK(!gt_all.empty(), "evaluate_trajectory: empty trajectories");
  const std::size_t last = options.to_frame.value_or(gt_all.size() - 1);
  SNOW_CHECK(last < gt_all.size(), "evaluate_trajectory: --to " + std::to_string(last) +
                                       " beyond the last frame " + std::to_string(gt_all.size() - 1));
  SNOW_CHECK(options.from_frame <= last, "evaluate_trajectory: from frame after to frame");
  SNOW_CHECK(options.rpe_distance_m > 0, "evaluate_trajectory: rpe_distance_m must be > 0");

  std::vector<Eigen::Isometry3d> gt(gt_all.begin() + static_cast<std::ptrdiff_t>(options.from_frame),
                                    gt_all.begin() + static_cast<std::ptrdiff_t>(last) + 1);
  std::vector<Eigen::Isometry3d> est(est_all.begin() + static_cast<std::ptrdiff_t>(options.from_frame),
                                     est_all.begin() + static_cast<std::ptrdiff_t>(last) + 1);
  if (options.reanchor) {
    const Eigen::Isometry3d g0 = gt.front().inverse();
    const Eigen::Isometry3d e0 = est.front().inverse();
    for (auto& P : gt) P = g0 * P;
    for (auto& P : est) P = e0 * P;
  }
  const std::size_t n = gt.size();
  TrajectoryMetrics m;
  m.from_frame = options.from_frame;
  m.to_frame = last;
  m.num_poses = n;

  std::vector<double> dist(n, 0.0);  // cumulative gt path length
  for (std::size_t i = 1; i < n; ++i) {
    dist[i] = dist[i - 1] + (gt[i].translation() - gt[i - 1].translation()).norm();
  }
  m.path_length_m = dist.back();

  // ATE after SE(3) alignment.
  std::vector<Eigen::Vector3d> ps(n);
  std::vector<Eigen::Vector3d> pg(n);
  for (std::size_t i = 0; i < n; ++i) {
    ps[i] = est[i].translation();
    pg[i] = gt[i].translation();
  }
  m.T_gt_est = umeyama_alignment(ps, pg);
  double sse = 0;
  double sum = 0;
  double sse_along = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d r = m.T_gt_est * ps[i] - pg[i];
    const double e = r.norm();
    sse += e * e;
    sum += e;
    m.ate_max_m = std::max(m.ate_max_m, e);
    // (A single pose has no travel: the difference is zero.)
    const Eigen::Vector3d travel = pg[std::min(i + 1, n - 1)] - pg[i > 0 ? i - 1 : 0];
    if (travel.norm() > 1e-9) {
      const double along = r.dot(travel.normalized());
      sse_along += along * along;
    }
  }
  m.ate_rmse_m = std::sqrt(sse / static_cast<double>(n));
  m.ate_mean_m = sum / static_cast<double>(n);
  m.ate_along_track_rmse_m = std::sqrt(sse_along / static_cast<double>(n));
  m.ate_cross_track_rmse_m = std::sqrt(std::max(sse - sse_along, 0.0) / static_cast<double>(n));

  // RPE per frame.
  if (n >= 2) {
    double st = 0;
    double sr = 0;
    for (std::size_t i = 0; i + 1 < n; ++i) {
      const Eigen::Isometry3d E = relative_error(gt[i], gt[i + 1], est[i], est[i + 1]);
      st += E.translation().squaredNorm();
      const double r = rotation_angle_rad(E.rotation()) * kRadToDeg;
      sr += r * r;
    }
    m.rpe_frame_trans_rmse_m = std::sqrt(st / static_cast<double>(n - 1));
    m.rpe_frame_rot_rmse_deg = std::sqrt(sr / static_cast<double>(n - 1));
  }

  // RPE over distance segments.
  {
    double st = 0;
    double spct = 0;
    double srot = 0;
    std::size_t j = 0;
    for (std::size_t i = 0; i < n; ++i) {
      j = std::max(j, i + 1);
      while (j < n && dist[j] - dist[i] < options.rpe_distance_m) ++j;
      if (j >= n) break;
      const Eigen::Isometry3d E = relative_error(gt[i], gt[j], est[i], est[j]);
      const double et = E.translation().norm();
      st += et * et;
      spct += 100.0 * et / (dist[j] - dist[i]);
      srot += rotation_angle_rad(E.rotation()) * kRadToDeg;
      ++m.rpe_distance_pairs;
    }
    if (m.rpe_distance_pairs > 0) {
      const auto k = static_cast<double>(m.rpe_distance_pairs);
      m.rpe_distance_trans_rmse_m = std::sqrt(st / k);
      m.rpe_distance_trans_mean_pct = spct / k;
      m.rpe_distance_rot_mean_deg = srot / k;
    }
  }

  // Final drift (no alignment beyond the re-anchoring).
  m.final_error_xyz_m = est.back().translation() - gt.back().translation();
  m.final_error_local_m = gt.back().rotation().transpose() * m.final_error_xyz_m;
  m.final_error_m = m.final_error_xyz_m.norm();
  m.final_error_pct = m.path_length_m > 0 ? 100.0 * m.final_error_m / m.path_length_m : 0.0;
  m.final_rot_error_deg =
      rotation_angle_rad((gt.back().rotation().transpose() * est.back().rotation())) * kRadToDeg;

  // KITTI devkit (evaluate_odometry.cpp): segments from every step-th frame, per length.
  {
    double t_sum = 0;
    double r_sum = 0;
    const std::size_t step = std::max<std::size_t>(1, options.kitti_step_frames);
    for (std::size_t first = 0; first < n; first += step) {
      for (double len : options.kitti_lengths_m) {
        std::size_t lastf = first;
        while (lastf < n && dist[lastf] <= dist[first] + len) ++lastf;
        if (lastf >= n) continue;
        const Eigen::Isometry3d E = relative_error(gt[first], gt[lastf], est[first], est[lastf]);
        t_sum += E.translation().norm() / len;
        r_sum += rotation_angle_rad(E.rotation()) / len;
        ++m.kitti_segments;
      }
    }
    if (m.kitti_segments > 0) {
      const auto k = static_cast<double>(m.kitti_segments);
      m.kitti_t_err_pct = 100.0 * t_sum / k;
      m.kitti_r_err_deg_per_100m = 100.0 * kRadToDeg * r_sum / k;
    }
  }
  return m;
}

std::string TrajectoryMetrics::report() const {
  char buf[1024];
  std::snprintf(buf, sizeof(buf),
                "frames %zu..%zu (%zu poses), path %.3f m\n"
                "ATE (SE3-aligned RMSE) %.4f m (mean %.4f, max %.4f; along-track %.4f, cross-track %.4f)\n"
                "RPE per frame: %.4f m, %.4f deg (RMSE)\n"
                "RPE per %s: %zu pairs, %.4f m RMSE, %.3f %%, %.4f deg\n"
                "final error %.4f m (%.3f %% of path; dx %.4f dy %.4f dz %.4f), rotation %.4f deg\n"
                "final error on the last ground-truth pose's axes: x %.4f y %.4f z %.4f m\n",
                from_frame, to_frame, num_poses, path_length_m, ate_rmse_m, ate_mean_m, ate_max_m,
                ate_along_track_rmse_m, ate_cross_track_rmse_m,
                rpe_frame_trans_rmse_m, rpe_frame_rot_rmse_deg, "10 m", rpe_distance_pairs,
                rpe_distance_trans_rmse_m, rpe_distance_trans_mean_pct, rpe_distance_rot_mean_deg,
                final_error_m, final_error_pct, final_error_xyz_m.x(), final_error_xyz_m.y(),
                final_error_xyz_m.z(), final_rot_error_deg, final_error_local_m.x(),
                final_error_local_m.y(), final_error_local_m.z());
  std::string out = buf;
  if (kitti_t_err_pct) {
    std::snprintf(buf, sizeof(buf), "KITTI: t_err %.4f %%, r_err %.4f deg/100 m over %zu segments\n",
                  *kitti_t_err_pct, *kitti_r_err_deg_per_100m, kitti_segments);
  } else {
    std::snprintf(buf, sizeof(buf), "KITTI: undefined (path shorter than 100 m)\n");
  }
  out += buf;
  return out;
}

std::string to_json(const TrajectoryMetrics& m) {
  nlohmann::ordered_json j;
  j["from_frame"] = m.from_frame;
  j["to_frame"] = m.to_frame;
  j["num_poses"] = m.num_poses;
  j["path_length_m"] = m.path_length_m;
  j["ate_rmse_m"] = m.ate_rmse_m;
  j["ate_mean_m"] = m.ate_mean_m;
  j["ate_max_m"] = m.ate_max_m;
  j["ate_along_track_rmse_m"] = m.ate_along_track_rmse_m;
  j["ate_cross_track_rmse_m"] = m.ate_cross_track_rmse_m;
  j["rpe_frame_trans_rmse_m"] = m.rpe_frame_trans_rmse_m;
  j["rpe_frame_rot_rmse_deg"] = m.rpe_frame_rot_rmse_deg;
  j["rpe_distance_pairs"] = m.rpe_distance_pairs;
  j["rpe_distance_trans_rmse_m"] = m.rpe_distance_trans_rmse_m;
  j["rpe_distance_trans_mean_pct"] = m.rpe_distance_trans_mean_pct;
  j["rpe_distance_rot_mean_deg"] = m.rpe_distance_rot_mean_deg;
  j["final_error_m"] = m.final_error_m;
  j["final_error_xyz_m"] = {m.final_error_xyz_m.x(), m.final_error_xyz_m.y(), m.final_error_xyz_m.z()};
  j["final_error_local_m"] = {m.final_error_local_m.x(), m.final_error_local_m.y(), m.final_error_local_m.z()};
  j["final_error_pct"] = m.final_error_pct;
  j["final_rot_error_deg"] = m.final_rot_error_deg;
  j["kitti_t_err_pct"] = m.kitti_t_err_pct ? nlohmann::ordered_json(*m.kitti_t_err_pct) : nullptr;
  j["kitti_r_err_deg_per_100m"] =
      m.kitti_r_err_deg_per_100m ? nlohmann::ordered_json(*m.kitti_r_err_deg_per_100m) : nullptr;
  j["kitti_segments"] = m.kitti_segments;
  return detail::dump_json(j, 2) + "\n";
}

}  // namespace snow
