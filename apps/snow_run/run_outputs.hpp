// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "snow/pipeline.hpp"
#include "snow/types.hpp"

namespace snow::app {

/// Everything snow_run writes under OUT/: per-frame labels (and windows with --every-frame) as
/// frames finish, and at the end 4dsg.json, poses_kitti.txt, run_report.json, prompt.txt and the
/// pictures under viz/. Every file is written atomically, so an interrupted or failed run never
/// leaves a partial file behind. A run that fails (the object is destroyed before `finish`
/// returned) removes every file it wrote and the folders it created, so bad input never leaves
/// a partial output folder; a `4dsg.json` of an earlier run in OUT is removed up front.
class RunOutputs {
 public:
  RunOutputs(std::filesystem::path out_dir, const SequenceInfo& info, const PipelineConfig& config,
             bool every_frame, int argc, char** argv);
  ~RunOutputs();
  RunOutputs(const RunOutputs&) = delete;
  RunOutputs& operator=(const RunOutputs&) = delete;

  /// Records one processed frame (labels, statistics, pictures' inputs).
  void add_frame(const Frame& frame, const FrameResult& result, const Pipeline& pipeline);

  /// Writes the final outputs. `interrupted` is recorded in the report.
  void finish(const Pipeline& pipeline, const std::string& question, bool interrupted);
  /// Wall-clock time of the frame loop (reading with prefetch, processing, per-frame outputs).
  void set_loop_wall_s(double seconds) { loop_wall_s_ = seconds; }
  /// Frames that hit `max_objects_per_frame`, and the proposals and objects dropped there.
  [[nodiscard]] std::size_t capped_frames() const { return capped_frames_; }
  [[nodiscard]] std::size_t capped_proposals() const { return capped_proposals_; }
  [[nodiscard]] std::size_t capped_objects() const { return capped_objects_; }
  /// With a prior map: "N localised, N outside the map, N lost of N frames (N placed by global
  /// relocalisation)", as run_report.json's `localisation` counts them.
  [[nodiscard]] std::string localisation_summary() const;

 private:
  /// Creates `dir` (and its parents) when missing, remembering what was created.
  void make_dir(const std::filesystem::path& dir);
  /// Writes through `write` and remembers `path` for the cleanup of a failed run.
  template <class Write>
  void track(const std::filesystem::path& path, Write&& write);

  std::filesystem::path out_;
  std::vector<std::filesystem::path> written_;      // files written by this run
  std::vector<std::filesystem::path> created_dirs_;  // folders created by this run, parents first
  bool finished_ = false;
  SequenceInfo info_;
  bool every_frame_ = false;
  nlohmann::json report_;
  StageTimes sum_;
  std::size_t frames_ = 0;
  std::size_t points_ = 0;
  std::size_t objects_ = 0;
  std::size_t clusters_ = 0;
  std::size_t prompts_ = 0;
  std::size_t released_ = 0;
  std::size_t capped_proposals_ = 0;  // over max_objects_per_frame, all frames
  std::size_t capped_objects_ = 0;
  std::size_t capped_frames_ = 0;     // frames that hit max_objects_per_frame
  std::size_t lidar_only_frames_ = 0;       // frames whose effective lidar_only_objects was on
  std::size_t objects_without_views_ = 0;   // objects no camera confirmed, all frames
  std::size_t localisation_counts_[4] = {0, 0, 0, 0};  // per LocalisationState
  std::size_t relocalised_ = 0;             // frames placed by the global relocalisation
  double max_total_s_ = 0;
  double loop_wall_s_ = 0;
  // Newest frame's images and masks, for the overlays and the prompt's set-of-marks keyframe.
  std::size_t last_index_ = 0;
  std::map<std::string, cv::Mat3b> last_images_;
  std::vector<FrameMask> last_masks_;
  nlohmann::json per_frame_ = nlohmann::json::array();
};

}  // namespace snow::app
