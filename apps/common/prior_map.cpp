// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "common/prior_map.hpp"

#include <cmath>
#include <cstdlib>
#include <sstream>

#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow::app {

std::string parse_initial_pose(const std::string& text, Eigen::Isometry3d& T_map_lidar0) {
  std::vector<double> v;
  std::istringstream in(text);
  std::string tok;
  while (in >> tok) {
    char* end = nullptr;
    const double d = std::strtod(tok.c_str(), &end);
    if (end != tok.c_str() + tok.size() || !std::isfinite(d)) {
      return "--initial-pose: malformed number '" + tok + "'";
    }
    v.push_back(d);
  }
  T_map_lidar0 = Eigen::Isometry3d::Identity();
  constexpr double kDeg = 3.14159265358979323846 / 180.0;
  if (v.size() == 6) {
    T_map_lidar0.linear() = (Eigen::AngleAxisd(v[5] * kDeg, Eigen::Vector3d::UnitZ()) *
                             Eigen::AngleAxisd(v[4] * kDeg, Eigen::Vector3d::UnitY()) *
                             Eigen::AngleAxisd(v[3] * kDeg, Eigen::Vector3d::UnitX()))
                                .toRotationMatrix();
    T_map_lidar0.translation() = Eigen::Vector3d(v[0], v[1], v[2]);
    return {};
  }
  if (v.size() == 12) {
    Eigen::Matrix3d R;
    R << v[0], v[1], v[2], v[4], v[5], v[6], v[8], v[9], v[10];
    if (!(R.transpose() * R).isApprox(Eigen::Matrix3d::Identity(), 1e-4) || R.determinant() < 0) {
      return "--initial-pose: the 3x3 part of the 12 numbers is not a rotation";
    }
    T_map_lidar0.linear() = Eigen::Quaterniond(R).normalized().toRotationMatrix();
    T_map_lidar0.translation() = Eigen::Vector3d(v[3], v[7], v[11]);
    return {};
  }
  return "--initial-pose: expected 6 numbers (x y z roll pitch yaw) or 12 (a KITTI 3x4 pose), got " +
         std::to_string(v.size());
}

std::vector<Eigen::Vector3d> read_prior_map(const std::string& path) {
  const CloudReadResult prior = read_cloud(path);
  if (prior.cloud.empty()) throw IoError(path + ": the prior map has no points");
  std::vector<Eigen::Vector3d> points;
  points.reserve(prior.cloud.size());
  for (const auto& p : prior.cloud.xyz) points.push_back(p.cast<double>());
  return points;
}

}  // namespace snow::app
