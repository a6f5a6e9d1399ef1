// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// The pipeline's objects (per-point instance labels, as `snow_run` writes them) against human 3D
// box annotations (nuScenes-style oriented boxes): points are assigned to boxes, objects are
// matched to boxes by point IoU, and the result is recall per class, per-box IoU and the
// composition of the objects that match no box (fragments of annotated things vs things nobody
// annotated: buildings, vegetation and poles are objects of a scene graph too). The matching core
// is the one of `evaluate_tracking_labels`. See docs/cli.md (`snow_eval boxes`).

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace snow {

/// An oriented 3D box: a heading about +z, otherwise axis-aligned.
struct OrientedBox {
  Eigen::Vector3d center_m = Eigen::Vector3d::Zero();  ///< geometric centre (also in z), cloud frame
  Eigen::Vector3d size_m = Eigen::Vector3d::Zero();    ///< length (along the heading), width, height
  double yaw_rad = 0;                                  ///< heading: angle of the length axis about +z from +x
  /// True when `p_m` (same frame as `center_m`) lies inside or on the box.
  [[nodiscard]] bool contains(const Eigen::Vector3d& p_m) const;
};

/// One human box annotation.
struct AnnotatedBox {
  OrientedBox box;
  int class_id = -1;        ///< dataset class id (nuScenes info: `bbox_label_3d`), -1 = none of the classes
  std::string class_name;   ///< its name ("car"; "other" for -1)
  /// False: never counted for recall (e.g. an invalid annotation or a class outside the list). The
  /// box still claims its points, so an object on it is neither a match nor unannotated.
  bool care = true;
  std::size_t annotated_points = 0;  ///< the annotation's own LiDAR point count (`num_lidar_pts`), informative
};

/// How many cameras hold a view (a mask) of one object in the frame, e.g. from the 4DSG.
struct ObjectCameraCount {
  std::uint32_t object_id = 0;
  std::size_t cameras = 0;
};

/// One frame: the cloud, the pipeline's labels of its points and the frame's annotations.
struct BoxEvalFrame {
  std::size_t frame = 0;                ///< frame index, reported back in `BoxScore::frame`
  std::vector<Eigen::Vector3f> xyz;     ///< the points, in the boxes' frame, metres
  std::vector<std::uint32_t> labels;    ///< per point: object id << 16 (SemanticKITTI layout), 0 = no object
  /// Per point: bit c set when camera c sees it; only points with a bit set are counted. Empty:
  /// every point counts and camera statistics are not computed.
  std::vector<std::uint32_t> camera_mask;
  std::vector<AnnotatedBox> boxes;      ///< at most 65535
  /// Views per object (e.g. from 4dsg.json); empty: the cross-camera object figures are unknown.
  std::vector<ObjectCameraCount> object_cameras;
};

/// Configuration of `evaluate_boxes`.
struct BoxEvalConfig {
  double min_iou = 0.5;         ///< an object matches a box when their point IoU exceeds this; [0.5, 1)
  /// A box counts for recall only when `care` and at least this many (and at least one) of its
  /// points are counted (seen by a camera); others are don't-care.
  std::size_t min_points = 20;
};

/// The score of one box.
struct BoxScore {
  std::size_t frame = 0;
  std::size_t index = 0;            ///< index into `BoxEvalFrame::boxes`
  int class_id = -1;
  std::string class_name;
  bool care = false;                ///< counted for recall (annotation's `care` and `min_points`)
  std::size_t points = 0;           ///< scan points inside the box
  std::size_t counted_points = 0;   ///< of those, counted (seen by a camera)
  std::size_t annotated_points = 0; ///< `AnnotatedBox::annotated_points`
  std::size_t cameras = 0;          ///< cameras that see at least one of its points (0 without camera masks)
  std::size_t objects = 0;          ///< objects holding at least one of its counted points
  std::uint32_t best_object = 0;    ///< object with the highest point IoU (0: none overlaps)
  double best_iou = 0;              ///< that IoU
  /// Boxes in which `best_object` has counted points (≥ 2: it merged this box with others).
  std::size_t best_object_boxes = 0;
  bool matched = false;             ///< `best_object` matched it (IoU > min_iou)
};

/// Recall of one class over its care boxes.
struct ClassRecall {
  int class_id = -1;
  std::string name;
  std::size_t boxes = 0;    ///< care boxes
  std::size_t matched = 0;  ///< of those, matched by an object
  double recall = 0;        ///< matched / boxes (0 when no box)
  double mean_iou = 0;      ///< mean point IoU of the matches
};

/// What the objects are, relative to the annotations.
struct ObjectComposition {
  std::size_t objects = 0;            ///< objects with at least one counted point
  std::size_t matched = 0;            ///< matched a care box
  std::size_t matched_dont_care = 0;  ///< matched a don't-care box (neither counted nor unannotated)
  std::size_t unmatched = 0;          ///< matched no box: fragments + unannotated
  /// Unmatched objects with at least one counted point inside some box: pieces of an annotated
  /// thing, or objects that merged an annotated thing with its surroundings.
  std::size_t fragments = 0;
  std::size_t fragments_mostly_inside = 0;  ///< of those, more than half of their points inside boxes
  /// Unmatched objects with no point in any box: things nobody annotated (buildings, vegetation,
  /// poles, parked things outside the classes). Not false positives: a scene graph holds them.
  std::size_t unannotated = 0;
};

/// Cross-camera figures (objects whose points span camera borders).
struct CrossCameraStats {
  bool objects_known = false;            ///< object view counts were given
  std::size_t objects_multi_camera = 0;  ///< objects with views in ≥ 2 cameras
  std::size_t objects_multi_camera_matched = 0;  ///< of those, matched a care box
  std::size_t boxes_multi_camera = 0;    ///< care boxes whose points ≥ 2 cameras see
  std::size_t boxes_multi_camera_matched = 0;    ///< of those, matched
};

/// Result of `evaluate_boxes`.
struct BoxEvalResult {
  std::vector<BoxScore> boxes;          ///< every box, in frame then index order
  std::vector<ClassRecall> per_class;   ///< classes with at least one box, ascending class id
  std::size_t care_boxes = 0;
  std::size_t matched_boxes = 0;
  double recall = 0;                    ///< matched_boxes / care_boxes (0 when none)
  double mean_iou = 0;                  ///< mean point IoU of the matched care boxes
  ObjectComposition objects;
  CrossCameraStats cross_camera;
  double min_iou = 0.5;                 ///< the configuration used
  std::size_t min_points = 20;          ///< the configuration used
  /// A few lines: overall and per-class recall, one line per missed counted box, composition,
  /// cross-camera figures.
  [[nodiscard]] std::string report() const;
};

/// Scores per-point object labels against box annotations, frame by frame. A point belongs to the
/// box that contains it (to the one with the nearest centre when boxes overlap). Only counted
/// points (seen by a camera, see `BoxEvalFrame::camera_mask`) enter the point sets; an object
/// matches a box when their point IoU exceeds `min_iou` (one to one, the matching core of the tracking
/// evaluation). Throws `Error` when a frame's arrays differ in length or it has more than 65535
/// boxes, `ConfigError` for a `min_iou` outside [0.5, 1).
BoxEvalResult evaluate_boxes(std::span<const BoxEvalFrame> frames, const BoxEvalConfig& config = {});

/// The boxes of every `data_list` entry of an mmdetection3d-style nuScenes info JSON
/// (`instances[*].bbox_3d` = [x, y, z, l, w, h, yaw] in the LiDAR frame, z the geometric centre;
/// `bbox_label_3d` named through `metainfo.categories`; `num_lidar_pts`). A box is `care` unless
/// `bbox_3d_isvalid` is false or its label is -1. Throws `IoError` naming the file and the field
/// (e.g. `data_list[0].instances[3].bbox_3d[5]`) for malformed entries.
std::vector<std::vector<AnnotatedBox>> read_info_boxes(const std::filesystem::path& info_json);

}  // namespace snow
