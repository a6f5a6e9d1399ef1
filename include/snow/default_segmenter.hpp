// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <memory>
#include <string_view>

#include "snow/segmenter.hpp"

namespace snow {

/// How the default backend moves a support mask's boundary to image edges.
enum class ImageRefinement {
  /// GrabCut (colour GMMs + graph cut, OpenCV 4.6's model) seeded by the support's labels, on the
  /// region downscaled to at most `max_grabcut_area_px` pixels. libsnow's own implementation: only
  /// the probable pixels are graph nodes (the definite ones are merged into the terminals, which
  /// gives the same minimum cut), own Boykov–Kolmogorov max-flow, deterministic seed-free
  /// initialisation of the GMMs (Orchard–Bouman splits refined by Lloyd iterations). The default.
  kGrabCut,
  /// The same refinement through OpenCV's `cv::grabCut` (every pixel a graph node, k-means on a
  /// fixed-seed cv::RNG): the previous default, kept for comparison.
  kGrabCutOpenCv,
  /// Marker-based watershed on the smoothed colour image: the eroded support floods outwards, the
  /// area beyond the band floods inwards, and they meet on the strongest colour edge of the band.
  /// Several times cheaper per frame, but it has no colour model and gains little over the
  /// support mask (docs/benchmarks.md, "Segmentation").
  kWatershed,
};

/// Configuration of the weight-free default backend: masks grown from the projected LiDAR support
/// of each object and refined with image evidence (watershed or GrabCut limited to a margin
/// around the support). See docs/segmentation.md for the method and its limits.
struct DefaultSegmenterConfig {
  // --- Densification of the projected support (depth-aware) ---
  /// Metric radius of the disk drawn around each support point: radius_px = focal_px ·
  /// splat_radius_m / depth_m, so near points cover more pixels than far ones.
  double splat_radius_m = 0.12;
  double min_splat_radius_px = 1.0;       ///< lower clamp of the disk radius, pixels
  double max_splat_radius_px = 20.0;      ///< upper clamp of the disk radius, pixels
  /// Disk radius when the prompt has no focal length or depths, pixels.
  double fallback_splat_radius_px = 3.0;
  /// Closing radius per axis = factor × the measured gap between neighbouring support points
  /// (scan-line spacing), so the LiDAR's ring pattern is bridged whatever the sensor.
  double closing_gap_factor = 0.75;
  double max_closing_radius_px = 30.0;    ///< upper clamp of the closing radius, pixels
  bool fill_holes = true;                 ///< fill enclosed holes of the support mask

  // --- Refinement by image evidence ---
  bool refine_with_image = true;          ///< false: the densified support is the mask
  ImageRefinement refinement = ImageRefinement::kGrabCut;  ///< method when refine_with_image
  /// Watershed: how far beyond the support the boundary may move, as a fraction of the margin
  /// (below); the rest of the margin is definite background. Flood fronts meet halfway across
  /// regions without edges, so smaller values bias masks towards the support.
  double watershed_band_fraction = 0.5;
  /// Watershed: Gaussian sigma of the colour smoothing before flooding (suppresses texture and
  /// sensor noise edges), pixels; 0 disables.
  double watershed_smoothing_px = 1.0;
  int grabcut_iterations = 1;             ///< GrabCut iterations per object
  /// The refined mask may grow at most this fraction of the support's larger box side beyond the
  /// support (clamped to [min_margin_px, max_margin_px]); outside is definite background.
  double margin_fraction = 0.15;
  int min_margin_px = 6;                  ///< lower clamp of the margin, pixels
  int max_margin_px = 60;                 ///< upper clamp of the margin, pixels
  /// The support mask eroded by the median disk radius plus this many pixels (at most a quarter
  /// of its smaller box side) is definite foreground: LiDAR points are strong evidence, GrabCut
  /// only decides the boundary band.
  int core_erosion_px = 2;
  int prompt_point_radius_px = 3;         ///< disk of definite fg/bg around each prompt point, pixels
  /// Regions with more pixels are downscaled (aspect kept) for GrabCut, whose cost grows faster
  /// than the pixel count: OpenCV 4.6 takes ~6 ms for 64 x 64 and ~0.2 s for 256 x 256.
  double max_grabcut_area_px = 2304;
  /// The refined mask is rejected (the support mask is kept) when its area is outside
  /// [min_area_ratio, max_area_ratio] × the support mask's area: GrabCut then failed.
  double min_area_ratio = 0.5;
  double max_area_ratio = 2.0;

  // --- Prompt points only (no support, no box) ---
  /// Half size of the region around the prompt points that GrabCut may claim, pixels (at least;
  /// it grows with the spread of the points).
  int points_only_half_size_px = 48;

  /// Worker threads over the objects of one image; 0 = all hardware threads. Masks do not depend
  /// on it. The backend owns its own tbb::task_arena (no global thread state).
  int num_threads = 0;
};

/// Creates the default (weight-free) backend. Throws ConfigError naming the field when a value is
/// out of range. Deterministic; each call of `segment` is independent (no state across images).
std::unique_ptr<Segmenter> make_default_segmenter(const DefaultSegmenterConfig& config = {});

/// Checks the ranges of a DefaultSegmenterConfig; throws ConfigError naming the field (as
/// `path.field`; the pipeline config's path is `segmenter.default`).
void validate(const DefaultSegmenterConfig& config, std::string_view path = "default_segmenter");

}  // namespace snow
