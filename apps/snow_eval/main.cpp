// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_eval: evaluation tools. `snow_eval odometry` scores an estimated trajectory against ground
// truth (ATE, RPE per frame and per 10 m, final drift, KITTI t_err / r_err). `snow_eval
// segmentation` scores a segmenter's masks against the synthetic sequence's instance masks. `snow_eval
// tracking` scores snow_run's object identities (per-point labels) against ground-truth labels.
// `snow_eval crispness` measures, without ground truth, how sharp the map aggregated with a
// trajectory's poses is. `snow_eval boxes` scores snow_run's objects against 3D box annotations.
// `snow_eval placement` measures where snow_run's 4DSG window holds its objects, against the run's
// final poses and the ground-truth instances.
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <string>
#include <utility>
#include <vector>

#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "common/cli.hpp"
#include "common/staged_outputs.hpp"
#include "common/segmenter_options.hpp"
#include "snow/atomic_file.hpp"
#include "snow/config_io.hpp"
#include "snow/pipeline.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "snow/segmentation_eval.hpp"
#include "snow/segmenter_factory.hpp"
#include "snow/synth.hpp"
#include "snow/trajectory_eval.hpp"
#include "snow/viz.hpp"
#include "boxes.hpp"
#include "crispness.hpp"
#include "placement.hpp"
#include "poses.hpp"
#include "tracking.hpp"

namespace {

// Per evaluated frame and camera with masks: the segmenter's masks tinted by instance id (libsnow's
// palette, ids at the mask centres) and the ground-truth outline of each prompted instance in
// white. Encoded in memory; written only after everything succeeded.
std::vector<std::pair<std::string, std::vector<unsigned char>>> segmentation_overlays(
    const snow::SynthScene& scene, const snow::SegmentationEvalResult& r) {
  std::vector<std::pair<std::string, std::vector<unsigned char>>> out;
  std::size_t k = 0;
  while (k < r.masks.size()) {
    const std::size_t frame = r.masks[k].frame;
    const snow::SynthFrame f = snow::render_frame(scene, frame);
    while (k < r.masks.size() && r.masks[k].frame == frame) {
      const std::size_t cam = r.masks[k].camera_index;
      std::vector<snow::OverlayObject> objects;
      std::vector<std::uint16_t> instances;
      for (; k < r.masks.size() && r.masks[k].frame == frame && r.masks[k].camera_index == cam; ++k) {
        objects.push_back({r.masks[k].instance_id, r.masks[k].mask, nullptr});
        instances.push_back(r.masks[k].instance_id);
      }
      cv::Mat3b picture = snow::render_overlay(f.images[cam], objects);
      for (const std::uint16_t id : instances) {
        cv::Mat1b gt;
        gt = f.masks[cam] == id;
        std::vector<std::vector<cv::Point>> contours;
        cv::findContours(gt, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_NONE);
        cv::drawContours(picture, contours, -1, cv::Scalar(255, 255, 255), 1);
      }
      std::vector<unsigned char> png;
      if (!cv::imencode(".png", picture, png)) throw snow::Error("cannot encode an overlay");
      char name[96];
      std::snprintf(name, sizeof name, "%06zu_%s.png", frame, scene.cameras()[cam].name.c_str());
      out.emplace_back(name, std::move(png));
    }
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  return snow::app::run_main("snow_eval", [&]() -> int {
    CLI::App app{"Evaluation tools."};
    app.require_subcommand(1);
    CLI::App* odo = app.add_subcommand("odometry", "score an estimated trajectory against ground truth");
    std::string gt_file;
    std::string est_file;
    std::string calib_file;
    std::string gt_frame = "lidar";
    std::string est_frame = "lidar";
    std::string json_file;
    std::size_t from = 0;
    std::optional<std::size_t> to;
    odo->add_option("--gt", gt_file, "ground-truth poses (KITTI or TUM format)")->required();
    odo->add_option("--est", est_file, "estimated poses (KITTI or TUM format)")->required();
    odo->add_option("--calib", calib_file, "KITTI calib.txt whose Tr relates camera and LiDAR frames");
    odo->add_option("--gt-frame", gt_frame, "frame of the ground truth: camera (KITTI GT) or lidar")
        ->check(CLI::IsMember({"camera", "lidar"}))
        ->capture_default_str();
    odo->add_option("--est-frame", est_frame, "frame of the estimate: lidar or camera")
        ->check(CLI::IsMember({"camera", "lidar"}))
        ->capture_default_str();
    odo->add_option("--json", json_file, "also write the metrics as JSON");
    odo->add_option("--from", from, "first frame evaluated; both trajectories are re-anchored there");
    odo->add_option("--to", to, "last frame evaluated (inclusive)");

    CLI::App* seg = app.add_subcommand(
        "segmentation", "mask IoU of a segmenter against the synthetic sequence's ground-truth masks");
    std::string preset = "urban";
    int cameras = 1;
    std::uint64_t seed = 0;
    double image_scale = 1.0;
    std::vector<std::size_t> frames{0, 10, 20, 30, 40};
    bool raw_points = false;
    std::string proposals = "gt";
    std::string pipeline_config;
    std::string seg_json;
    std::string overlay_dir;
    snow::SegmenterConfig seg_config;
    seg->add_option("--preset", preset, "synthetic scene (urban, loop)")
        ->check(CLI::IsMember({"urban", "loop"}))
        ->capture_default_str();
    seg->add_option("--cameras", cameras, "1: front camera 1242x375; 6: ring of 800x450")
        ->check(CLI::IsMember({1, 6}))
        ->capture_default_str();
    seg->add_option("--seed", seed, "generator seed")->capture_default_str();
    seg->add_option("--image-scale", image_scale, "scales the camera resolution")
        ->check(CLI::Range(0.1, 4.0))
        ->capture_default_str();
    seg->add_option("--frames", frames, "frame indices evaluated")->delimiter(',')->capture_default_str();
    seg->add_option("--proposals", proposals,
                    "clusters: gt (one per ground-truth instance) or hdbscan (the pipeline's stage 1)")
        ->check(CLI::IsMember({"gt", "hdbscan"}))
        ->capture_default_str();
    seg->add_option("--config", pipeline_config,
                    "pipeline config JSON whose cluster and segmentation sections are used (docs/config.md)");
    seg->add_flag("--raw-points", raw_points,
                  "project the points as measured (no ego-motion compensation), as snow_run does");
    seg->add_option("--json", seg_json, "also write the summary and every mask's score as JSON");
    seg->add_option("--overlay", overlay_dir,
                    "write one picture per frame and camera: masks tinted, ground truth outlined in white");
    snow::app::add_segmenter_options(*seg, seg_config);

    snow::app::TrackingEvalOptions tracking_options;
    CLI::App* tracking = snow::app::add_tracking_subcommand(app, tracking_options);
    snow::app::CrispnessEvalOptions crispness_options;
    CLI::App* crispness = snow::app::add_crispness_subcommand(app, crispness_options);
    snow::app::BoxEvalOptions boxes_options;
    CLI::App* boxes = snow::app::add_boxes_subcommand(app, boxes_options);
    snow::app::PlacementEvalOptions placement_options;
    CLI::App* placement = snow::app::add_placement_subcommand(app, placement_options);

    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }

    if (tracking->parsed()) return snow::app::run_tracking_eval(tracking_options);
    if (crispness->parsed()) return snow::app::run_crispness_eval(crispness_options);
    if (boxes->parsed()) return snow::app::run_boxes_eval(boxes_options);
    if (placement->parsed()) return snow::app::run_placement_eval(placement_options);
    if (seg->parsed()) {
      snow::SynthConfig synth;
      synth.preset = snow::parse_synth_preset(preset);
      synth.num_cameras = cameras;
      synth.seed = seed;
      synth.image_scale = image_scale;
      const snow::SynthScene scene(synth);
      for (const std::size_t f : frames) {
        if (f >= scene.num_frames()) {
          throw std::invalid_argument("--frames: frame " + std::to_string(f) + " outside 0.." +
                                      std::to_string(scene.num_frames() - 1));
        }
      }
      std::error_code ec;
      if (!overlay_dir.empty() && std::filesystem::exists(overlay_dir, ec) &&
          !std::filesystem::is_directory(overlay_dir, ec)) {
        throw snow::IoError(overlay_dir + ": --overlay: exists and is not a folder");
      }
      const std::unique_ptr<snow::Segmenter> segmenter = snow::make_segmenter(seg_config);
      snow::SegmentationEvalConfig eval_config;
      if (!pipeline_config.empty()) {
        const snow::PipelineConfig pc = snow::load_pipeline_config(std::filesystem::path(pipeline_config));
        eval_config.cluster = pc.cluster;
        eval_config.segmentation = pc.segmentation;
      } else {
        eval_config.cluster = snow::PipelineConfig{}.cluster;
      }
      eval_config.proposals = proposals == "hdbscan" ? snow::EvalProposals::kHdbscan : snow::EvalProposals::kGroundTruth;
      eval_config.compensate_ego_motion = !raw_points;
      eval_config.keep_masks = !overlay_dir.empty();
      const snow::SegmentationEvalResult r =
          snow::evaluate_segmentation(scene, frames, *segmenter, eval_config);
      // Everything is staged and moved into place together: a failure leaves no pictures.
      snow::app::StagedOutputs staged;
      if (!overlay_dir.empty()) {
        for (const auto& [name, png] : segmentation_overlays(scene, r)) {
          snow::write_file_atomic(staged.stage(std::filesystem::path(overlay_dir) / name), png);
        }
      }
      if (!seg_json.empty()) snow::write_file_atomic(staged.stage(seg_json), r.to_json());
      staged.commit();
      std::cout << "segmenter " << seg_config.backend << ", " << preset << " preset, " << cameras
                << " camera(s), image scale " << image_scale << ", " << proposals << " proposals\n"
                << r.report();
      return snow::app::kExitOk;
    }

    std::vector<Eigen::Isometry3d> gt = snow::app::read_poses_kitti_or_tum(gt_file);
    std::vector<Eigen::Isometry3d> est = snow::app::read_poses_kitti_or_tum(est_file);
    if (gt_frame != est_frame) {
      // The evaluation runs in the ground truth's frame (KITTI: camera 0, as the devkit does).
      if (calib_file.empty()) {
        throw std::invalid_argument("--gt-frame " + gt_frame + " and --est-frame " + est_frame +
                                    " differ: --calib is needed for Tr");
      }
      const snow::KittiCalib calib = snow::read_kitti_calib(calib_file);
      const std::vector<double> tr = calib.at({"Tr", "Tr_velo_to_cam", "Tr_velo_cam"}, 12);
      Eigen::Isometry3d T_cam_lidar = Eigen::Isometry3d::Identity();
      for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 4; ++c) T_cam_lidar.matrix()(r, c) = tr[static_cast<std::size_t>(4 * r + c)];
      }
      const Eigen::Matrix3d R = T_cam_lidar.linear();
      if (!(R.transpose() * R).isIdentity(1e-4) || R.determinant() < 0) {
        throw snow::IoError(calib_file + ": Tr is not a rigid transform");
      }
      est = snow::change_pose_frame(est, est_frame == "lidar" ? T_cam_lidar : T_cam_lidar.inverse());
    }
    if (est.size() > gt.size()) {
      throw snow::IoError(est_file + ": " + std::to_string(est.size()) + " poses but " + gt_file +
                          " has only " + std::to_string(gt.size()));
    }
    if (est.size() < gt.size()) {
      std::cerr << "snow_eval: note: evaluating the first " << est.size() << " of " << gt.size()
                << " ground-truth poses\n";
      gt.resize(est.size());
    }
    if (est.empty()) throw snow::IoError(est_file + ": no poses");
    if (from >= est.size() || (to && (*to >= est.size() || *to < from))) {
      throw std::invalid_argument("--from/--to outside frames 0.." + std::to_string(est.size() - 1));
    }
    snow::TrajectoryEvalOptions options;
    options.from_frame = from;
    options.to_frame = to;
    const snow::TrajectoryMetrics m = snow::evaluate_trajectory(gt, est, options);
    if (!json_file.empty()) snow::write_file_atomic(json_file, snow::to_json(m));
    std::cout << m.report();
    return snow::app::kExitOk;
  });
}
