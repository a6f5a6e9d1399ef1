// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <string>

#include <CLI/CLI.hpp>

namespace snow::app {

/// Options of `snow_eval boxes`.
struct BoxEvalOptions {
  std::string info;             ///< nuScenes info JSON with `instances` (boxes) and the sensor data
  std::string run;              ///< snow_run output folder (labels/NNNNNN.label, 4dsg.json)
  std::size_t min_points = 20;  ///< boxes with fewer points seen by a camera are don't-care
  double min_iou = 0.5;         ///< point IoU a match must exceed
  std::string json;             ///< also write the metrics as JSON here
};

/// Adds the `boxes` subcommand to `app`, bound to `options`.
CLI::App* add_boxes_subcommand(CLI::App& app, BoxEvalOptions& options);

/// Runs `snow_eval boxes`: scores snow_run's per-point object labels against the info file's 3D
/// box annotations (`snow::evaluate_boxes`). Returns the exit code.
int run_boxes_eval(const BoxEvalOptions& options);

}  // namespace snow::app
