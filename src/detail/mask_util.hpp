// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <algorithm>
#include <cassert>
#include <cstdint>
#include <cstring>

#include <opencv2/core.hpp>

namespace snow::detail {

/// Bounding box of the non-zero pixels of a binary mask (empty rect for an empty mask). Rows are
/// tested eight bytes at a time, which makes it several times faster than cv::boundingRect on
/// image-sized object masks that are mostly zero.
inline cv::Rect nonzero_bounding_rect(const cv::Mat1b& mask) {
  int y0 = -1;
  int y1 = -1;
  int x0 = mask.cols;
  int x1 = -1;
  for (int y = 0; y < mask.rows; ++y) {
    const unsigned char* row = mask.ptr<unsigned char>(y);
    int x = 0;
    std::uint64_t any = 0;
    for (; x + 8 <= mask.cols; x += 8) {
      std::uint64_t word = 0;
      std::memcpy(&word, row + x, sizeof word);
      any |= word;
    }
    for (; x < mask.cols; ++x) any |= row[x];
    if (any == 0) continue;
    if (y0 < 0) y0 = y;
    y1 = y;
    int first = 0;
    while (row[first] == 0) ++first;
    int last = mask.cols - 1;
    while (row[last] == 0) --last;
    x0 = std::min(x0, first);
    x1 = std::max(x1, last);
  }
  if (y0 < 0) return {};
  return {x0, y0, x1 - x0 + 1, y1 - y0 + 1};
}

/// The same box, read only inside `bounds` (clipped to the mask), which must hold every non-zero
/// pixel (MaskResult::bounds_px); an empty `bounds` means the whole mask.
inline cv::Rect nonzero_bounding_rect(const cv::Mat1b& mask, const cv::Rect& bounds) {
  if (bounds.empty()) return nonzero_bounding_rect(mask);
  const cv::Rect inside = bounds & cv::Rect(0, 0, mask.cols, mask.rows);
  if (inside.empty()) return {};
  const cv::Rect box = nonzero_bounding_rect(mask(inside));
  // Debug builds check the caller's promise (a full scan, which Release builds skip).
  assert(box.empty() ? nonzero_bounding_rect(mask).empty()
                     : nonzero_bounding_rect(mask) == box + inside.tl());
  return box.empty() ? cv::Rect() : box + inside.tl();
}

}  // namespace snow::detail
