// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <string>

#include <CLI/CLI.hpp>

namespace snow::app {

/// Options of `snow_eval placement`.
struct PlacementEvalOptions {
  std::string sequence;               ///< sequence with ground-truth poses and gt/labels/NNNNNN.label
  std::string dataloader = "native";  ///< reader of the sequence
  std::string run;                    ///< snow_run output folder (4dsg.json, poses_kitti.txt, labels/)
  double min_share = 0.5;             ///< share of an observation's points its GT instance must hold
  std::string json;                   ///< also write the figures as JSON here
};

/// Adds the `placement` subcommand to `app`, bound to `options`.
CLI::App* add_placement_subcommand(CLI::App& app, PlacementEvalOptions& options);

/// Runs `snow_eval placement`: where the run's 4DSG window holds its objects, against their points
/// under the run's final poses and against the ground-truth instances (`snow::evaluate_placement`).
/// Returns the exit code.
int run_placement_eval(const PlacementEvalOptions& options);

}  // namespace snow::app
