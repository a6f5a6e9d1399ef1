// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_eval boxes: the pipeline's objects (per-point labels of a snow_run output) against the
// human 3D boxes of a nuScenes info file.
#include "boxes.hpp"

#include <cmath>
#include <filesystem>
#include <iostream>
#include <set>

#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "common/json_text.hpp"
#include "run_labels.hpp"
#include "snow/atomic_file.hpp"
#include "snow/box_eval.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/projection.hpp"

namespace snow::app {
namespace fs = std::filesystem;

namespace {

std::string metrics_json(const BoxEvalOptions& o, const std::vector<std::size_t>& frames, const BoxEvalResult& r) {
  const auto round6 = [](double v) { return std::round(v * 1e6) / 1e6; };
  nlohmann::ordered_json j;
  j["schema"] = "libsnow.box_eval/1";
  j["frames"] = frames;
  j["min_iou"] = o.min_iou;
  j["min_points"] = o.min_points;
  j["points"] = "seen by a camera";
  j["care_boxes"] = r.care_boxes;
  j["matched_boxes"] = r.matched_boxes;
  j["recall"] = round6(r.recall);
  j["mean_iou"] = round6(r.mean_iou);
  nlohmann::ordered_json classes = nlohmann::ordered_json::array();
  for (const ClassRecall& c : r.per_class) {
    classes.push_back({{"class_id", c.class_id},
                       {"name", c.name},
                       {"boxes", c.boxes},
                       {"matched", c.matched},
                       {"recall", round6(c.recall)},
                       {"mean_iou", round6(c.mean_iou)}});
  }
  j["per_class"] = classes;
  const ObjectComposition& oc = r.objects;
  j["objects"] = {{"objects", oc.objects},
                  {"matched", oc.matched},
                  {"matched_dont_care", oc.matched_dont_care},
                  {"unmatched", oc.unmatched},
                  {"fragments", oc.fragments},
                  {"fragments_mostly_inside", oc.fragments_mostly_inside},
                  {"unannotated", oc.unannotated}};
  const CrossCameraStats& cc = r.cross_camera;
  nlohmann::ordered_json cross;
  if (cc.objects_known) {
    cross["objects_multi_camera"] = cc.objects_multi_camera;
    cross["objects_multi_camera_matched"] = cc.objects_multi_camera_matched;
  } else {
    cross["objects_multi_camera"] = nullptr;
    cross["objects_multi_camera_matched"] = nullptr;
  }
  cross["boxes_multi_camera"] = cc.boxes_multi_camera;
  cross["boxes_multi_camera_matched"] = cc.boxes_multi_camera_matched;
  j["cross_camera"] = cross;
  nlohmann::ordered_json boxes = nlohmann::ordered_json::array();
  for (const BoxScore& b : r.boxes) {
    boxes.push_back({{"frame", b.frame},
                     {"index", b.index},
                     {"class_id", b.class_id},
                     {"name", b.class_name},
                     {"care", b.care},
                     {"points", b.points},
                     {"counted_points", b.counted_points},
                     {"annotated_points", b.annotated_points},
                     {"cameras", b.cameras},
                     {"objects", b.objects},
                     {"best_object", b.best_object},
                     {"best_iou", round6(b.best_iou)},
                     {"best_object_boxes", b.best_object_boxes},
                     {"matched", b.matched}});
  }
  j["boxes"] = boxes;
  return dump_json(j, 1) + "\n";
}

}  // namespace

CLI::App* add_boxes_subcommand(CLI::App& app, BoxEvalOptions& o) {
  CLI::App* t = app.add_subcommand("boxes", "objects of a snow_run output against the 3D box annotations of a nuScenes info file");
  t->add_option("--info", o.info, "nuScenes info JSON (mmdetection3d layout) with data_list[*].instances")->required();
  t->add_option("--run", o.run, "snow_run output folder (its labels/NNNNNN.label are scored)")->required();
  t->add_option("--min-points", o.min_points,
                "boxes with fewer LiDAR points seen by a camera are don't-care")
      ->capture_default_str();
  t->add_option("--min-iou", o.min_iou, "point IoU a match must exceed, in [0.5, 1)")
      ->check(CLI::Range(0.5, 0.999999))
      ->capture_default_str();
  t->add_option("--json", o.json, "also write the metrics and every box's score as JSON");
  return t;
}

int run_boxes_eval(const BoxEvalOptions& o) {
  const fs::path run_labels = run_labels_folder(o.run);
  std::error_code ec;
  // A folder stands for its info.json, as for `--dataloader nuscenes_info`.
  const fs::path info = fs::is_directory(o.info, ec) ? fs::path(o.info) / "info.json" : fs::path(o.info);
  const std::vector<std::vector<AnnotatedBox>> boxes = read_info_boxes(info);
  auto loader = open_dataloader("nuscenes_info", info);
  if (boxes.size() != loader->size()) {
    throw IoError(info.string() + ": " + std::to_string(boxes.size()) + " annotated samples but " +
                  std::to_string(loader->size()) + " frames");
  }
  // Object views from the 4DSG (its window: the last frames of the run); absent: unknown.
  const fs::path graph_path = fs::path(o.run) / "4dsg.json";
  std::optional<FourDsg> graph;
  if (fs::exists(graph_path, ec)) graph = read_fourdsg(graph_path);

  std::vector<std::size_t> frames;
  std::vector<BoxEvalFrame> eval;
  for (std::size_t k = 0; k < loader->size(); ++k) {
    const fs::path est_path = run_labels / label_file_name(k);
    if (!fs::exists(est_path, ec)) continue;
    Frame frame = loader->load(k);
    BoxEvalFrame f;
    f.frame = k;
    f.labels = read_run_labels(est_path, frame.cloud.size());
    const std::vector<PinholeCamera> cameras = loader->cameras_for_frame(k);
    if (cameras.size() > 32) throw IoError(info.string() + ": more than 32 cameras");
    f.camera_mask.assign(frame.cloud.size(), 0);
    for (std::size_t c = 0; c < cameras.size(); ++c) {
      for (const std::size_t i : project_cloud(frame.cloud, cameras[c]).visible) f.camera_mask[i] |= 1U << c;
    }
    if (graph) {
      for (const ObjectTrack& t : graph->objects) {
        const StepToken* obs = t.find_observation(k);
        if (obs == nullptr) continue;
        std::set<std::string> names;
        for (const StepView& v : obs->views) names.insert(v.camera);
        f.object_cameras.push_back({static_cast<std::uint32_t>(t.id), names.size()});
      }
    }
    f.xyz = std::move(frame.cloud.xyz);
    f.boxes = boxes[k];
    frames.push_back(k);
    eval.push_back(std::move(f));
  }
  if (frames.empty()) throw IoError(run_labels.string() + ": no label file matches a frame of " + info.string());
  BoxEvalConfig config;
  config.min_iou = o.min_iou;
  config.min_points = o.min_points;
  const BoxEvalResult r = evaluate_boxes(eval, config);
  if (!o.json.empty()) write_file_atomic(o.json, metrics_json(o, frames, r));
  std::cout << frames.size() << " frame(s) of " << info.string() << "\n" << r.report();
  return kExitOk;
}

}  // namespace snow::app
