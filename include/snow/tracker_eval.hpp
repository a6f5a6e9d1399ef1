// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// Multi-object tracking metrics against ground truth: CLEAR-MOT counts (misses, false positives,
// ID switches, fragmentations, MOTA) and the identity metrics IDF1 / IDP / IDR
// (Ristani et al. 2016), with matching by 3D centroid distance (`evaluate_tracking`) or by the
// IoU of per-point instance labels (`evaluate_tracking_labels`).

#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace snow {

/// One labelled position (a ground-truth object or a tracker hypothesis) in one frame.
struct TrackedPoint {
  std::uint32_t id = 0;                              ///< trajectory id (GT id or tracker id)
  Eigen::Vector3d p_world = Eigen::Vector3d::Zero(); ///< centroid, world frame, metres
};

/// Ground truth and hypotheses of one frame.
struct TrackingFrame {
  std::vector<TrackedPoint> gt;   ///< objects that should be tracked in this frame
  std::vector<TrackedPoint> hyp;  ///< tracker output in this frame
};

/// Metrics over a sequence.
struct TrackingMetrics {
  std::size_t gt_detections = 0;   ///< Σ GT objects over frames
  std::size_t hyp_detections = 0;  ///< Σ hypotheses over frames
  std::size_t matches = 0;         ///< CLEAR-MOT true positives
  std::size_t misses = 0;          ///< GT objects without a hypothesis (FN)
  std::size_t false_positives = 0; ///< hypotheses without a GT object (FP)
  std::size_t id_switches = 0;     ///< a GT object matched to a different id than before
  std::size_t fragmentations = 0;  ///< a GT trajectory resumed after being untracked
  std::size_t gt_trajectories = 0;
  std::size_t hyp_trajectories = 0;
  double mota = 0;                 ///< 1 − (FN + FP + IDSW) / gt_detections
  double motp_m = 0;               ///< mean distance of the matches
  double idf1 = 0;                 ///< 2·IDTP / (gt_detections + hyp_detections)
  double idp = 0;                  ///< IDTP / hyp_detections
  double idr = 0;                  ///< IDTP / gt_detections
  /// One line: "IDF1 0.97 IDP ... IDSW 1 FRAG 2 MOTA ...".
  [[nodiscard]] std::string brief_report() const;
};

/// Evaluates tracker output against ground truth. A hypothesis matches a GT object in a frame
/// when their distance is ≤ `match_radius_m`. CLEAR-MOT: per frame, correspondences of the
/// previous frame that are still within the radius are kept, the rest are assigned by minimum
/// total distance (Hungarian). IDF1: one global min-cost bipartite matching of GT trajectories to
/// hypothesis trajectories maximising the number of frames in which they match.
TrackingMetrics evaluate_tracking(std::span<const TrackingFrame> frames, double match_radius_m = 2.0);

/// One frame of per-point instance labels (SemanticKITTI layout: instance id in the high 16 bits,
/// 0 = no object / stuff) for `evaluate_tracking_labels`.
struct LabelTrackingFrame {
  std::vector<std::uint32_t> gt;       ///< ground-truth label per point
  std::vector<std::uint32_t> est;      ///< estimated label per point (e.g. `snow_run`'s labels/), same order
  std::vector<Eigen::Vector3f> xyz;    ///< the points, for MOTP (any one frame per scan, metres)
  std::vector<bool> evaluated;         ///< per point: counted at all (e.g. seen by a camera); empty = all
};

/// Configuration of `evaluate_tracking_labels`.
struct LabelTrackingConfig {
  double min_iou = 0.5;            ///< a GT instance and a hypothesis match when their point IoU exceeds this; [0.5, 1)
  std::size_t min_gt_points = 50;  ///< GT instances with fewer evaluated points in a frame are not counted there
};

/// Result of `evaluate_tracking_labels`.
struct LabelTrackingMetrics {
  TrackingMetrics mot;                 ///< CLEAR-MOT + IDF1; `motp_m` = mean centroid distance of matches
  double mean_iou = 0;                 ///< mean point IoU of the matches
  std::size_t ignored_hypotheses = 0;  ///< don't-care hypotheses (mostly on stuff or on uncounted instances)
};

/// Evaluates per-point instance labels against ground-truth labels, frame by frame: a hypothesis
/// (estimated instance) matches a GT instance when their point sets' IoU exceeds `min_iou` (> 0.5
/// makes matches unique), then the same CLEAR-MOT / IDF1 bookkeeping as `evaluate_tracking`.
/// Only evaluated points count. A hypothesis that can match no counted GT instance and has most
/// of its points on stuff (GT instance 0) or on uncounted instances is a don't-care: neither a
/// false positive nor a detection. Throws `Error` when a frame's arrays differ in length and
/// `ConfigError` for a `min_iou` outside [0.5, 1).
LabelTrackingMetrics evaluate_tracking_labels(std::span<const LabelTrackingFrame> frames,
                                              const LabelTrackingConfig& config = {});

}  // namespace snow
