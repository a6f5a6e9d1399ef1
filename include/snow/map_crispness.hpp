// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace snow {

/// Settings of `map_crispness`.
struct MapCrispnessConfig {
  double radius_m = 0.3;            ///< neighbourhood radius
  std::size_t min_neighbors = 15;   ///< neighbourhoods with fewer points are skipped
  std::size_t min_sweeps = 3;       ///< and so are those holding points of fewer sweeps
  std::size_t query_stride = 37;    ///< every n-th point (input order) is a query
};

/// Sharpness of a map aggregated from registered sweeps: a registration quality measure that
/// needs no ground truth (misregistered sweeps thicken surfaces). Lower is crisper.
struct MapCrispness {
  std::size_t num_points = 0;
  std::size_t num_neighborhoods = 0;  ///< neighbourhoods that passed the filters
  double mean_thickness_m = 0;        ///< mean of sqrt(smallest covariance eigenvalue)
  double median_thickness_m = 0;
  /// Mean map entropy (Razlaw et al., 2015): mean of 0.5 log det(2 pi e Sigma), nats.
  double mean_map_entropy = 0;

  /// One line: points, neighbourhoods, thickness (mean, median, cm) and entropy.
  [[nodiscard]] std::string report() const;
};

/// Local-plane thickness and map entropy of `points_world`, where `sweep_of_point[i]` names the
/// sweep point i came from (only neighbourhoods seen by `min_sweeps` sweeps count, so a single
/// sweep's own noise does not dominate). Deterministic; serial. Empty input gives zeros.
MapCrispness map_crispness(const std::vector<Eigen::Vector3d>& points_world,
                           const std::vector<std::uint32_t>& sweep_of_point,
                           const MapCrispnessConfig& config = {});

}  // namespace snow
