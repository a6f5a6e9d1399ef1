// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <opencv2/core.hpp>

namespace snow::detail {

/// An all-zero 8-bit mask of `size` whose memory comes from calloc: a fresh large block is mapped
/// from the OS already zeroed, page by page on first touch, so an image-sized object mask costs
/// only the pages its rows really use (cv::Mat's zero-filled constructor writes, and faults in,
/// all of them: ~1 ms per 1600 x 900 mask on the 2-core machine). Otherwise a normal cv::Mat.
cv::Mat1b zeroed_mask(cv::Size size);

/// A deep copy of `mask` that copies only `bounds_px` (which must hold every non-zero pixel;
/// MaskResult::bounds_px) into a zeroed_mask; an empty `bounds_px` copies everything.
cv::Mat1b copy_mask(const cv::Mat1b& mask, const cv::Rect& bounds_px);

}  // namespace snow::detail
