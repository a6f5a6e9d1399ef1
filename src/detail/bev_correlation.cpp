// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "detail/bev_correlation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <unordered_map>

#include <opencv2/imgproc.hpp>

#include "snow/voxel_map.hpp"

namespace snow::detail {
namespace {

struct Column {
  std::int64_t ix = 0, iy = 0;
  float occupancy = 0;
  float ground_z = 0;  // centre height of the column's lowest voxel
};

// Occupied 3-D voxels (size res) per x-y column, as occupancy in [0, 1]: a column holding only
// its lowest voxel (ground) scores 0, one with full_height_m of structure above it 1; and the
// height of that lowest voxel. Every occupied column (also ground-only ones), in first-seen order
// of their voxels (deterministic).
std::vector<Column> all_columns(const std::vector<Eigen::Vector3d>& points, const BevSearchParams& p) {
  const std::vector<Eigen::Vector3d> voxels = voxel_downsample(points, p.resolution_m);
  std::unordered_map<std::int64_t, std::size_t> index;
  std::vector<Column> cols;
  std::vector<int> counts;
  index.reserve(voxels.size());
  for (const auto& v : voxels) {
    // voxel_downsample keeps finite points only; beyond 1e9 cells the column index would not fit
    // the key (and the grid could not be built anyway).
    if ((v.cwiseAbs().array() > 1e9 * p.resolution_m).any()) continue;
    const auto ix = static_cast<std::int64_t>(std::floor(v.x() / p.resolution_m));
    const auto iy = static_cast<std::int64_t>(std::floor(v.y() / p.resolution_m));
    const std::int64_t key = (ix << 32) ^ (iy & 0xFFFFFFFF);
    const auto [it, added] = index.try_emplace(key, cols.size());
    const auto z = static_cast<float>((std::floor(v.z() / p.resolution_m) + 0.5) * p.resolution_m);
    if (added) {
      cols.push_back({ix, iy, 0.F, z});
      counts.push_back(0);
    }
    cols[it->second].ground_z = std::min(cols[it->second].ground_z, z);
    ++counts[it->second];
  }
  const double per_voxel = p.resolution_m / p.full_height_m;
  for (std::size_t i = 0; i < cols.size(); ++i) {
    cols[i].occupancy = static_cast<float>(std::clamp((counts[i] - 1) * per_voxel, 0.0, 1.0));
  }
  return cols;
}

// The columns with structure (occupancy > 0).
std::vector<Column> structure_columns(std::vector<Column> cols) {
  std::erase_if(cols, [](const Column& c) { return c.occupancy <= 0.F; });
  return cols;
}

}  // namespace

BevMap make_bev_map(const std::vector<Eigen::Vector3d>& points, double pad_m, const BevSearchParams& params) {
  BevMap map;
  BevGrid& fine = map.fine;
  fine.res = params.resolution_m;
  const std::vector<Column> every = all_columns(points, params);
  const std::vector<Column> cols = structure_columns(every);
  if (cols.empty()) return map;
  std::int64_t lo_x = cols.front().ix, hi_x = lo_x, lo_y = cols.front().iy, hi_y = lo_y;
  for (const auto& c : cols) {
    lo_x = std::min(lo_x, c.ix);
    hi_x = std::max(hi_x, c.ix);
    lo_y = std::min(lo_y, c.iy);
    hi_y = std::max(hi_y, c.iy);
  }
  const int f = std::max(1, params.coarse_factor);
  const auto pad = static_cast<std::int64_t>(std::ceil(pad_m / fine.res)) + 1 + f;
  lo_x -= pad;
  lo_y -= pad;
  // Whole coarse cells.
  const auto span = [f](std::int64_t n) { return static_cast<int>((n + f - 1) / f * f); };
  const std::int64_t width = hi_x + pad - lo_x + 1;
  const std::int64_t height = hi_y + pad - lo_y + 1;
  if (width * height > kMaxGridCells) return map;  // too large: no grid (the search finds nothing)
  const int cols_px = span(width);
  const int rows_px = span(height);
  fine.x0 = static_cast<double>(lo_x) * fine.res;
  fine.y0 = static_cast<double>(lo_y) * fine.res;
  fine.grid = cv::Mat1f(rows_px, cols_px, 0.F);
  for (const auto& c : cols) fine.grid(static_cast<int>(c.iy - lo_y), static_cast<int>(c.ix - lo_x)) = c.occupancy;
  map.ground = cv::Mat1f(rows_px, cols_px, std::numeric_limits<float>::quiet_NaN());
  for (const auto& c : every) {
    const std::int64_t r = c.iy - lo_y, q = c.ix - lo_x;
    if (r >= 0 && q >= 0 && r < rows_px && q < cols_px) map.ground(static_cast<int>(r), static_cast<int>(q)) = c.ground_z;
  }
  if (f > 1) {
    BevGrid& coarse = map.coarse;
    coarse.res = f * fine.res;
    coarse.x0 = fine.x0;
    coarse.y0 = fine.y0;
    coarse.grid = cv::Mat1f(rows_px / f, cols_px / f, 0.F);
    for (int r = 0; r < rows_px; ++r) {
      for (int q = 0; q < cols_px; ++q) coarse.grid(r / f, q / f) = std::max(coarse.grid(r / f, q / f), fine.grid(r, q));
    }
    if (params.map_blur_sigma_px > 0) cv::GaussianBlur(coarse.grid, coarse.grid, cv::Size(0, 0), params.map_blur_sigma_px);
  }
  if (params.map_blur_sigma_px > 0) cv::GaussianBlur(fine.grid, fine.grid, cv::Size(0, 0), params.map_blur_sigma_px);
  return map;
}

namespace {

// The sweep's columns rotated by `yaw` and binned at `res` around the sensor (cell c0, c0),
// the largest occupancy per cell; returns the template's total weight.
double rasterise(const std::vector<Column>& cols, double column_res, double yaw, double res, int c0, cv::Mat1f& templ) {
  const int n = 2 * c0 + 1;
  templ.create(n, n);
  templ.setTo(0.F);
  const double cs = std::cos(yaw), sn = std::sin(yaw);
  for (const auto& c : cols) {
    const double x = (static_cast<double>(c.ix) + 0.5) * column_res;
    const double y = (static_cast<double>(c.iy) + 0.5) * column_res;
    const auto u = static_cast<int>(std::lround((cs * x - sn * y) / res)) + c0;
    const auto v = static_cast<int>(std::lround((sn * x + cs * y) / res)) + c0;
    if (u < 0 || v < 0 || u >= n || v >= n) continue;
    templ(v, u) = std::max(templ(v, u), c.occupancy);
  }
  return cv::sum(templ)[0];
}

// Best-first with non-maximum suppression: peaks within `sep_m` and `max_dyaw` of a better
// one are dropped.
std::vector<BevPeak> best_distinct(std::vector<BevPeak> peaks, std::size_t keep, double sep_m, double max_dyaw) {
  std::stable_sort(peaks.begin(), peaks.end(), [](const BevPeak& a, const BevPeak& b) { return a.score > b.score; });
  std::vector<BevPeak> out;
  for (const auto& p : peaks) {
    if (out.size() >= keep) break;
    const bool near_better = std::any_of(out.begin(), out.end(), [&](const BevPeak& o) {
      const double d_yaw = std::abs(std::remainder(o.yaw_rad - p.yaw_rad, 2.0 * std::numbers::pi));
      return std::hypot(o.x_m - p.x_m, o.y_m - p.y_m) < sep_m && d_yaw <= max_dyaw + 1e-9;
    });
    if (!near_better) out.push_back(p);
  }
  return out;
}

// The full yaw sweep over the whole grid: the best `per_yaw` positions per yaw.
std::vector<BevPeak> sweep_yaws(const BevGrid& g, const std::vector<Column>& cols, double column_res,
                                double radius_m, double yaw_step_deg, double sep_m, int per_yaw) {
  std::vector<BevPeak> peaks;
  const int c0 = static_cast<int>(std::ceil(radius_m / g.res)) + 1;
  const int n = 2 * c0 + 1;
  if (g.grid.cols < n || g.grid.rows < n) return peaks;
  const int yaws = std::max(1, static_cast<int>(std::lround(360.0 / yaw_step_deg)));
  cv::Mat1f templ, result;
  for (int k = 0; k < yaws; ++k) {
    const double yaw = 2.0 * std::numbers::pi * k / yaws;
    const double weight = rasterise(cols, column_res, yaw, g.res, c0, templ);
    if (weight <= 0) continue;
    cv::matchTemplate(g.grid, templ, result, cv::TM_CCORR);
    for (int j = 0; j < per_yaw; ++j) {
      double best = 0;
      cv::Point at;
      cv::minMaxLoc(result, nullptr, &best, nullptr, &at);
      if (best <= 0) break;
      peaks.push_back({g.x0 + (at.x + c0 + 0.5) * g.res, g.y0 + (at.y + c0 + 0.5) * g.res, yaw, best / weight});
      cv::circle(result, at, static_cast<int>(std::ceil(sep_m / g.res)), cv::Scalar(-1.0), cv::FILLED);
    }
  }
  return peaks;
}

// Refines a coarse hypothesis on the fine grid: yaws within +-yaw_span at yaw_step around it,
// positions within +-window cells.
BevPeak refine(const BevGrid& g, const std::vector<Column>& cols, double radius_m, const BevPeak& h,
               double yaw_span, double yaw_step, int window) {
  BevPeak best = h;
  best.score = -1;
  const int c0 = static_cast<int>(std::ceil(radius_m / g.res)) + 1;
  const int n = 2 * c0 + 1;
  // Top-left template cell of the hypothesis (sensor at cell u + c0).
  const auto u0 = static_cast<int>(std::lround((h.x_m - g.x0) / g.res - 0.5)) - c0;
  const auto v0 = static_cast<int>(std::lround((h.y_m - g.y0) / g.res - 0.5)) - c0;
  const int cx = std::max(0, u0 - window), cy = std::max(0, v0 - window);
  const int cw = std::min(g.grid.cols, u0 + window + n) - cx;
  const int ch = std::min(g.grid.rows, v0 + window + n) - cy;
  if (cw < n || ch < n) return best;
  const cv::Mat1f crop = g.grid(cv::Rect(cx, cy, cw, ch));
  const int steps = static_cast<int>(std::lround(yaw_span / yaw_step));
  cv::Mat1f templ, result;
  for (int k = -steps; k <= steps; ++k) {
    const double yaw = h.yaw_rad + k * yaw_step;
    const double weight = rasterise(cols, g.res, yaw, g.res, c0, templ);
    if (weight <= 0) continue;
    cv::matchTemplate(crop, templ, result, cv::TM_CCORR);
    double score = 0;
    cv::Point at;
    cv::minMaxLoc(result, nullptr, &score, nullptr, &at);
    if (score / weight > best.score) {
      best.score = score / weight;
      best.yaw_rad = std::remainder(yaw, 2.0 * std::numbers::pi);
      if (best.yaw_rad < 0) best.yaw_rad += 2.0 * std::numbers::pi;
      best.x_m = g.x0 + (cx + at.x + c0 + 0.5) * g.res;
      best.y_m = g.y0 + (cy + at.y + c0 + 0.5) * g.res;
    }
  }
  return best;
}

}  // namespace

std::vector<BevPeak> search_bev(const BevMap& map, const std::vector<Eigen::Vector3d>& sweep,
                                double radius_m, std::size_t max_peaks, const BevSearchParams& params) {
  if (map.fine.grid.empty() || max_peaks == 0) return {};
  std::vector<Eigen::Vector3d> near;
  near.reserve(sweep.size());
  for (const auto& p : sweep) {
    if (p.head<2>().squaredNorm() <= radius_m * radius_m) near.push_back(p);
  }
  const std::vector<Column> cols = structure_columns(all_columns(near, params));
  if (cols.empty()) return {};
  const double res = params.resolution_m;
  const double yaw_step = params.yaw_step_deg * std::numbers::pi / 180.0;
  const int f = std::max(1, params.coarse_factor);
  if (f == 1 || map.coarse.grid.empty()) {
    return best_distinct(sweep_yaws(map.fine, cols, res, radius_m, params.yaw_step_deg, params.peak_separation_m,
                                    params.peaks_per_yaw),
                         max_peaks, params.peak_separation_m, 3.0 * yaw_step);
  }
  const std::vector<BevPeak> coarse =
      best_distinct(sweep_yaws(map.coarse, cols, res, radius_m, f * params.yaw_step_deg, params.peak_separation_m,
                               params.peaks_per_yaw),
                    static_cast<std::size_t>(std::max(1, params.coarse_hypotheses)), params.peak_separation_m,
                    3.0 * f * yaw_step);
  std::vector<BevPeak> refined;
  for (const auto& h : coarse) {
    const BevPeak r = refine(map.fine, cols, radius_m, h, f * yaw_step, yaw_step, f + 1);
    if (r.score > 0) refined.push_back(r);
  }
  return best_distinct(std::move(refined), max_peaks, params.peak_separation_m, 3.0 * yaw_step);
}

double ground_offset_m(const BevMap& map, const std::vector<Eigen::Vector3d>& sweep, double radius_m,
                       const BevPeak& place, const BevSearchParams& params) {
  if (map.ground.empty()) return 0.0;
  std::vector<Eigen::Vector3d> near;
  near.reserve(sweep.size());
  for (const auto& p : sweep) {
    if (p.head<2>().squaredNorm() <= radius_m * radius_m) near.push_back(p);
  }
  const double res = params.resolution_m;
  const double cs = std::cos(place.yaw_rad), sn = std::sin(place.yaw_rad);
  std::vector<double> diffs;
  for (const auto& c : all_columns(near, params)) {
    const double x = (static_cast<double>(c.ix) + 0.5) * res;
    const double y = (static_cast<double>(c.iy) + 0.5) * res;
    const auto q = static_cast<int>(std::floor((place.x_m + cs * x - sn * y - map.fine.x0) / map.fine.res));
    const auto r = static_cast<int>(std::floor((place.y_m + sn * x + cs * y - map.fine.y0) / map.fine.res));
    if (q < 0 || r < 0 || q >= map.ground.cols || r >= map.ground.rows) continue;
    const float g = map.ground(r, q);
    if (std::isnan(g)) continue;
    diffs.push_back(static_cast<double>(g) - static_cast<double>(c.ground_z));
  }
  if (diffs.empty()) return 0.0;
  const auto mid = diffs.begin() + static_cast<std::ptrdiff_t>(diffs.size() / 2);
  std::nth_element(diffs.begin(), mid, diffs.end());
  return *mid;
}

}  // namespace snow::detail
