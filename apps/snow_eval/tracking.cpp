// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_eval tracking: the 4DSG's object identities against ground truth, through the per-point
// instance labels that snow_run writes beside 4dsg.json.
#include "tracking.hpp"

#include <cmath>
#include <filesystem>
#include <iostream>
#include <optional>
#include <set>
#include <sstream>

#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "common/json_text.hpp"
#include "run_labels.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "snow/projection.hpp"
#include "snow/tracker_eval.hpp"

namespace snow::app {
namespace fs = std::filesystem;

namespace {

// Frames of a run in which snow_run made LiDAR-only objects (run_report.json per_frame[].
// lidar_only_objects): there every point can belong to an object. nullopt without a report.
std::optional<std::set<std::size_t>> lidar_only_frames(const std::string& run) {
  const std::optional<std::vector<RunFrameRecord>> records = read_run_frames(run);
  if (!records) return std::nullopt;
  std::set<std::size_t> out;
  for (std::size_t i = 0; i < records->size(); ++i) {
    const RunFrameRecord& r = (*records)[i];
    if (!r.lidar_only_objects) {
      throw IoError((std::filesystem::path(run) / "run_report.json").string() + ": per_frame[" + std::to_string(i) +
                    "]: needs a boolean \"lidar_only_objects\"");
    }
    if (*r.lidar_only_objects) out.insert(r.frame);
  }
  return out;
}

std::string points_summary(const std::vector<std::size_t>& all_point_frames, std::size_t frames) {
  if (all_point_frames.empty()) return "seen by a camera";
  return all_point_frames.size() == frames ? "all" : "mixed";
}

std::string metrics_json(const TrackingEvalOptions& o, const std::vector<std::size_t>& frames,
                         const std::vector<std::size_t>& all_point_frames, const LabelTrackingMetrics& r) {
  const TrackingMetrics& m = r.mot;
  const auto round6 = [](double v) { return std::round(v * 1e6) / 1e6; };
  nlohmann::ordered_json j;
  j["schema"] = "libsnow.tracking_eval/1";
  j["frames"] = frames;
  j["min_iou"] = o.min_iou;
  j["min_points"] = o.min_points;
  j["classes"] = o.classes;
  j["points"] = points_summary(all_point_frames, frames.size());
  j["all_point_frames"] = all_point_frames;
  j["idf1"] = round6(m.idf1);
  j["idp"] = round6(m.idp);
  j["idr"] = round6(m.idr);
  j["mota"] = round6(m.mota);
  j["motp_m"] = round6(m.motp_m);
  j["mean_iou"] = round6(r.mean_iou);
  j["id_switches"] = m.id_switches;
  j["fragmentations"] = m.fragmentations;
  j["matches"] = m.matches;
  j["misses"] = m.misses;
  j["false_positives"] = m.false_positives;
  j["gt_detections"] = m.gt_detections;
  j["hyp_detections"] = m.hyp_detections;
  j["gt_trajectories"] = m.gt_trajectories;
  j["hyp_trajectories"] = m.hyp_trajectories;
  j["ignored_hypotheses"] = r.ignored_hypotheses;
  return dump_json(j, 1) + "\n";
}

}  // namespace

CLI::App* add_tracking_subcommand(CLI::App& app, TrackingEvalOptions& o) {
  CLI::App* t = app.add_subcommand(
      "tracking", "object identities of a snow_run output against a sequence's ground-truth labels");
  t->add_option("--sequence", o.sequence, "sequence folder with gt/labels/NNNNNN.label (snow_synth writes them)")
      ->required();
  t->add_option("--run", o.run, "snow_run output folder (its labels/NNNNNN.label are scored)")->required();
  t->add_option("--dataloader", o.dataloader, "reader of the sequence")->capture_default_str();
  t->add_option("--min-iou", o.min_iou, "point IoU a match must exceed, in [0.5, 1)")
      ->check(CLI::Range(0.5, 0.999999))
      ->capture_default_str();
  t->add_option("--min-points", o.min_points,
                "ground-truth instances with fewer evaluated points in a frame are not counted there")
      ->capture_default_str();
  t->add_option("--classes", o.classes,
                "SemanticKITTI class ids counted, comma separated (default: every instance)")
      ->delimiter(',');
  t->add_option("--points", o.points,
                "points counted: camera (seen by a camera), all, or auto (all in the frames where the run "
                "made LiDAR-only objects, per its run_report.json; camera elsewhere)")
      ->check(CLI::IsMember({"auto", "camera", "all"}))
      ->capture_default_str();
  t->add_flag("--all-points", o.all_points, "same as --points all");
  t->add_option("--json", o.json, "also write the metrics as JSON");
  return t;
}

int run_tracking_eval(const TrackingEvalOptions& o) {
  const fs::path run_labels = run_labels_folder(o.run);
  std::error_code ec;
  auto loader = open_dataloader(o.dataloader, o.sequence);
  const std::set<std::uint16_t> classes(o.classes.begin(), o.classes.end());
  const std::string points = o.all_points ? "all" : o.points;
  const std::optional<std::set<std::size_t>> lidar_only =
      points == "auto" ? lidar_only_frames(o.run) : std::nullopt;
  std::vector<std::size_t> all_point_frames;

  std::vector<std::size_t> frames;
  std::vector<LabelTrackingFrame> eval;
  for (std::size_t k = 0; k < loader->size(); ++k) {
    const fs::path est_path = run_labels / label_file_name(k);
    if (!fs::exists(est_path, ec)) continue;
    Frame frame = loader->load(k);
    LabelTrackingFrame f;
    f.gt = read_gt_labels(o.sequence, k, frame.cloud.size());
    f.est = read_run_labels(est_path, frame.cloud.size());
    if (!classes.empty()) {
      for (std::uint32_t& l : f.gt) {
        if (!classes.contains(static_cast<std::uint16_t>(l & 0xFFFFU))) l &= 0xFFFFU;  // not counted: stuff
      }
    }
    if (points == "all" || (lidar_only && lidar_only->contains(k))) {
      all_point_frames.push_back(k);
    } else {
      f.evaluated.assign(frame.cloud.size(), false);
      for (const PinholeCamera& cam : loader->cameras_for_frame(k)) {
        for (const std::size_t i : project_cloud(frame.cloud, cam).visible) f.evaluated[i] = true;
      }
    }
    f.xyz = std::move(frame.cloud.xyz);
    frames.push_back(k);
    eval.push_back(std::move(f));
  }
  if (frames.empty()) {
    throw IoError(run_labels.string() + ": no label file matches a frame of " + o.sequence);
  }
  LabelTrackingConfig config;
  config.min_iou = o.min_iou;
  config.min_gt_points = o.min_points;
  const LabelTrackingMetrics r = evaluate_tracking_labels(eval, config);
  if (!o.json.empty()) write_file_atomic(o.json, metrics_json(o, frames, all_point_frames, r));
  std::cout << frames.size() << " frames, ";
  if (all_point_frames.empty()) {
    std::cout << "points seen by a camera";
    if (points == "auto" && !lidar_only) std::cout << " (the run has no run_report.json)";
  } else if (all_point_frames.size() == frames.size()) {
    std::cout << "all points";
  } else {
    std::cout << "all points in " << all_point_frames.size() << " frame(s) with LiDAR-only objects, points seen "
              << "by a camera in the others";
  }
  std::cout
            << ", match: point IoU > " << o.min_iou << ", GT instances with >= " << o.min_points << " points\n"
            << r.mot.brief_report() << "\n"
            << "mean IoU " << r.mean_iou << ", " << r.ignored_hypotheses
            << " don't-care hypotheses (on stuff or uncounted instances)\n";
  return kExitOk;
}

}  // namespace snow::app
