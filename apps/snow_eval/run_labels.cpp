// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "run_labels.hpp"

#include <cstdio>
#include <system_error>

#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow::app {

std::filesystem::path run_labels_folder(const std::string& run) {
  const std::filesystem::path folder = std::filesystem::path(run) / "labels";
  std::error_code ec;
  if (!std::filesystem::is_directory(folder, ec)) {
    throw IoError(folder.string() + ": no such folder (a snow_run output?)");
  }
  return folder;
}

std::string label_file_name(std::size_t frame) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%06zu.label", frame);
  return buf;
}

std::vector<std::uint32_t> read_run_labels(const std::filesystem::path& path, std::size_t points) {
  std::vector<std::uint32_t> labels = read_labels(path);
  if (labels.size() != points) {
    throw IoError(path.string() + ": " + std::to_string(labels.size()) + " labels for a scan of " +
                  std::to_string(points) + " points (another sequence's output?)");
  }
  return labels;
}

}  // namespace snow::app
