// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/deskew.hpp"

#include <cmath>
#include <numbers>

#include "snow/error.hpp"
#include "snow/icp.hpp"

namespace snow {

std::vector<double> azimuth_point_times(const std::vector<Eigen::Vector3d>& points_lidar,
                                        double sweep_period_s, SpinDirection direction,
                                        double azimuth_zero_time_s) {
  SNOW_CHECK(sweep_period_s > 0, "azimuth_point_times: sweep_period_s must be > 0");
  SNOW_CHECK(std::isfinite(azimuth_zero_time_s), "azimuth_point_times: azimuth_zero_time_s must be finite");
  // Clockwise: azimuth +pi (-x) at t0 - T/2, 0 (+x) at t0, -pi at t0 + T/2, t0 = azimuth_zero_time_s.
  const double sign = direction == SpinDirection::kClockwise ? -1.0 : 1.0;
  const double scale = sign * sweep_period_s / (2.0 * std::numbers::pi);
  std::vector<double> times(points_lidar.size());
  for (std::size_t i = 0; i < points_lidar.size(); ++i) {
    times[i] = azimuth_zero_time_s + scale * std::atan2(points_lidar[i].y(), points_lidar[i].x());
  }
  return times;
}

std::vector<Eigen::Vector3d> deskew_points(const std::vector<Eigen::Vector3d>& points_lidar,
                                           const std::vector<double>& times_s,
                                           const Eigen::Matrix<double, 6, 1>& twist_per_s,
                                           double reference_time_s) {
  SNOW_CHECK(points_lidar.size() == times_s.size(), "deskew_points: one time per point needed");
  std::vector<Eigen::Vector3d> out(points_lidar.size());
  for (std::size_t i = 0; i < points_lidar.size(); ++i) {
    const Eigen::Isometry3d T_ref_t = se3_exp(twist_per_s * (times_s[i] - reference_time_s));
    out[i] = T_ref_t * points_lidar[i];
  }
  return out;
}

std::vector<Eigen::Vector3d> apply_vertical_angle_correction(
    const std::vector<Eigen::Vector3d>& points_lidar, double angle_deg) {
  if (angle_deg == 0.0) return points_lidar;
  const double angle_rad = angle_deg * std::numbers::pi / 180.0;
  const double c = std::cos(angle_rad);
  const double s = std::sin(angle_rad);
  std::vector<Eigen::Vector3d> out(points_lidar.size());
  for (std::size_t i = 0; i < points_lidar.size(); ++i) {
    // Rodrigues about a = (p x z) / |p x z| = (y, -x, 0) / r: a . p = 0 and
    // a x p = (-x z, -y z, r^2) / r, so p' = c p + s (a x p).
    const Eigen::Vector3d& p = points_lidar[i];
    const double r = std::hypot(p.x(), p.y());
    if (r < 1e-12) {
      out[i] = p;
      continue;
    }
    out[i] = c * p + (s / r) * Eigen::Vector3d(-p.x() * p.z(), -p.y() * p.z(), r * r);
  }
  return out;
}

}  // namespace snow
