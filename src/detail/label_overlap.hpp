// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// The matching core shared by the label-based evaluations (`evaluate_tracking_labels`,
// `evaluate_boxes`): point sets per ground-truth and estimated instance, their intersections, and
// the point IoU of a pair.

#include <cstddef>
#include <cstdint>
#include <map>
#include <span>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace snow::detail {

/// Size and coordinate sum of one instance's point set.
struct PointSetStats {
  std::size_t count = 0;
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  [[nodiscard]] Eigen::Vector3d centroid() const { return sum / static_cast<double>(count); }
};

/// Point sets of one frame, keyed by instance id (the high 16 bits of a SemanticKITTI label;
/// instance 0 = no object / stuff is never a set).
struct LabelOverlap {
  std::map<std::uint32_t, PointSetStats> gt;                           ///< ground-truth instances
  std::map<std::uint32_t, PointSetStats> est;                          ///< estimated instances
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::size_t> inter;  ///< (gt, est) -> shared points
  std::map<std::uint32_t, std::size_t> est_on_stuff;                   ///< est -> points on GT instance 0

  /// Points shared by `g` and `e` (0 when either is unknown).
  [[nodiscard]] std::size_t shared(std::uint32_t g, std::uint32_t e) const;
  /// |g ∩ e| / |g ∪ e| over the counted points; 0 when they share none.
  [[nodiscard]] double iou(std::uint32_t g, std::uint32_t e) const;
};

/// Counts the point sets of one frame. `gt`, `est` are SemanticKITTI labels per point (instance id
/// in the high 16 bits); `xyz` the points (may be empty: then the sums stay zero); `evaluated`
/// flags the counted points (empty = all). Sizes must agree (caller's duty, asserted).
LabelOverlap label_overlap(std::span<const std::uint32_t> gt, std::span<const std::uint32_t> est,
                           std::span<const Eigen::Vector3f> xyz, const std::vector<bool>& evaluated);

/// One-to-one matching of ground-truth to estimated instances of `overlap`: a pair is admissible
/// when its IoU exceeds `min_iou` (≥ 0.5 makes admissible pairs unique per row and column); among
/// admissible pairs the total 1 − IoU is minimised (`min_cost_assignment`). Returns (gt, est) pairs
/// in ascending gt order.
std::vector<std::pair<std::uint32_t, std::uint32_t>> match_by_iou(const LabelOverlap& overlap,
                                                                  std::span<const std::uint32_t> gt_ids,
                                                                  std::span<const std::uint32_t> est_ids,
                                                                  double min_iou);

}  // namespace snow::detail
