// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Global 2-D place search of one sweep in a prior map by correlative matching of bird's-eye-view
// structure grids (exhaustive over yaw, FFT cross-correlation over x-y): the relocalisation
// stage of LidarOdometry (docs/odometry.md, "Global relocalisation"). Deterministic.
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace snow::detail {

struct BevSearchParams {
  double resolution_m = 1.0;    ///< grid cell (and 3-D voxel) size
  /// Height of structure that makes a cell fully occupied, metres above its lowest voxel: a
  /// cell holding only ground (one voxel) scores 0, a wall or pole this tall or taller 1.
  double full_height_m = 2.0;
  double yaw_step_deg = 2.0;    ///< yaw hypotheses every this many degrees over the full turn
  double map_blur_sigma_px = 1.0;  ///< Gaussian blur of the map grid (tolerates half-cell offsets)
  double peak_separation_m = 5.0;  ///< peaks closer than this (same yaw) are one
  int peaks_per_yaw = 3;        ///< local maxima kept per yaw hypothesis
};

/// Structure grid of the prior map, padded by `pad_m` on every side, blurred.
struct BevMap {
  cv::Mat1f grid;
  double x0 = 0, y0 = 0, res = 1.0;  ///< metric x-y of the corner of cell (0, 0)
};

/// Builds the map grid once (`points`: the prior map, map frame). `pad_m`: the query radius, so
/// that a sensor near the map's edge still has a full template position.
BevMap make_bev_map(const std::vector<Eigen::Vector3d>& points, double pad_m, const BevSearchParams& params);

/// One place hypothesis: sensor position and yaw in the map frame and its score, the fraction
/// of the sweep's structure (template weight) that falls on map structure (0..1).
struct BevPeak {
  double x_m = 0, y_m = 0, yaw_rad = 0;
  double score = 0;
};

/// The best `max_peaks` hypotheses for `sweep` (LiDAR frame, points within `radius_m` used),
/// best first; peaks within peak_separation_m and 3 yaw steps of a better one are dropped.
std::vector<BevPeak> search_bev(const BevMap& map, const std::vector<Eigen::Vector3d>& sweep,
                                double radius_m, std::size_t max_peaks, const BevSearchParams& params);

}  // namespace snow::detail
