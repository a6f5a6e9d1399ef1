// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// The striped GrabCut scene of tests/test_grabcut.cpp and benchmarks/bench_segmentation.cpp: a
// two-colour striped object on a two-colour striped background, and the labels the default
// segmenter gives such a region (definite core, probable band around a support shifted 3 px
// from the true outline, definite background beyond).
#pragma once

#include <cstdint>
#include <functional>

#include <opencv2/imgproc.hpp>

namespace snow::test {

/// Paints the object `truth` (non-zero pixels) and its background in stripes of 4 x 6 px, each
/// channel plus `noise()`.
inline cv::Mat3b paint_striped_scene(const cv::Mat1b& truth, const std::function<double()>& noise) {
  cv::Mat3b image(truth.size());
  for (int y = 0; y < truth.rows; ++y) {
    for (int x = 0; x < truth.cols; ++x) {
      const bool stripe = ((x / 4) + (y / 6)) % 2 == 0;
      const cv::Vec3d base = truth(y, x) != 0 ? (stripe ? cv::Vec3d(40, 60, 200) : cv::Vec3d(30, 150, 220))
                                              : (stripe ? cv::Vec3d(120, 130, 90) : cv::Vec3d(90, 100, 140));
      for (int c = 0; c < 3; ++c) image(y, x)[c] = cv::saturate_cast<std::uint8_t>(base[c] + noise());
    }
  }
  return image;
}

/// GrabCut labels around `truth` shifted by (3, -2) px: GC_FGD inside the support eroded by a
/// `core_kernel_px` ellipse, GC_PR_FGD on the support, GC_PR_BGD within a 13 px dilation,
/// GC_BGD beyond.
inline cv::Mat1b shifted_support_labels(const cv::Mat1b& truth, int core_kernel_px) {
  cv::Mat1b support;
  const cv::Mat1d shift = (cv::Mat1d(2, 3) << 1, 0, 3, 0, 1, -2);
  cv::warpAffine(truth, support, shift, truth.size(), cv::INTER_NEAREST);
  cv::Mat1b core;
  cv::Mat1b allowed;
  cv::erode(support, core, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(core_kernel_px, core_kernel_px)));
  cv::dilate(support, allowed, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(13, 13)));
  cv::Mat1b labels(truth.size(), static_cast<std::uint8_t>(cv::GC_BGD));
  labels.setTo(cv::GC_PR_BGD, allowed);
  labels.setTo(cv::GC_PR_FGD, support);
  labels.setTo(cv::GC_FGD, core);
  return labels;
}

}  // namespace snow::test
