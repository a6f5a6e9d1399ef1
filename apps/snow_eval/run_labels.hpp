// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace snow::app {

/// The `labels/` folder of a `snow_run` output; IoError when it does not exist.
std::filesystem::path run_labels_folder(const std::string& run);

/// The label file name of a frame, as `snow_run` and `snow_synth` write it: `NNNNNN.label`.
std::string label_file_name(std::size_t frame);

/// Reads a run's per-point labels of one frame and checks that they cover a scan of `points`
/// points (IoError naming the file otherwise: labels of another sequence's run).
std::vector<std::uint32_t> read_run_labels(const std::filesystem::path& path, std::size_t points);

/// The ground-truth labels of one frame of a sequence (`SEQUENCE/gt/labels/NNNNNN.label`, what
/// `snow_synth` writes), checked against a scan of `points` points: IoError naming the file when
/// it is missing or of another size.
std::vector<std::uint32_t> read_gt_labels(const std::string& sequence, std::size_t frame, std::size_t points);

/// One `per_frame` record of a run's `run_report.json`, in processing order.
struct RunFrameRecord {
  std::size_t frame = 0;                    ///< `Frame::index` (line k of poses_kitti.txt is record k)
  std::optional<bool> lidar_only_objects;   ///< whether the run made LiDAR-only objects there
};

/// The `per_frame` records of a run's `run_report.json`, or nullopt when the run has none.
/// IoError naming the file when it is not JSON, lacks `per_frame`, or a record lacks an unsigned
/// `frame` or has a `lidar_only_objects` that is not a boolean.
std::optional<std::vector<RunFrameRecord>> read_run_frames(const std::string& run);

}  // namespace snow::app
