// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "common/segmenter_options.hpp"

#include <string>

namespace snow::app {
namespace {

void add_default_backend_options(CLI::App& app, DefaultSegmenterConfig& c) {
  const char* group = "Default segmenter (weight-free)";
  app.add_option("--default-splat-radius-m", c.splat_radius_m,
                 "metric radius of the disk drawn around each support point")
      ->capture_default_str()->group(group);
  app.add_option("--default-grabcut-iterations", c.grabcut_iterations, "GrabCut iterations per object")
      ->capture_default_str()->group(group);
  app.add_option("--default-watershed-band-fraction", c.watershed_band_fraction,
                 "watershed: fraction of the margin in which the boundary may move")
      ->capture_default_str()->group(group);
  app.add_option("--default-watershed-smoothing-px", c.watershed_smoothing_px,
                 "watershed: Gaussian sigma of the colour smoothing, pixels (0 = none)")
      ->capture_default_str()->group(group);
  app.add_option("--default-max-grabcut-area-px", c.max_grabcut_area_px,
                 "regions with more pixels than this are downscaled for GrabCut")
      ->capture_default_str()->group(group);
  app.add_option("--default-margin-fraction", c.margin_fraction,
                 "how far (fraction of the support's box side) the mask may grow beyond the support")
      ->capture_default_str()->group(group);
  app.add_option("--default-points-half-size-px", c.points_only_half_size_px,
                 "half size of the region around prompt points when there is no LiDAR support")
      ->capture_default_str()->group(group);
  app.add_option_function<std::string>(
         "--default-refinement",
         [&c](const std::string& method) {
           if (method == "watershed") {
             c.refinement = ImageRefinement::kWatershed;
           } else if (method == "grabcut") {
             c.refinement = ImageRefinement::kGrabCut;
           } else if (method == "grabcut_opencv") {
             c.refinement = ImageRefinement::kGrabCutOpenCv;
           } else {
             throw CLI::ValidationError("--default-refinement",
                                        "must be grabcut, grabcut_opencv or watershed, got '" + method + "'");
           }
         },
         "boundary refinement by the image: grabcut (default), grabcut_opencv (the same model through "
         "cv::grabCut, slower) or watershed (faster, weaker)")
      ->group(group);
  app.add_flag("!--default-no-refine", c.refine_with_image,
               "do not refine masks with the image (the densified LiDAR support is the mask)")
      ->group(group);
}

void add_sam2_options(CLI::App& app, Sam2Config& c) {
  const char* group = "SAM2 segmenter (ONNX Runtime, docs/sam2.md)";
  app.add_option_function<std::string>(
         "--sam2-encoder", [&c](const std::string& path) { c.encoder_path = path; },
         "SAM2 encoder .onnx (samexporter, RectLabel or Microsoft export)")
      ->group(group);
  app.add_option_function<std::string>(
         "--sam2-decoder", [&c](const std::string& path) { c.decoder_path = path; },
         "SAM2 decoder .onnx of the same export")
      ->group(group);
  app.add_option("--sam2-threads", c.intra_op_threads, "ONNX Runtime intra-op threads (0 = ORT default)")
      ->capture_default_str()->group(group);
  app.add_flag("--sam2-cuda", c.use_cuda, "try the CUDA execution provider (falls back to CPU)")
      ->group(group);
}

}  // namespace

void add_segmenter_options(CLI::App& app, SegmenterConfig& config) {
  std::string names;
  for (const std::string& n : segmenter_names()) names += (names.empty() ? "" : ", ") + n;
  app.add_option("--segmenter", config.backend, "segmenter backend (" + names + ")")
      ->capture_default_str()
      ->check(CLI::IsMember(segmenter_names()));
  add_default_backend_options(app, config.default_backend);
  add_sam2_options(app, config.sam2);
}

}  // namespace snow::app
