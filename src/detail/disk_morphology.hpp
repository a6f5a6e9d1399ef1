// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// Exact binary morphology with a Euclidean disk (pixel centres at distance <= r) in O(pixels)
// whatever the radius, without a distance transform: per column the vertical distance to the
// nearest feature pixel (capped at r + 1), then per row the union of the intervals
// |x - x'| <= floor(sqrt(r² - g(x')²)) each column x' covers, in one sweep each way. Integer
// arithmetic throughout, so the result equals thresholding the exact Euclidean distance transform
// (cv::distanceTransform, DIST_L2, DIST_MASK_PRECISE) at r (tests/test_default_segmenter.cpp).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

namespace snow::detail {

/// 255 where some feature pixel lies within Euclidean distance `r_px` (>= 0), else 0. Feature
/// pixels are the non-zero pixels of `mask` (`features_set` true) or its zero pixels (false);
/// with `outside_is_feature`, every pixel beyond the frame is a feature too.
inline cv::Mat1b disk_cover(const cv::Mat1b& mask, int r_px, bool features_set, bool outside_is_feature) {
  const int w = mask.cols;
  const int h = mask.rows;
  cv::Mat1b out(mask.size(), std::uint8_t{0});
  if (w == 0 || h == 0) return out;
  const int cap = std::max(r_px, 0) + 1;  // vertical distances beyond r cover nothing
  // half_width[g]: how far a feature at vertical distance g reaches along the row; -1 for g > r.
  std::vector<int> half_width(static_cast<std::size_t>(cap) + 1, -1);
  for (int g = 0; g < cap; ++g) {
    const long long rest = static_cast<long long>(r_px) * r_px - static_cast<long long>(g) * g;
    auto k = static_cast<long long>(std::sqrt(static_cast<double>(rest)));
    while (k * k > rest) --k;
    while ((k + 1) * (k + 1) <= rest) ++k;
    half_width[static_cast<std::size_t>(g)] = static_cast<int>(k);
  }
  // Column pass, row by row (cache friendly, vectorised): g = min(distance to the nearest
  // feature above, below), capped. 16 bits: radii are at most a few hundred pixels.
  std::vector<std::int16_t> g(static_cast<std::size_t>(w) * static_cast<std::size_t>(h));
  const auto cap16 = static_cast<std::int16_t>(cap);
  const auto edge = static_cast<std::int16_t>(outside_is_feature ? 1 : cap);  // row 0 / h-1 to the outside
  for (int y = 0; y < h; ++y) {
    const std::uint8_t* m = mask.ptr<std::uint8_t>(y);
    std::int16_t* gy = g.data() + static_cast<std::ptrdiff_t>(y) * w;
    if (y == 0) {
      for (int x = 0; x < w; ++x) gy[x] = (m[x] != 0) == features_set ? std::int16_t{0} : edge;
      continue;
    }
    const std::int16_t* above = gy - w;
    for (int x = 0; x < w; ++x) {
      const auto from_above = static_cast<std::int16_t>(std::min<int>(above[x] + 1, cap16));
      gy[x] = (m[x] != 0) == features_set ? std::int16_t{0} : from_above;
    }
  }
  {
    std::int16_t* last = g.data() + static_cast<std::ptrdiff_t>(h - 1) * w;
    for (int x = 0; x < w; ++x) last[x] = std::min(last[x], edge);
  }
  for (int y = h - 2; y >= 0; --y) {
    std::int16_t* gy = g.data() + static_cast<std::ptrdiff_t>(y) * w;
    const std::int16_t* below = gy + w;
    for (int x = 0; x < w; ++x) {
      gy[x] = static_cast<std::int16_t>(std::min<int>(gy[x], std::min<int>(below[x] + 1, cap16)));
    }
  }
  // Row pass: x is covered when some column x' with half width hw has |x - x'| <= hw. Outside
  // features: the column just beyond each side (g = 0 on every row) reaches r pixels in.
  constexpr int kNone = -(1 << 29);
  std::vector<int> hw(static_cast<std::size_t>(w));
  for (int y = 0; y < h; ++y) {
    const std::int16_t* gy = g.data() + static_cast<std::ptrdiff_t>(y) * w;
    for (int x = 0; x < w; ++x) hw[static_cast<std::size_t>(x)] = half_width[static_cast<std::size_t>(gy[x])];
    std::uint8_t* o = out.ptr<std::uint8_t>(y);
    int reach_right = outside_is_feature ? -1 + r_px : kNone;
    for (int x = 0; x < w; ++x) {
      const int k = hw[static_cast<std::size_t>(x)];
      if (k >= 0) reach_right = std::max(reach_right, x + k);
      o[x] = reach_right >= x ? 255 : 0;
    }
    int reach_left = outside_is_feature ? w - r_px : -kNone;
    for (int x = w - 1; x >= 0; --x) {
      const int k = hw[static_cast<std::size_t>(x)];
      if (k >= 0) reach_left = std::min(reach_left, x - k);
      if (reach_left <= x) o[x] = 255;
    }
  }
  return out;
}

/// Dilation of the non-zero pixels of `mask` by a Euclidean disk of radius `r_px` (255/0);
/// nothing beyond the frame is set.
inline cv::Mat1b dilate_disk(const cv::Mat1b& mask, int r_px) { return disk_cover(mask, r_px, true, false); }

/// Erosion of the non-zero pixels of `mask` by a Euclidean disk of radius `r_px` (255/0): a pixel
/// stays when no zero pixel, and no pixel beyond the frame, lies within `r_px`.
inline cv::Mat1b erode_disk(const cv::Mat1b& mask, int r_px) {
  cv::Mat1b covered = disk_cover(mask, r_px, false, true);
  cv::Mat1b out;
  cv::bitwise_not(covered, out);
  return out;
}

}  // namespace snow::detail
