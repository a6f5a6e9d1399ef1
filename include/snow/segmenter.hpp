// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

namespace snow {

/// Prompt for one object in one image. All coordinates are pixels of that image.
struct ObjectPrompt {
  std::vector<Eigen::Vector2f> points_px;  ///< prompt points (SNOW: m = 4 sampled cluster points)
  std::vector<int> labels;                 ///< one per point: 1 foreground, 0 background
  std::optional<Eigen::AlignedBox2f> box_px;  ///< optional box prompt
  /// Optional projected LiDAR support of the object (all its projected points) with their
  /// camera depths; used by geometry-aware backends, ignored by SAM2.
  std::vector<Eigen::Vector2f> support_px;
  std::vector<float> support_depth_m;
  /// Optional low-resolution mask logits from an earlier call (SAM2: 256x256 `mask_input`) for
  /// refinement; empty when none.
  cv::Mat1f mask_logits;
  /// Optional focal length of the camera, pixels (0 = unknown); lets geometry-aware backends turn
  /// metric sizes at `support_depth_m` into pixels. Ignored by SAM2.
  float focal_px = 0.F;
};

/// Segmentation of one object.
struct MaskResult {
  cv::Mat1b mask;            ///< image-sized, 255 inside, 0 outside
  float score = 0.F;         ///< backend's confidence (SAM2: predicted IoU), 0..1
  cv::Mat1f low_res_logits;  ///< backend's low-res logits, reusable as `mask_logits`; may be empty
  std::vector<float> embedding;  ///< optional appearance embedding; may be empty
  /// A rectangle that holds every non-zero pixel of `mask` (it may be larger); empty when unknown,
  /// which means the whole mask. Later stages (association, STEP) then read only this part of
  /// an image-sized mask. Backends may leave it empty.
  cv::Rect bounds_px{};
};

/// The segmentation plug point (SNOW stage 3). Implementations do image-level work (e.g. an
/// encoder) once per call and share it among all prompts of that image.
/// Not thread-safe: use one instance per thread.
class Segmenter {
 public:
  virtual ~Segmenter() = default;
  /// Backend name as used in configs ("default", "sam2", ...).
  [[nodiscard]] virtual std::string_view name() const = 0;
  /// One result per prompt, in prompt order, masks the size of `bgr`.
  virtual std::vector<MaskResult> segment(const cv::Mat3b& bgr,
                                          std::span<const ObjectPrompt> prompts) = 0;
};

}  // namespace snow
