// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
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

}  // namespace snow::app
