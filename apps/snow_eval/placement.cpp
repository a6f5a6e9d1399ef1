// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_eval placement: where a snow_run output's 4DSG window holds its objects, against the
// points they were made of (under the run's final poses) and against the ground-truth instances.
#include "placement.hpp"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <optional>
#include <stdexcept>
#include <vector>

#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "common/json_text.hpp"
#include "run_labels.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/placement_eval.hpp"

namespace snow::app {
namespace fs = std::filesystem;

namespace {

// The frames a run processed, in processing order (= the lines of its poses_kitti.txt):
// run_report.json per_frame[].frame, or nullopt without a report.
std::optional<std::vector<std::size_t>> processed_frames(const std::string& run) {
  const std::optional<std::vector<RunFrameRecord>> records = read_run_frames(run);
  if (!records) return std::nullopt;
  std::vector<std::size_t> out;
  for (const RunFrameRecord& r : *records) out.push_back(r.frame);
  return out;
}

std::string metrics_json(const PlacementEvalOptions& o, const std::vector<std::size_t>& frames,
                         std::size_t anchor_frame, const PlacementEvalResult& r) {
  const auto round9 = [](double v) { return std::round(v * 1e9) / 1e9; };
  nlohmann::ordered_json j;
  j["schema"] = "libsnow.placement_eval/1";
  j["frames"] = frames;
  j["anchor_frame"] = anchor_frame;
  j["min_share"] = o.min_share;
  j["observations"] = r.observations;
  j["matched"] = r.matched;
  j["no_instance"] = r.no_instance;
  j["below_share"] = r.below_share;
  j["without_points"] = r.without_points;
  j["mean_error_m"] = round9(r.mean_error_m);
  j["max_consistency_m"] = round9(r.max_consistency_m);
  return dump_json(j, 1) + "\n";
}

}  // namespace

CLI::App* add_placement_subcommand(CLI::App& app, PlacementEvalOptions& o) {
  CLI::App* t = app.add_subcommand(
      "placement", "where a snow_run output's 4DSG window holds its objects, against its poses and the ground truth");
  t->add_option("--sequence", o.sequence,
                "sequence folder with ground-truth poses and gt/labels/NNNNNN.label (snow_synth writes them)")
      ->required();
  t->add_option("--run", o.run, "snow_run output folder (4dsg.json, poses_kitti.txt, labels/)")->required();
  t->add_option("--dataloader", o.dataloader, "reader of the sequence")->capture_default_str();
  t->add_option("--min-share", o.min_share,
                "an observation is scored when its majority ground-truth instance holds at least this "
                "share of its points, in (0, 1]")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  t->add_option("--json", o.json, "also write the figures as JSON");
  return t;
}

int run_placement_eval(const PlacementEvalOptions& o) {
  if (!(o.min_share > 0.0)) throw std::invalid_argument("--min-share must be in (0, 1]");
  const fs::path graph_path = fs::path(o.run) / "4dsg.json";
  std::error_code ec;
  if (!fs::exists(graph_path, ec)) throw IoError(graph_path.string() + ": missing (not a finished snow_run output?)");
  const FourDsg graph = read_fourdsg(graph_path);
  const fs::path run_labels = run_labels_folder(o.run);
  auto loader = open_dataloader(o.dataloader, o.sequence);
  const std::vector<Eigen::Isometry3d> gt_poses = loader->ground_truth_poses();
  if (gt_poses.size() != loader->size()) {
    throw IoError(o.sequence + ": no ground-truth poses (" + o.dataloader + " sequence)");
  }

  // Line j of poses_kitti.txt is the j-th processed frame (snow_run --frames A:B starts at A).
  const fs::path poses_path = fs::path(o.run) / "poses_kitti.txt";
  const std::vector<Eigen::Isometry3d> run_poses = read_poses_kitti(poses_path);
  std::vector<std::size_t> processed;
  if (auto from_report = processed_frames(o.run)) {
    processed = std::move(*from_report);
    if (processed.size() != run_poses.size()) {
      throw IoError(poses_path.string() + ": " + std::to_string(run_poses.size()) + " poses for " +
                    std::to_string(processed.size()) + " processed frames in run_report.json");
    }
  } else {
    for (std::size_t k = 0; k < run_poses.size(); ++k) processed.push_back(k);
  }
  if (processed.empty()) throw IoError(poses_path.string() + ": no poses");
  std::vector<std::optional<std::size_t>> pose_line(loader->size());
  for (std::size_t j = 0; j < processed.size(); ++j) {
    if (processed[j] >= loader->size()) {
      throw IoError(poses_path.string() + ": pose of frame " + std::to_string(processed[j]) + " but " +
                    o.sequence + " has " + std::to_string(loader->size()) + " frames");
    }
    pose_line[processed[j]] = j;
  }
  // The run's world frame onto the ground truth's, through the first processed frame.
  const std::size_t anchor = processed.front();
  const Eigen::Isometry3d T_gtworld_world = gt_poses[anchor] * run_poses.front().inverse();

  const std::vector<std::size_t> frames = observed_frames(graph);
  std::vector<PlacementFrame> eval;
  for (const std::size_t k : frames) {
    if (k >= loader->size() || !pose_line[k]) {
      throw IoError(graph_path.string() + ": an observation of frame " + std::to_string(k) + " but " +
                    poses_path.string() + " has no pose of it");
    }
    const fs::path est_path = run_labels / label_file_name(k);
    if (!fs::exists(est_path, ec)) throw IoError(est_path.string() + ": missing labels of frame " + std::to_string(k));
    Frame frame = loader->load(k);
    PlacementFrame f;
    f.frame_index = k;
    f.gt = read_gt_labels(o.sequence, k, frame.cloud.size());
    f.est = read_run_labels(est_path, frame.cloud.size());
    f.xyz = std::move(frame.cloud.xyz);
    f.T_world_lidar = run_poses[*pose_line[k]];
    f.T_gtworld_lidar = gt_poses[k];
    eval.push_back(std::move(f));
  }
  PlacementEvalConfig config;
  config.min_share = o.min_share;
  const PlacementEvalResult r = evaluate_placement(graph, eval, T_gtworld_world, config);
  if (!o.json.empty()) write_file_atomic(o.json, metrics_json(o, frames, anchor, r));
  if (r.observations == 0) {
    std::cout << o.run << ": no observations in the window\n";
    return kExitOk;
  }
  char line[512];
  std::snprintf(line, sizeof line,
                ": window frames %zu..%zu, %zu observations, %zu on ground-truth instances: mean centroid "
                "error %.3f m; largest distance to the centroid under the final poses %.3g m\n",
                r.first_frame, r.last_frame, r.observations, r.matched, r.mean_error_m, r.max_consistency_m);
  std::cout << o.run << line;
  std::snprintf(line, sizeof line,
                "not scored: %zu with no point on a ground-truth instance, %zu whose instance holds less than "
                "%g of their points, %zu without labelled points; world frames related through frame %zu\n",
                r.no_instance, r.below_share, o.min_share, r.without_points, anchor);
  std::cout << line;
  return kExitOk;
}

}  // namespace snow::app
