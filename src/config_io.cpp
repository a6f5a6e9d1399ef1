// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// The one place where pipeline configs meet JSON (STYLE.md: configs). Each struct has one
// `fields` function serving both reading and writing.
#include "snow/config_io.hpp"

#include <utility>

#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "detail/json_fields.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

using detail::JsonFieldReader;
using detail::JsonFieldWriter;
using nlohmann::json;

template <class IO>
void fields(IO& io, HdbscanConfig& c) {
  io.field("min_cluster_size", c.min_cluster_size);
  io.field("min_samples", c.min_samples);
  io.enumeration("selection", c.selection,
                 {{"eom", ClusterSelection::kEom}, {"leaf", ClusterSelection::kLeaf}});
  io.field("cluster_selection_epsilon_m", c.cluster_selection_epsilon_m);
  io.field("allow_single_cluster", c.allow_single_cluster);
  io.field("max_cluster_size", c.max_cluster_size);
  io.field("compute_probabilities", c.compute_probabilities);
  io.field("threads", c.threads);
}

template <class IO>
void fields(IO& io, GroundRemovalConfig& c) {
  io.field("enabled", c.enabled);
  io.field("cell_size_m", c.cell_size_m);
  io.field("window_radius_cells", c.window_radius_cells);
  io.field("height_threshold_m", c.height_threshold_m);
  io.field("sensor_height_m", c.sensor_height_m);
  io.field("max_slope", c.max_slope);
  io.field("slope_margin_m", c.slope_margin_m);
}

template <class IO>
void fields(IO& io, LidarClusterConfig& c) {
  io.field("min_range_m", c.min_range_m);
  io.field("max_range_m", c.max_range_m);
  io.object("ground", c.ground, [](auto& s, auto& v) { fields(s, v); });
  io.object("voxel", c.voxel, [](auto& s, auto& v) { s.field("voxel_size_m", v.voxel_size_m); });
  io.field("vertical_scale", c.vertical_scale);
  io.object("hdbscan", c.hdbscan, [](auto& s, auto& v) { fields(s, v); });
}

template <class IO>
void fields(IO& io, ProjectionConfig& c) {
  io.field("min_depth_m", c.min_depth_m);
  io.field("distortion_field_margin", c.distortion_field_margin);
}

template <class IO>
void fields(IO& io, DepthTestConfig& c) {
  io.field("half_width_px", c.half_width_px);
  io.field("half_height_px", c.half_height_px);
  io.field("tolerance_rel", c.tolerance_rel);
  io.field("tolerance_m", c.tolerance_m);
}

template <class IO>
void fields(IO& io, PromptSamplingConfig& c) {
  io.field("num_points", c.num_points);
  io.field("min_visible_points", c.min_visible_points);
  io.object("occlusion", c.occlusion, [](auto& s, auto& v) { fields(s, v); });
  io.field("include_support", c.include_support);
  io.field("include_box", c.include_box);
}

template <class IO>
void fields(IO& io, AssociationConfig& c) {
  io.object("depth_test", c.depth_test, [](auto& s, auto& v) { fields(s, v); });
  io.field("adaptive_window", c.adaptive_window);
  io.field("max_window_half_px", c.max_window_half_px);
  io.field("seed_depth_margin_rel", c.seed_depth_margin_rel);
  io.field("seed_depth_margin_m", c.seed_depth_margin_m);
  io.field("min_shared_points", c.min_shared_points);
  io.field("min_overlap", c.min_overlap);
  io.field("min_object_points", c.min_object_points);
}

template <class IO>
void fields(IO& io, SegmentationConfig& c) {
  io.object("projection", c.projection, [](auto& s, auto& v) { fields(s, v); });
  io.object("prompts", c.prompts, [](auto& s, auto& v) { fields(s, v); });
  io.object("association", c.association, [](auto& s, auto& v) { fields(s, v); });
}

template <class IO>
void fields(IO& io, DefaultSegmenterConfig& c) {
  io.field("splat_radius_m", c.splat_radius_m);
  io.field("min_splat_radius_px", c.min_splat_radius_px);
  io.field("max_splat_radius_px", c.max_splat_radius_px);
  io.field("fallback_splat_radius_px", c.fallback_splat_radius_px);
  io.field("closing_gap_factor", c.closing_gap_factor);
  io.field("max_closing_radius_px", c.max_closing_radius_px);
  io.field("fill_holes", c.fill_holes);
  io.field("refine_with_image", c.refine_with_image);
  io.enumeration("refinement", c.refinement,
                 {{"watershed", ImageRefinement::kWatershed},
                  {"grabcut", ImageRefinement::kGrabCut},
                  {"grabcut_opencv", ImageRefinement::kGrabCutOpenCv}});
  io.field("watershed_band_fraction", c.watershed_band_fraction);
  io.field("watershed_smoothing_px", c.watershed_smoothing_px);
  io.field("grabcut_iterations", c.grabcut_iterations);
  io.field("margin_fraction", c.margin_fraction);
  io.field("min_margin_px", c.min_margin_px);
  io.field("max_margin_px", c.max_margin_px);
  io.field("core_erosion_px", c.core_erosion_px);
  io.field("prompt_point_radius_px", c.prompt_point_radius_px);
  io.field("max_grabcut_area_px", c.max_grabcut_area_px);
  io.field("min_area_ratio", c.min_area_ratio);
  io.field("max_area_ratio", c.max_area_ratio);
  io.field("points_only_half_size_px", c.points_only_half_size_px);
  io.field("num_threads", c.num_threads);
}

template <class IO>
void fields(IO& io, Sam2Config& c) {
  io.field("encoder_path", c.encoder_path);
  io.field("decoder_path", c.decoder_path);
  io.field("intra_op_threads", c.intra_op_threads);
  io.field("use_cuda", c.use_cuda);
  io.field("cuda_device_id", c.cuda_device_id);
  io.field("multimask_max_points", c.multimask_max_points);
  io.field("stability_delta", c.stability_delta);
  io.field("stability_threshold", c.stability_threshold);
}

template <class IO>
void fields(IO& io, SegmenterConfig& c) {
  io.field("backend", c.backend);
  io.object("default", c.default_backend, [](auto& s, auto& v) { fields(s, v); });
  io.object("sam2", c.sam2, [](auto& s, auto& v) { fields(s, v); });
}

template <class IO>
void fields(IO& io, StepConfig& c) {
  io.field("grid_rows", c.grid_rows);
  io.field("grid_cols", c.grid_cols);
  io.enumeration("rule", c.rule,
                 {{"containment", PatchOverlapRule::kContainment}, {"iou", PatchOverlapRule::kIou}});
  io.field("threshold", c.threshold);
}

template <class IO>
void fields(IO& io, PlausibilityLimits& c) {
  io.field("max_extent_m", c.max_extent_m);
  io.field("max_height_m", c.max_height_m);
  io.field("max_std_m", c.max_std_m);
  io.field("max_aspect", c.max_aspect);
  io.field("min_density_per_m3", c.min_density_per_m3);
  io.field("min_points", c.min_points);
}

template <class IO>
void fields(IO& io, RefineConfig& c) {
  io.field("max_iterations", c.max_iterations);
  io.field("max_hops", c.max_hops);
  io.field("absorb_distance_m", c.absorb_distance_m);
  io.field("absorb_min_fraction", c.absorb_min_fraction);
  io.object("limits", c.limits, [](auto& s, auto& v) { fields(s, v); });
}

template <class IO>
void fields(IO& io, SceneGraphConfig& c) {
  io.field("k", c.k);
  io.field("radius_m", c.radius_m);
  io.field("near_m", c.near_m);
  io.field("direction_min_m", c.direction_min_m);
  io.field("contact_m", c.contact_m);
  io.field("on_gap_m", c.on_gap_m);
  io.field("inside_margin_m", c.inside_margin_m);
}

template <class IO>
void fields(IO& io, TrackerConfig& c) {
  io.field("window_size", c.window_size);
  io.field("max_speed_mps", c.max_speed_mps);
  io.field("gate_slack_m", c.gate_slack_m);
  io.field("reid_horizon_s", c.reid_horizon_s);
  io.field("weight_distance", c.weight_distance);
  io.field("weight_shape", c.weight_shape);
  io.field("weight_appearance", c.weight_appearance);
  io.field("max_cost", c.max_cost);
  io.field("distance_scale_m", c.distance_scale_m);
  io.field("max_accel_mps2", c.max_accel_mps2);
  io.field("stationary_penalty_m", c.stationary_penalty_m);
  io.field("velocity_baseline_s", c.velocity_baseline_s);
  io.object("graph", c.graph, [](auto& s, auto& v) { fields(s, v); });
}

template <class IO>
void fields(IO& io, LoopClosureConfig& c) {
  io.field("bev_resolution_m", c.bev_resolution_m);
  io.field("min_density", c.min_density);
  io.field("orb_features", c.orb_features);
  io.field("orb_fast_threshold", c.orb_fast_threshold);
  io.field("max_hamming_distance", c.max_hamming_distance);
  io.field("ransac_inlier_px", c.ransac_inlier_px);
  io.field("ransac_trials", c.ransac_trials);
  io.field("min_inliers", c.min_inliers);
  io.field("skip_recent_submaps", c.skip_recent_submaps);
  io.field("icp_coarse_distance_m", c.icp_coarse_distance_m);
  io.field("icp_max_distance_m", c.icp_max_distance_m);
  io.field("icp_voxel_m", c.icp_voxel_m);
  io.field("max_icp_source_points", c.max_icp_source_points);
  io.field("min_overlap", c.min_overlap);
  io.field("overlap_voxel_m", c.overlap_voxel_m);
  io.field("max_icp_rmse_m", c.max_icp_rmse_m);
  io.field("min_icp_inlier_fraction", c.min_icp_inlier_fraction);
  io.field("sigma_floor_m", c.sigma_floor_m);
  io.field("sigma_floor_deg", c.sigma_floor_deg);
}

// SlamConfig without its `odometry` member: the pipeline's `odometry` section drives the SLAM.
template <class IO>
void fields(IO& io, SlamConfig& c) {
  io.field("splitting_distance_m", c.splitting_distance_m);
  io.field("submap_voxel_m", c.submap_voxel_m);
  io.field("max_submap_points", c.max_submap_points);
  io.object("loop", c.loop, [](auto& s, auto& v) { fields(s, v); });
  io.field("odometry_sigma_m_per_m", c.odometry_sigma_m_per_m);
  io.field("odometry_sigma_deg_per_m", c.odometry_sigma_deg_per_m);
  io.field("loop_loss_scale", c.loop_loss_scale);
  io.field("max_loop_chi2", c.max_loop_chi2);
  io.field("max_solver_iterations", c.max_solver_iterations);
  io.field("loop_information_scale", c.loop_information_scale);
  io.field("interpolate_corrections", c.interpolate_corrections);
}

template <class IO>
void fields(IO& io, PipelineConfig& c) {
  io.enumeration("pose_source", c.pose_source,
                 {{"odometry", PoseSource::kOdometry},
                  {"slam", PoseSource::kSlam},
                  {"ground_truth", PoseSource::kGroundTruth}});
  io.object("slam", c.slam, [](auto& s, auto& v) { fields(s, v); });
  io.object("cluster", c.cluster, [](auto& s, auto& v) { fields(s, v); });
  io.field("cluster_visible_points_only", c.cluster_visible_points_only);
  io.enumeration("lidar_only_objects", c.lidar_only_objects,
                 {{"off", LidarOnlyObjects::kOff}, {"on", LidarOnlyObjects::kOn}, {"auto", LidarOnlyObjects::kAuto}});
  io.object("segmentation", c.segmentation, [](auto& s, auto& v) { fields(s, v); });
  io.object("segmenter", c.segmenter, [](auto& s, auto& v) { fields(s, v); });
  io.field("min_mask_score", c.min_mask_score);
  io.field("min_object_points", c.min_object_points);
  io.field("max_objects_per_frame", c.max_objects_per_frame);
  io.object("step", c.step, [](auto& s, auto& v) { fields(s, v); });
  io.object("refine", c.refine, [](auto& s, auto& v) { fields(s, v); });
  io.object("tracker", c.tracker, [](auto& s, auto& v) { fields(s, v); });
  io.field("keep_masks", c.keep_masks);
}

}  // namespace

PipelineConfig pipeline_config_from_json(std::string_view json_text, std::string_view origin,
                                         const std::vector<std::string>& overrides) {
  const std::string where(origin);
  json doc = json::parse(json_text, nullptr, false);
  if (doc.is_discarded()) throw ConfigError(where + ": not valid JSON");
  if (!doc.is_object()) throw ConfigError(where + ": the config must be a JSON object");
  for (const auto& o : overrides) detail::apply_override(doc, o);

  PipelineConfig config;
  try {
    // The odometry section is parsed by the odometry stage's own reader (same rules).
    if (const auto it = doc.find("odometry"); it != doc.end()) {
      config.odometry = odometry_config_from_json(detail::dump_json(*it), where + ": odometry", config.odometry);
      doc.erase(it);
    }
    JsonFieldReader reader(doc, "");
    fields(reader, config);
    reader.finish();
    validate(config);
  } catch (const ConfigError& e) {
    const std::string msg = e.what();
    if (msg.rfind(where, 0) == 0) throw;
    throw ConfigError(where + ": " + msg);
  }
  return config;
}

PipelineConfig load_pipeline_config(const std::optional<std::filesystem::path>& path,
                                    const std::vector<std::string>& overrides) {
  if (!path) return pipeline_config_from_json("{}", "--set", overrides);
  std::string text;
  try {
    text = read_file(*path, std::size_t{16} << 20);
  } catch (const IoError& e) {
    throw ConfigError(e.what());
  }
  return pipeline_config_from_json(text, path->string(), overrides);
}

std::string pipeline_config_to_json(const PipelineConfig& config) {
  PipelineConfig copy = config;
  json doc;
  JsonFieldWriter writer(doc);
  fields(writer, copy);
  doc["odometry"] = json::parse(to_json(config.odometry));
  return detail::dump_json(doc, 2);
}

}  // namespace snow
