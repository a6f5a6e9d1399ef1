// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <optional>
#include <string>

#include <CLI/CLI.hpp>

namespace snow::app {

/// Options of `snow_eval crispness`.
struct CrispnessEvalOptions {
  std::string dataloader = "kitti";     ///< reader of the sequence
  std::string sequence;                 ///< sequence id (kitti: 00)
  std::string path;                     ///< dataset folder
  std::string est;                      ///< estimated T_world_lidar poses (KITTI or TUM format)
  std::size_t from = 0;                 ///< first frame aggregated
  std::optional<std::size_t> to;        ///< last frame aggregated (inclusive; default the last pose)
  /// KITTI HDL-64 correction applied to every sweep; default as snow_odometry (0.205 for kitti*).
  std::optional<double> vertical_correction_deg;
  /// Deskew motion as a multiple of each frame's estimated motion; default as snow_odometry
  /// (0 for motion-compensated sequences, else 1).
  std::optional<double> deskew_scale;
  double min_range_m = 3.0;             ///< points nearer are not aggregated
  double max_range_m = 40.0;            ///< nor farther ones
  std::size_t point_stride = 3;         ///< every n-th point of each sweep is aggregated
  double radius_m = 0.3;                ///< neighbourhood radius
  std::string json;                     ///< also write the result as JSON here
};

/// Adds the `crispness` subcommand to `app`, bound to `options`.
CLI::App* add_crispness_subcommand(CLI::App& app, CrispnessEvalOptions& options);

/// Runs `snow_eval crispness`: aggregates the sweeps with the estimated poses and prints
/// `snow::map_crispness` (ground-truth-free registration quality). Returns the exit code.
int run_crispness_eval(const CrispnessEvalOptions& options);

}  // namespace snow::app
