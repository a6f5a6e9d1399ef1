// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include <opencv2/core.hpp>

#include "snow/camera.hpp"
#include "snow/projection.hpp"
#include "snow/segmenter.hpp"
#include "snow/types.hpp"

namespace snow {

// SNOW stages 2–3 after projection: prompts from clusters, point–mask association with occlusion
// handling, and cross-view matching of masks. See docs/segmentation.md.

/// How prompts are built from a cluster's projection (SNOW: m = 4 sampled points per cluster).
struct PromptSamplingConfig {
  int num_points = 4;  ///< m: positive prompt points per object and camera
  /// A cluster gets a prompt in a camera only when at least this many of its points are visible
  /// and unoccluded there.
  std::size_t min_visible_points = 5;
  DepthTestConfig occlusion;     ///< whole-image depth test that selects the unoccluded support
  bool include_support = true;   ///< pass the unoccluded support (pixels + depths) to the backend
  bool include_box = false;      ///< also pass the support's bounding box as a box prompt
};

/// The prompts of one camera.
struct CameraPrompts {
  std::vector<ObjectPrompt> prompts;           ///< one per prompted cluster
  std::vector<std::size_t> cluster_of_prompt;  ///< per prompt: index into the cluster list
  /// Per prompt: the visible, unoccluded points of the cluster it was built from (ascending).
  std::vector<std::vector<std::uint32_t>> seeds;
};

/// Builds the prompts of every camera (result i belongs to projections[i]). Prompt points are a
/// deterministic farthest-point sample of the unoccluded support, drawn from its central 60%
/// (closest to the median pixel), so that they are spread over the object but avoid its edge,
/// where calibration error puts points on the background. Clusters are point indices into the
/// projected cloud.
std::vector<CameraPrompts> build_prompts(std::span<const CameraProjection> projections,
                                         std::span<const std::vector<std::uint32_t>> clusters,
                                         const PromptSamplingConfig& config = {});

/// One mask of one camera, as input to the association.
struct ViewMask {
  cv::Mat1b mask;   ///< image-sized, non-zero inside
  float score = 0;  ///< segmenter score
  std::vector<float> embedding;  ///< segmenter embedding, may be empty
  /// Points that prompted this mask (e.g. `CameraPrompts::seeds`); may be empty. They give the
  /// object's depth range in this camera, which gates points seen through holes of the object.
  std::vector<std::uint32_t> seeds;
  std::ptrdiff_t cluster = -1;  ///< cluster that prompted the mask, -1 when unknown
  cv::Rect bounds_px{};  ///< holds every non-zero pixel of `mask` (MaskResult::bounds_px); empty = unknown
};

/// Point–mask association and cross-view matching parameters.
struct AssociationConfig {
  /// Mask-local depth test: a point inside a mask must pass against the nearest depth of the
  /// points inside the same mask within the window around it. The window is at least this one.
  DepthTestConfig depth_test;
  /// Widen the window to the measured point spacing inside the mask (≈ 0.6 × the scan-line gap
  /// + 1 px), so that sparse rings (nuScenes' 32 beams) are handled like dense ones.
  bool adaptive_window = true;
  int max_window_half_px = 24;  ///< upper clamp of the adaptive window half sizes, pixels
  /// Depth gate from the mask's seeds: points deeper than q95 · (1 + rel) + m or nearer than
  /// q05 · (1 − rel) − m of the seeds' depths are not the object (seen through a window, or a
  /// thin occluder). Disabled for masks without seeds.
  double seed_depth_margin_rel = 0.15;
  double seed_depth_margin_m = 1.0;  ///< see seed_depth_margin_rel, metres
  /// Cross-view matching: two masks of different cameras are the same object when they share at
  /// least this many assigned points ...
  std::size_t min_shared_points = 3;
  /// ... and the shared points are at least this fraction of the smaller of the two point sets
  /// (cost = 1 − shared / min(|A|, |B|), Hungarian per camera pair, gated at 1 − min_overlap).
  double min_overlap = 0.1;
  std::size_t min_object_points = 1;  ///< objects with fewer points are dropped (points → U^t)
};

/// A mask of one camera: `masks[camera_index][mask_index]` of the association input.
struct MaskRef {
  std::size_t camera_index = 0;
  std::size_t mask_index = 0;
  friend bool operator==(const MaskRef&, const MaskRef&) = default;
};

/// One physical object of the frame after association and cross-view matching.
struct SegmentedObject {
  std::vector<std::uint32_t> point_indices;  ///< into the frame's cloud, ascending, unique
  std::vector<MaskRef> views;                ///< its masks, at most one per camera, by camera
};

/// Result of the point–mask association.
struct AssociationResult {
  std::vector<SegmentedObject> objects;  ///< ordered by their first view (camera, mask)
  std::vector<std::uint32_t> unmapped;   ///< U^t: points in no object, ascending
  /// Per camera, per mask: the points that passed that mask's tests in that view (before
  /// conflicts between masks and cameras were resolved); input to the cross-view matching.
  std::vector<std::vector<std::vector<std::uint32_t>>> view_points;
};

/// Points that belong to one mask in one camera: visible, inside the mask, passing the mask-local
/// depth test and the seed depth gate (see AssociationConfig). Ascending. `bounds_px`, when not
/// empty, must hold every non-zero pixel of `mask` (MaskResult::bounds_px): only it is read.
std::vector<std::uint32_t> points_in_mask(const CameraProjection& projection, const cv::Mat1b& mask,
                                          std::span<const std::uint32_t> seeds,
                                          const AssociationConfig& config = {},
                                          const cv::Rect& bounds_px = {});

/// Cross-view matching: groups the masks of different cameras that share 3D support into
/// objects. For every camera pair the masks are matched with the Hungarian algorithm on cost
/// 1 − shared / min(|A|, |B|); admissible matches are merged in order of increasing cost, never
/// putting two masks of one camera into one object. Unmatched masks stay objects of their own.
/// `view_points[c][m]` are the points of mask m of camera c. Groups ordered by their first view.
std::vector<std::vector<MaskRef>> match_views(
    const std::vector<std::vector<std::vector<std::uint32_t>>>& view_points,
    const AssociationConfig& config = {});

/// Point–mask association over all cameras (SNOW §3.2): per mask the `points_in_mask`; a point in
/// several masks of one camera goes to the mask whose seeds' median depth is closest to its own
/// (relative), then the higher score, then the lower index; masks are matched across cameras
/// (`match_views`); a point claimed by two objects goes the same way. Points in no mask stay in U^t.
/// `masks.size()` must equal `projections.size()` (an empty list for a camera without masks).
AssociationResult associate_points(std::span<const CameraProjection> projections,
                                   std::span<const std::vector<ViewMask>> masks,
                                   const AssociationConfig& config = {});

/// Everything stages 2–3 need.
struct SegmentationConfig {
  ProjectionConfig projection;
  PromptSamplingConfig prompts;
  AssociationConfig association;
};

/// Stages 2–3 of one frame, with their intermediate results (for STEP encoding and debugging).
struct FrameSegmentation {
  std::vector<CameraProjection> projections;  ///< per camera
  std::vector<CameraPrompts> prompts;         ///< per camera
  std::vector<std::vector<ViewMask>> masks;   ///< per camera, one per prompt (same order)
  AssociationResult association;              ///< objects refer to `masks` by MaskRef
};

/// Projects `cloud` into every camera, prompts `segmenter` once per camera image with the
/// clusters visible there, and associates points to masks. `images[i]` belongs to `cameras[i]`;
/// an empty image skips that camera. Clusters are point indices into `cloud` (e.g. HDBSCAN
/// clusters of U^t). Not thread-safe in `segmenter` (one call per camera, in camera order).
FrameSegmentation segment_frame(const PointCloud& cloud, std::span<const PinholeCamera> cameras,
                                std::span<const cv::Mat3b> images,
                                std::span<const std::vector<std::uint32_t>> clusters,
                                Segmenter& segmenter, const SegmentationConfig& config = {});

}  // namespace snow
