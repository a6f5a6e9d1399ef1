// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "run_labels.hpp"

#include <cstdio>
#include <system_error>

#include <nlohmann/json.hpp>

#include "snow/atomic_file.hpp"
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

std::vector<std::uint32_t> read_gt_labels(const std::string& sequence, std::size_t frame, std::size_t points) {
  const std::filesystem::path path = std::filesystem::path(sequence) / "gt" / "labels" / label_file_name(frame);
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw IoError(path.string() + ": missing ground-truth labels for frame " + std::to_string(frame));
  }
  std::vector<std::uint32_t> labels = read_labels(path);
  if (labels.size() != points) {
    throw IoError(path.string() + ": " + std::to_string(labels.size()) + " labels for a scan of " +
                  std::to_string(points) + " points");
  }
  return labels;
}

std::optional<std::vector<RunFrameRecord>> read_run_frames(const std::string& run) {
  const std::filesystem::path path = std::filesystem::path(run) / "run_report.json";
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return std::nullopt;
  nlohmann::json report;
  try {
    report = nlohmann::json::parse(read_file(path));
  } catch (const nlohmann::json::exception& e) {
    throw IoError(path.string() + ": not valid JSON (" + e.what() + ")");
  }
  const auto per_frame = report.find("per_frame");
  if (per_frame == report.end() || !per_frame->is_array()) {
    throw IoError(path.string() + ": per_frame: missing or not an array");
  }
  std::vector<RunFrameRecord> out;
  for (std::size_t i = 0; i < per_frame->size(); ++i) {
    const nlohmann::json& f = (*per_frame)[i];
    const auto frame = f.find("frame");
    if (frame == f.end() || !frame->is_number_unsigned()) {
      throw IoError(path.string() + ": per_frame[" + std::to_string(i) + "]: needs an unsigned \"frame\"");
    }
    RunFrameRecord r;
    r.frame = frame->get<std::size_t>();
    if (const auto lidar_only = f.find("lidar_only_objects"); lidar_only != f.end()) {
      if (!lidar_only->is_boolean()) {
        throw IoError(path.string() + ": per_frame[" + std::to_string(i) + "].lidar_only_objects: not a boolean");
      }
      r.lidar_only_objects = lidar_only->get<bool>();
    }
    out.push_back(r);
  }
  return out;
}

}  // namespace snow::app
