// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/map_crispness.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <unordered_map>

#include <Eigen/Eigenvalues>

#include "snow/error.hpp"

namespace snow {
namespace {

struct CellHash {
  std::size_t operator()(const Eigen::Vector3i& k) const {
    return static_cast<std::size_t>(static_cast<std::uint32_t>(k.x()) * 73856093U ^
                                    static_cast<std::uint32_t>(k.y()) * 19349669U ^
                                    static_cast<std::uint32_t>(k.z()) * 83492791U);
  }
};
struct CellEq {
  bool operator()(const Eigen::Vector3i& a, const Eigen::Vector3i& b) const { return a == b; }
};

}  // namespace

std::string MapCrispness::report() const {
  char buf[200];
  std::snprintf(buf, sizeof buf,
                "%zu points, %zu neighbourhoods: thickness mean %.3f cm, median %.3f cm; "
                "map entropy %.4f\n",
                num_points, num_neighborhoods, 100.0 * mean_thickness_m, 100.0 * median_thickness_m,
                mean_map_entropy);
  return buf;
}

MapCrispness map_crispness(const std::vector<Eigen::Vector3d>& points_world,
                           const std::vector<std::uint32_t>& sweep_of_point,
                           const MapCrispnessConfig& config) {
  SNOW_CHECK(points_world.size() == sweep_of_point.size(),
             "map_crispness: one sweep index per point needed");
  SNOW_CHECK(config.radius_m > 0 && config.query_stride >= 1 && config.min_neighbors >= 4,
             "map_crispness: radius_m > 0, query_stride >= 1 and min_neighbors >= 4 needed");
  MapCrispness out;
  out.num_points = points_world.size();
  const double r = config.radius_m;
  const auto cell_of = [r](const Eigen::Vector3d& p) {
    return Eigen::Vector3i(static_cast<int>(std::floor(p.x() / r)), static_cast<int>(std::floor(p.y() / r)),
                           static_cast<int>(std::floor(p.z() / r)));
  };
  std::unordered_map<Eigen::Vector3i, std::vector<std::uint32_t>, CellHash, CellEq> grid;
  for (std::size_t i = 0; i < points_world.size(); ++i) {
    grid[cell_of(points_world[i])].push_back(static_cast<std::uint32_t>(i));
  }
  std::vector<double> thickness;
  double entropy_sum = 0;
  std::vector<std::uint32_t> nb;
  std::vector<std::uint32_t> sweeps;
  const double r2 = r * r;
  for (std::size_t q = 0; q < points_world.size(); q += config.query_stride) {
    const Eigen::Vector3d& p = points_world[q];
    const Eigen::Vector3i c = cell_of(p);
    nb.clear();
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(c + Eigen::Vector3i(dx, dy, dz));
          if (it == grid.end()) continue;
          for (const std::uint32_t j : it->second) {
            if ((points_world[j] - p).squaredNorm() <= r2) nb.push_back(j);
          }
        }
      }
    }
    if (nb.size() < config.min_neighbors) continue;
    sweeps.clear();
    for (const std::uint32_t j : nb) {
      const std::uint32_t s = sweep_of_point[j];
      if (std::find(sweeps.begin(), sweeps.end(), s) == sweeps.end()) {
        sweeps.push_back(s);
        if (sweeps.size() >= config.min_sweeps) break;
      }
    }
    if (sweeps.size() < config.min_sweeps) continue;
    // Covariance about the mean, accumulated in the cell hash's visiting order (deterministic).
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const std::uint32_t j : nb) mean += points_world[j];
    mean /= static_cast<double>(nb.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const std::uint32_t j : nb) {
      const Eigen::Vector3d d = points_world[j] - mean;
      cov.noalias() += d * d.transpose();
    }
    cov /= static_cast<double>(nb.size());
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(cov, Eigen::EigenvaluesOnly);
    thickness.push_back(std::sqrt(std::max(0.0, solver.eigenvalues()(0))));
    const double det = (2.0 * std::numbers::pi * std::numbers::e * cov).determinant();
    entropy_sum += 0.5 * std::log(std::max(det, 1e-300));
  }
  out.num_neighborhoods = thickness.size();
  if (thickness.empty()) return out;
  double sum = 0;
  for (const double t : thickness) sum += t;
  out.mean_thickness_m = sum / static_cast<double>(thickness.size());
  std::nth_element(thickness.begin(), thickness.begin() + static_cast<std::ptrdiff_t>(thickness.size() / 2),
                   thickness.end());
  out.median_thickness_m = thickness[thickness.size() / 2];
  out.mean_map_entropy = entropy_sum / static_cast<double>(thickness.size());
  return out;
}

}  // namespace snow
