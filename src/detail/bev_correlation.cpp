// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "detail/bev_correlation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <unordered_map>

#include <opencv2/imgproc.hpp>

#include "snow/voxel_map.hpp"

namespace snow::detail {
namespace {

struct Column {
  std::int64_t ix = 0, iy = 0;
  float occupancy = 0;
};

// Occupied 3-D voxels (size res) per x-y column, as occupancy in [0, 1]: a column holding only
// its lowest voxel (ground) scores 0, one with full_height_m of structure above it 1. Columns
// in first-seen order of their voxels (deterministic).
std::vector<Column> structure_columns(const std::vector<Eigen::Vector3d>& points, const BevSearchParams& p) {
  const std::vector<Eigen::Vector3d> voxels = voxel_downsample(points, p.resolution_m);
  std::unordered_map<std::int64_t, std::size_t> index;
  std::vector<Column> cols;
  std::vector<int> counts;
  index.reserve(voxels.size());
  for (const auto& v : voxels) {
    const auto ix = static_cast<std::int64_t>(std::floor(v.x() / p.resolution_m));
    const auto iy = static_cast<std::int64_t>(std::floor(v.y() / p.resolution_m));
    const std::int64_t key = (ix << 32) ^ (iy & 0xFFFFFFFF);
    const auto [it, added] = index.try_emplace(key, cols.size());
    if (added) {
      cols.push_back({ix, iy, 0.F});
      counts.push_back(0);
    }
    ++counts[it->second];
  }
  const double per_voxel = p.resolution_m / p.full_height_m;
  for (std::size_t i = 0; i < cols.size(); ++i) {
    cols[i].occupancy = static_cast<float>(std::clamp((counts[i] - 1) * per_voxel, 0.0, 1.0));
  }
  std::erase_if(cols, [](const Column& c) { return c.occupancy <= 0.F; });
  return cols;
}

}  // namespace

BevMap make_bev_map(const std::vector<Eigen::Vector3d>& points, double pad_m, const BevSearchParams& params) {
  BevMap map;
  map.res = params.resolution_m;
  const std::vector<Column> cols = structure_columns(points, params);
  if (cols.empty()) return map;
  std::int64_t lo_x = cols.front().ix, hi_x = lo_x, lo_y = cols.front().iy, hi_y = lo_y;
  for (const auto& c : cols) {
    lo_x = std::min(lo_x, c.ix);
    hi_x = std::max(hi_x, c.ix);
    lo_y = std::min(lo_y, c.iy);
    hi_y = std::max(hi_y, c.iy);
  }
  const auto pad = static_cast<std::int64_t>(std::ceil(pad_m / map.res)) + 1;
  lo_x -= pad;
  lo_y -= pad;
  const auto cols_px = static_cast<int>(hi_x + pad - lo_x + 1);
  const auto rows_px = static_cast<int>(hi_y + pad - lo_y + 1);
  map.x0 = static_cast<double>(lo_x) * map.res;
  map.y0 = static_cast<double>(lo_y) * map.res;
  map.grid = cv::Mat1f(rows_px, cols_px, 0.F);
  for (const auto& c : cols) map.grid(static_cast<int>(c.iy - lo_y), static_cast<int>(c.ix - lo_x)) = c.occupancy;
  if (params.map_blur_sigma_px > 0) cv::GaussianBlur(map.grid, map.grid, cv::Size(0, 0), params.map_blur_sigma_px);
  return map;
}

std::vector<BevPeak> search_bev(const BevMap& map, const std::vector<Eigen::Vector3d>& sweep,
                                double radius_m, std::size_t max_peaks, const BevSearchParams& params) {
  std::vector<BevPeak> peaks;
  if (map.grid.empty() || max_peaks == 0) return peaks;
  std::vector<Eigen::Vector3d> near;
  near.reserve(sweep.size());
  for (const auto& p : sweep) {
    if (p.head<2>().squaredNorm() <= radius_m * radius_m) near.push_back(p);
  }
  const std::vector<Column> cols = structure_columns(near, params);
  if (cols.empty()) return peaks;
  const double res = params.resolution_m;
  const int c0 = static_cast<int>(std::ceil(radius_m / res)) + 1;
  const int n = 2 * c0 + 1;
  if (map.grid.cols < n || map.grid.rows < n) return peaks;
  const int yaws = std::max(1, static_cast<int>(std::lround(360.0 / params.yaw_step_deg)));
  const double yaw_step = 2.0 * std::numbers::pi / yaws;
  const double sep_px = params.peak_separation_m / res;
  cv::Mat1f templ(n, n);
  cv::Mat1f result;
  for (int k = 0; k < yaws; ++k) {
    const double yaw = k * yaw_step;
    const double cs = std::cos(yaw), sn = std::sin(yaw);
    templ.setTo(0.F);
    double weight = 0;
    for (const auto& c : cols) {
      const double x = (static_cast<double>(c.ix) + 0.5) * res;
      const double y = (static_cast<double>(c.iy) + 0.5) * res;
      const auto u = static_cast<int>(std::lround((cs * x - sn * y) / res)) + c0;
      const auto v = static_cast<int>(std::lround((sn * x + cs * y) / res)) + c0;
      if (u < 0 || v < 0 || u >= n || v >= n) continue;
      templ(v, u) = std::max(templ(v, u), c.occupancy);
    }
    for (int r = 0; r < n; ++r) {
      for (int q = 0; q < n; ++q) weight += templ(r, q);
    }
    if (weight <= 0) continue;
    cv::matchTemplate(map.grid, templ, result, cv::TM_CCORR);
    for (int j = 0; j < params.peaks_per_yaw; ++j) {
      double best = 0;
      cv::Point at;
      cv::minMaxLoc(result, nullptr, &best, nullptr, &at);
      if (best <= 0) break;
      peaks.push_back({map.x0 + (at.x + c0 + 0.5) * res, map.y0 + (at.y + c0 + 0.5) * res, yaw, best / weight});
      cv::circle(result, at, static_cast<int>(std::ceil(sep_px)), cv::Scalar(-1.0), cv::FILLED);
    }
  }
  std::stable_sort(peaks.begin(), peaks.end(), [](const BevPeak& a, const BevPeak& b) { return a.score > b.score; });
  std::vector<BevPeak> out;
  for (const auto& p : peaks) {
    if (out.size() >= max_peaks) break;
    const bool near_better = std::any_of(out.begin(), out.end(), [&](const BevPeak& o) {
      const double d_yaw = std::abs(std::remainder(o.yaw_rad - p.yaw_rad, 2.0 * std::numbers::pi));
      return std::hypot(o.x_m - p.x_m, o.y_m - p.y_m) < params.peak_separation_m && d_yaw <= 3.0 * yaw_step + 1e-9;
    });
    if (!near_better) out.push_back(p);
  }
  return out;
}

}  // namespace snow::detail
