// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

namespace snow::app {

/// Options of `snow_eval tracking`.
struct TrackingEvalOptions {
  std::string sequence;                 ///< sequence with ground-truth labels (gt/labels/NNNNNN.label)
  std::string dataloader = "native";    ///< reader of the sequence
  std::string run;                      ///< snow_run output folder (labels/NNNNNN.label)
  double min_iou = 0.5;                 ///< point IoU a match must exceed
  std::size_t min_points = 50;          ///< GT instances with fewer evaluated points are not counted
  std::vector<std::uint16_t> classes;   ///< GT class ids counted (empty: every instance)
  bool all_points = false;              ///< count points no camera sees too (= points "all")
  /// Which points count: "camera" (seen by a camera of the frame), "all", or "auto": all points
  /// in the frames where the run made LiDAR-only objects (its run_report.json says so), the
  /// camera-seen points elsewhere.
  std::string points = "auto";
  std::string json;                     ///< also write the metrics as JSON here
};

/// Adds the `tracking` subcommand to `app`, bound to `options`.
CLI::App* add_tracking_subcommand(CLI::App& app, TrackingEvalOptions& options);

/// Runs `snow_eval tracking`: scores snow_run's per-point instance labels against the sequence's
/// ground-truth labels (`snow::evaluate_tracking_labels`). Returns the exit code.
int run_tracking_eval(const TrackingEvalOptions& options);

}  // namespace snow::app
