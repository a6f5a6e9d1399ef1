// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Global 2-D place search of one sweep in a prior map by correlative matching of bird's-eye-view
// structure grids (exhaustive over yaw, FFT cross-correlation over x-y): the relocalisation
// stage of LidarOdometry (docs/odometry.md, "Global relocalisation"). Deterministic.
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

namespace snow::detail {

struct BevSearchParams {
  double resolution_m = 1.0;    ///< grid cell (and 3-D voxel) size of the fine search
  /// Height of structure that makes a cell fully occupied, metres above its lowest voxel: a
  /// cell holding only ground (one voxel) scores 0, a wall or pole this tall or taller 1.
  double full_height_m = 2.0;
  /// Coarse-to-fine (multi-resolution correlative matching): the full yaw sweep runs on a grid
  /// this many times coarser (max-pooled, so structure is not averaged away) at twice the yaw
  /// step; the best coarse_hypotheses are then refined on the fine grid around their position
  /// and yaw. 1 = the full sweep on the fine grid.
  int coarse_factor = 2;
  int coarse_hypotheses = 12;
  double yaw_step_deg = 2.0;    ///< yaw step of the fine search (coarse: coarse_factor x this)
  double map_blur_sigma_px = 1.0;  ///< Gaussian blur of the map grid (tolerates half-cell offsets)
  double peak_separation_m = 5.0;  ///< peaks closer than this (same yaw) are one
  int peaks_per_yaw = 3;        ///< local maxima kept per yaw hypothesis
};

/// Structure grid of the prior map, padded by `pad_m` on every side, blurred.
struct BevGrid {
  cv::Mat1f grid;
  double x0 = 0, y0 = 0, res = 1.0;  ///< metric x-y of the corner of cell (0, 0)
};
struct BevMap {
  BevGrid fine;
  BevGrid coarse;  ///< coarse_factor x coarser (empty when coarse_factor is 1)
  /// Per fine cell: height of the lowest occupied voxel (the ground), NaN where the map has none.
  cv::Mat1f ground;
};

/// Largest map grid make_bev_map builds (cells of resolution_m: 64 M = 8 km x 8 km at 1 m, 256 MB).
constexpr std::int64_t kMaxGridCells = std::int64_t{64} << 20;

/// Builds the map grid once (`points`: the prior map, map frame). `pad_m`: the query radius, so
/// that a sensor near the map's edge still has a full template position. The extent is that of
/// the structure columns (isolated points do not widen it); an extent above kMaxGridCells gives
/// an empty map (fine.grid empty).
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

/// Height of the sweep's LiDAR frame above the map frame's origin at `place`: the median, over
/// the sweep's columns, of the map's ground height at the column minus the sweep's (0 when no
/// column lands on map ground). A place is 2-D; this lifts it to 3-D so that the ICP does not
/// have to find a z offset (a map made from another session's frame, a hill) on its own.
double ground_offset_m(const BevMap& map, const std::vector<Eigen::Vector3d>& sweep, double radius_m,
                       const BevPeak& place, const BevSearchParams& params);

}  // namespace snow::detail
