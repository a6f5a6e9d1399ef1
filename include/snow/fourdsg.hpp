// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// The 4D scene graph (4DSG) data model: SNOW stages 4-5 (STEP tokens, per-frame spatial scene
// graphs, temporal tracks over a sliding window). Plain value types; algorithms live in
// step.hpp, scene_graph.hpp and tracker.hpp, serialization in fourdsg_io.hpp.
// The exact rules, thresholds and the JSON layout are documented in docs/4dsg.md.
//
// Frame convention (applies to every field below):
// * world frame: the frame of the pose source named in `FourDsgSource::poses` (odometry / SLAM:
//   the pose of the first frame of the sequence is the origin; ground truth: the dataset's world).
//   Metres. Every centroid, shape token and edge distance is in this frame.
// * ego frame: the vehicle frame, x forward, y left, z up, metres (ISO 8855 / REP-103; for KITTI
//   the Velodyne frame, for nuScenes the ego frame). `FrameGraph::T_world_ego` maps ego points
//   to the world frame: p_world = T_world_ego * p_ego. Spatial relations are decided in the ego
//   frame of the frame they belong to.
// * image grid: rows count from the top (row 0 = top), columns from the left (col 0 = left);
//   cell index = row * grid_cols + col.
// * time: `stamp_s` as in `Frame::stamp_s` (seconds since the sequence start).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

namespace snow {

/// Schema identifier written into and required from every 4DSG document.
inline constexpr std::string_view kFourDsgSchema = "libsnow.4dsg/1";
/// Version number of `kFourDsgSchema` (the part after the slash).
inline constexpr int kFourDsgSchemaVersion = 1;

/// Stable object id within a 4DSG (and across a run of the tracker). Ids start at 1; 0 means
/// "no object" (per-point instance labels). Ids fit in 16 bits (SemanticKITTI instance field):
/// the tracker never issues an id above 65535.
using ObjectId = std::uint32_t;

/// How a grid cell's overlap with a mask is measured (SNOW §3: patch tokens).
enum class PatchOverlapRule {
  kContainment,  ///< covered fraction of the cell: |cell ∩ mask| / |cell| (default)
  kIou,          ///< |cell ∩ mask| / |cell ∪ mask| (the paper's wording; rarely > 0.5)
};

/// One image patch token τ: a grid cell of one camera view whose overlap with the object's mask
/// exceeds the configured threshold.
struct PatchToken {
  int cell = 0;       ///< row * grid_cols + col
  int row = 0;        ///< 0 = top row
  int col = 0;        ///< 0 = left column
  float overlap = 0;  ///< overlap measure of the cell under the rule in use, 0..1
  cv::Rect crop_px;   ///< the cell's pixel rectangle in the camera image (crop reference)
};

/// The patch tokens of one object in one camera view (one mask).
struct StepView {
  std::string camera;          ///< camera name (`PinholeCamera::name`)
  int image_width_px = 0;      ///< size of the image the mask belongs to
  int image_height_px = 0;
  int grid_rows = 16;          ///< grid the cells refer to
  int grid_cols = 16;
  cv::Rect mask_bbox_px;       ///< bounding box of the mask's pixels (empty rect when none)
  std::int64_t mask_area_px = 0;  ///< number of mask pixels
  float mask_score = 0;        ///< segmenter confidence of the mask, 0..1
  std::vector<PatchToken> patches;  ///< sorted by cell index
};

/// Shape token s: per-axis statistics of the object's points in the world frame
/// (12 numbers). `std_m` is the population standard deviation (divides by N, numpy ddof=0).
struct ShapeToken {
  Eigen::Vector3d mean_m = Eigen::Vector3d::Zero();  ///< μ per axis
  Eigen::Vector3d std_m = Eigen::Vector3d::Zero();   ///< σ per axis (population)
  Eigen::Vector3d min_m = Eigen::Vector3d::Zero();   ///< minimum per axis
  Eigen::Vector3d max_m = Eigen::Vector3d::Zero();   ///< maximum per axis

  /// Axis-aligned extent max - min per axis (world frame), metres.
  [[nodiscard]] Eigen::Vector3d extent_m() const { return max_m - min_m; }
};

/// STEP token of one object at one frame: patch tokens per camera view, centroid token c,
/// shape token s and temporal token θ = (t_start, t_end).
struct StepToken {
  std::size_t frame_index = 0;  ///< `Frame::index` of the observation
  double stamp_s = 0;           ///< `Frame::stamp_s` of the observation
  std::vector<StepView> views;  ///< zero or more camera views, sorted by camera name
  Eigen::Vector3d centroid_world_m = Eigen::Vector3d::Zero();  ///< c = mean of the points
  ShapeToken shape;             ///< s, world frame
  /// θ: start of the presence interval this observation belongs to, and the time of this
  /// observation (the track's end so far). Filled by the tracker; both = stamp_s before.
  double t_start_s = 0;
  double t_end_s = 0;
  std::int64_t num_points = 0;  ///< number of 3D points assigned to the object in this frame
  /// Indices of those points into the frame's input cloud (input order, ascending). Used for
  /// per-point instance labels and refinement; not serialized in 4dsg.json.
  std::vector<std::uint32_t> point_indices;
  /// Appearance cue: normalised colour histogram of the mask pixels over all views (sums to 1
  /// when any pixel was seen, empty otherwise); layout in step.hpp (`kColourHistogramBins`).
  std::vector<float> colour_histogram;
  /// Optional segmenter appearance embedding (e.g. SAM2), empty when the backend gives none.
  std::vector<float> embedding;
};

/// One continuous stretch during which an object was observed (Khronos-style: an object that
/// vanishes and comes back within the re-identification horizon gets a second interval).
struct PresenceInterval {
  std::size_t first_frame = 0;  ///< frame index of the first observation
  std::size_t last_frame = 0;   ///< frame index of the last observation (inclusive)
  double t_start_s = 0;         ///< stamp of `first_frame`
  double t_end_s = 0;           ///< stamp of `last_frame`
};

/// An object and everything known about it inside the window.
struct ObjectTrack {
  ObjectId id = 0;                          ///< stable id, >= 1
  std::vector<PresenceInterval> presence;   ///< disjoint, in time order
  std::vector<StepToken> observations;      ///< one per observed frame, in frame order
  /// True while the tracker still follows the object at the newest frame of the window
  /// (false: terminated, i.e. not seen for longer than the re-identification horizon).
  bool active = true;
  std::string label;         ///< optional semantic label (e.g. from a captioning pass), may be empty
  std::string label_source;  ///< provenance of `label` (e.g. "vlm:gemma-3-4b-it"), empty when none

  /// The observation at a frame, or nullptr.
  [[nodiscard]] const StepToken* find_observation(std::size_t frame_index) const {
    for (const auto& o : observations) {
      if (o.frame_index == frame_index) return &o;
    }
    return nullptr;
  }
};

/// Spatial relation labels of an edge, decided in the ego frame of the edge's frame.
/// Read as "source <relation> target". Exact rules: docs/4dsg.md, `SceneGraphConfig`.
enum class Relation {
  kLeftOf,     ///< source is left of target (ego +y)
  kRightOf,    ///< source is right of target (ego -y)
  kInFrontOf,  ///< source is in front of target (ego +x)
  kBehind,     ///< source is behind target (ego -x)
  kAbove,      ///< source is above target (+z)
  kBelow,      ///< source is below target (-z)
  kNear,       ///< centroid distance below the near threshold
  kOn,         ///< source rests on top of target (bottom at target's top, footprints overlap)
  kInside,     ///< source's box lies within target's box
};

/// Stable lower-case name of a relation as written in JSON and prompts ("left_of", ...).
std::string_view relation_name(Relation relation);
/// Inverse of `relation_name`; nullopt for an unknown name.
std::optional<Relation> relation_from_name(std::string_view name);

/// A directed edge of a frame's scene graph: `target` is one of the k nearest neighbours of
/// `source` within the edge radius.
struct GraphEdge {
  ObjectId source = 0;
  ObjectId target = 0;
  double distance_m = 0;            ///< world-frame centroid distance
  std::vector<Relation> relations;  ///< in enum order, no duplicates; may be empty
};

/// Spatial scene graph G_t = (V_t, E_t) of one frame, with the ego pose of that frame.
struct FrameGraph {
  std::size_t frame_index = 0;  ///< `Frame::index`
  double stamp_s = 0;           ///< `Frame::stamp_s`
  /// Ego (vehicle) pose in the world frame: p_world = T_world_ego * p_ego.
  Eigen::Isometry3d T_world_ego = Eigen::Isometry3d::Identity();
  std::vector<ObjectId> nodes;  ///< objects observed in this frame, ascending
  std::vector<GraphEdge> edges; ///< sorted by (source, distance, target)
};

/// Where the 4DSG came from.
struct FourDsgSource {
  std::string sequence;    ///< `SequenceInfo::name`
  std::string dataloader;  ///< `SequenceInfo::dataloader`
  /// Pose source that defines the world frame: "odometry", "slam", "ground_truth", "prior_map"
  /// (odometry localised in a prior map: the map's frame) or "external".
  std::string poses = "odometry";
  std::string segmenter;   ///< segmenter backend name ("default", "sam2", ...)
  std::vector<std::string> cameras;  ///< cameras of the sequence (views name one of them)
  std::string libsnow_version;       ///< library version that produced the document
};

/// Parameters that describe how the tokens and edges were made (recorded in the document so a
/// reader can interpret them).
struct FourDsgParams {
  int grid_rows = 16;                                     ///< STEP grid
  int grid_cols = 16;
  PatchOverlapRule patch_rule = PatchOverlapRule::kContainment;
  double patch_threshold = 0.5;                           ///< a cell is a token when overlap > this
  int edge_k = 3;                                         ///< nearest neighbours per node
  double edge_radius_m = 20.0;                            ///< maximum edge length
  double near_m = 3.0;                                    ///< `near` threshold
  double reid_horizon_s = 2.0;                            ///< re-identification horizon of the tracker
};

/// A 4D scene graph: a window of the newest T frames (per-frame graphs with ego poses) plus the
/// per-object STEP token sequences, all in one world frame.
struct FourDsg {
  FourDsgSource source;
  FourDsgParams params;
  std::size_t window_size = 10;   ///< T, configured window length in frames
  double frame_period_s = 0.1;    ///< nominal frame period of the sequence
  std::vector<FrameGraph> frames; ///< at most `window_size`, oldest first, ascending frame index
  std::vector<ObjectTrack> objects;  ///< objects observed inside the window, ascending id;
                                     ///< observations outside the window are dropped

  /// Object by id, or nullptr.
  [[nodiscard]] const ObjectTrack* find_object(ObjectId id) const {
    for (const auto& o : objects) {
      if (o.id == id) return &o;
    }
    return nullptr;
  }
  /// Graph of a frame, or nullptr.
  [[nodiscard]] const FrameGraph* find_frame(std::size_t frame_index) const {
    for (const auto& f : frames) {
      if (f.frame_index == frame_index) return &f;
    }
    return nullptr;
  }
};

}  // namespace snow
