// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// STEP encoding (SNOW §3, stage 4) and the refinement loop with the H_hop plausibility check.
// Rules and defaults are documented in docs/4dsg.md.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <span>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "snow/fourdsg.hpp"
#include "snow/types.hpp"

namespace snow {

/// Bins of the appearance colour histogram: a joint B,G,R histogram with 4 levels per channel
/// (bin = (b/64)*16 + (g/64)*4 + r/64), normalised to sum 1.
inline constexpr int kColourHistogramBins = 64;

/// STEP encoding parameters.
struct StepConfig {
  int grid_rows = 16;  ///< cells per image column (SNOW: 16)
  int grid_cols = 16;  ///< cells per image row (SNOW: 16)
  PatchOverlapRule rule = PatchOverlapRule::kContainment;  ///< overlap measure of a cell
  double threshold = 0.5;  ///< a cell is a patch token when its overlap is strictly greater
};

/// Throws ConfigError naming the field when a value is out of range.
void validate(const StepConfig& config);

/// The pixel rectangle of grid cell (row, col) in an image of the given size: columns
/// [col*W/cols, (col+1)*W/cols) and rows [row*H/rows, (row+1)*H/rows), integer division, so the
/// cells tile the image exactly (sizes differ by at most one pixel when W or H is not divisible).
cv::Rect grid_cell_rect(int image_width_px, int image_height_px, int grid_rows, int grid_cols,
                        int row, int col);

/// Patch tokens τ of one mask (non-zero pixels = object). `mask` must be non-empty.
/// Complexity O(W·H), or O(area of `bounds_px`) when given: a rectangle that holds every non-zero
/// pixel of `mask` (MaskResult::bounds_px; empty = the whole mask). The view's `camera` and
/// `mask_score` are copied from the arguments.
StepView encode_view(const cv::Mat1b& mask, const std::string& camera, float mask_score,
                     const StepConfig& config = {}, const cv::Rect& bounds_px = {});

/// Shape token of points (any frame; the 4DSG uses the world frame): per-axis mean, population
/// standard deviation (ddof = 0), minimum and maximum. All zeros for no points.
ShapeToken shape_token(std::span<const Eigen::Vector3d> points);

/// Shape token of LiDAR-frame points placed in the world with `T_world_lidar` (each point as
/// `T_world_lidar * p_lidar.cast<double>()`): what `encode_step` computes for an object's points,
/// so a token can be re-placed bit-identically under a revised pose (`Pipeline`, SLAM closures).
ShapeToken shape_token(std::span<const Eigen::Vector3f> points_lidar, const Eigen::Isometry3d& T_world_lidar);

/// Adds the mask pixels of `bgr` to an unnormalised `kColourHistogramBins` histogram.
/// `mask` and `bgr` must have the same size. `bounds_px` as in `encode_view`.
void accumulate_colour_histogram(const cv::Mat3b& bgr, const cv::Mat1b& mask,
                                 std::vector<double>& histogram, const cv::Rect& bounds_px = {});

/// One camera view of an object as produced by the segmentation stage.
struct ObjectView {
  std::string camera;           ///< camera name
  cv::Mat1b mask;               ///< image-sized, non-zero inside the object
  cv::Mat3b bgr;                ///< the camera image (for the colour histogram); may be empty
  float score = 0;              ///< segmenter confidence
  std::vector<float> embedding; ///< optional segmenter embedding, may be empty
  cv::Rect bounds_px{};         ///< holds every non-zero pixel of `mask` (MaskResult::bounds_px); empty = unknown
};

/// What the earlier stages know about one object in one frame.
struct ObjectObservation {
  std::vector<std::uint32_t> point_indices;  ///< into the frame's cloud (LiDAR frame)
  std::vector<ObjectView> views;             ///< zero or more camera views
};

/// Builds the STEP token of one object: patch tokens per view (sorted by camera name),
/// centroid and shape token of the points mapped to the world frame with `T_world_lidar`,
/// colour histogram over all views, embedding (the mean of the views' embeddings when they all
/// have the same length), θ = (stamp_s, stamp_s) until the tracker fills it.
/// Indices must be < cloud.size(); they are stored sorted and de-duplicated.
StepToken encode_step(std::size_t frame_index, double stamp_s, const PointCloud& cloud_lidar,
                      const Eigen::Isometry3d& T_world_lidar, const ObjectObservation& observation,
                      const StepConfig& config = {});

/// Limits of plausible object geometry for the H_hop check. A limit <= 0 is disabled.
struct PlausibilityLimits {
  double max_extent_m = 20.0;           ///< longest horizontal (x, y) extent (a 50 m "car roof")
  double max_height_m = 8.0;            ///< vertical (z) extent
  double max_std_m = 6.0;               ///< largest per-axis standard deviation
  double max_aspect = 30.0;             ///< longest / shortest horizontal extent (shortest floored at 0.1 m)
  double min_density_per_m3 = 0.0;      ///< points per m³ of the box (volume floored at 0.001 m³)
  std::int64_t min_points = 3;          ///< fewer points cannot make a meaningful shape token
};

/// Why a token failed the H_hop check.
struct Release {
  std::size_t index = 0;  ///< position of the token in the checked list
  std::string reason;     ///< e.g. "horizontal extent 50.0 m > 20.0 m"
};

/// H_hop check: which tokens have implausible geometry and must release their points back to
/// U^t. Pure; uses the shape token and `num_points`. Result in ascending index order.
std::vector<Release> check_plausibility(std::span<const StepToken> tokens,
                                        const PlausibilityLimits& limits = {});

/// Refinement loop parameters.
struct RefineConfig {
  int max_iterations = 1;  ///< N_iter: re-clustering rounds over residual points (SNOW: 1)
  /// H_hop: how many times a point may be released by the plausibility check and go back to
  /// U^t (SNOW: 1). A point released more often stays unassigned.
  int max_hops = 1;
  PlausibilityLimits limits;
  /// Fragment absorption (Pipeline): an object proposed in a re-clustering round whose points
  /// mostly (at least `absorb_min_fraction`) lie within `absorb_distance_m` of the points of one
  /// object proposed earlier in the frame is that object's missed part (points its masks did
  /// not cover), not a new object: its points and masks join that object. 0 disables.
  double absorb_distance_m = 1.0;
  double absorb_min_fraction = 0.5;  ///< see absorb_distance_m, in (0, 1]
};

/// Proposes objects from a set of points: clustering + projection + segmentation + STEP
/// encoding (the Pipeline binds the frame). Gets point indices into the frame's cloud and must
/// return tokens whose `point_indices` are subsets of them (other indices are ignored).
using ProposeObjects = std::function<std::vector<StepToken>(const std::vector<std::uint32_t>&)>;

/// Outcome of the refinement loop.
struct RefineResult {
  std::vector<StepToken> objects;          ///< accepted objects, in proposal order
  std::vector<std::uint32_t> unassigned;   ///< U^t after the last round, ascending
  int rounds = 0;                          ///< re-clustering rounds run after the first proposal
  std::vector<std::string> released;       ///< reasons of every release, in order
};

/// SNOW refinement: proposes objects from all `num_points` points, then for up to N_iter rounds
/// releases implausible objects (H_hop check), recomputes U^t = all points minus assigned
/// points and re-proposes from U^t; stops early when U^t is empty or yields no new objects.
/// Objects still implausible after the last round are dropped (their points stay unassigned).
/// Points claimed by two proposals stay with the first; the second keeps its shape token
/// (proposals are expected to be disjoint, as clusters are; the trimming is a safety net).
RefineResult refine(std::size_t num_points, const ProposeObjects& propose,
                    const RefineConfig& config = {});

/// Per-point instance labels of a frame in SemanticKITTI `.label` layout: one value per input
/// point, `id << 16` for points of object `id`, 0 for none (class bits left 0).
/// `ids[i]` is the id of `tokens[i]`; ids must be < 65536 and indices < num_points.
std::vector<std::uint32_t> instance_labels(std::size_t num_points, std::span<const ObjectId> ids,
                                           std::span<const StepToken> tokens);

}  // namespace snow
