// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "run_outputs.hpp"

#include <algorithm>
#include <atomic>
#include <cstdio>
#include <exception>
#include <functional>
#include <thread>
#include <utility>

#include <opencv2/imgcodecs.hpp>

#include "common/json_text.hpp"
#include "snow/atomic_file.hpp"
#include "snow/config_io.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/prompt.hpp"
#include "snow/viz.hpp"

namespace snow::app {
namespace fs = std::filesystem;

namespace {

std::string frame_name(std::size_t index, const char* ext) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%06zu%s", index, ext);
  return buf;
}

std::vector<unsigned char> encode_png(const fs::path& path, const cv::Mat& image) {
  std::vector<unsigned char> bytes;
  if (!cv::imencode(".png", image, bytes)) throw IoError(path.string() + ": PNG encoding failed");
  return bytes;
}

// Draws and encodes the pictures on up to hardware_concurrency threads (each task fills its own
// slot); the first failure, in task order, is rethrown after all threads joined.
std::vector<std::vector<unsigned char>> encode_pngs(const std::vector<fs::path>& paths,
                                                    const std::vector<std::function<cv::Mat()>>& draw) {
  std::vector<std::vector<unsigned char>> out(draw.size());
  std::vector<std::exception_ptr> errors(draw.size());
  std::atomic<std::size_t> next{0};
  const auto work = [&] {
    for (std::size_t i = next++; i < draw.size(); i = next++) {
      try {
        out[i] = encode_png(paths[i], draw[i]());
      } catch (...) {
        errors[i] = std::current_exception();
      }
    }
  };
  const std::size_t n = std::min<std::size_t>(draw.size(), std::max(1U, std::thread::hardware_concurrency()));
  std::vector<std::thread> threads;
  for (std::size_t t = 1; t < n; ++t) threads.emplace_back(work);
  work();
  for (std::thread& t : threads) t.join();
  for (const std::exception_ptr& e : errors) {
    if (e) std::rethrow_exception(e);
  }
  return out;
}

nlohmann::json times_json(const StageTimes& t, double scale) {
  return {{"odometry_s", t.odometry_s * scale}, {"projection_s", t.projection_s * scale},
          {"cluster_s", t.cluster_s * scale},   {"segment_s", t.segment_s * scale},
          {"step_s", t.step_s * scale},
          {"track_s", t.track_s * scale},       {"total_s", t.total_s * scale}};
}

}  // namespace

RunOutputs::RunOutputs(fs::path out_dir, const SequenceInfo& info, const PipelineConfig& config,
                       bool every_frame, int argc, char** argv)
    : out_(std::move(out_dir)), info_(info), every_frame_(every_frame) {
  std::error_code ec;
  if (fs::exists(out_, ec) && !fs::is_directory(out_, ec)) {
    throw IoError(out_.string() + ": output path exists and is not a folder");
  }
  make_dir(out_ / "labels");
  // 4dsg.json marks a complete run: an earlier run's must not survive a failure of this one.
  fs::remove(out_ / "4dsg.json", ec);
  nlohmann::json args = nlohmann::json::array();
  for (int i = 0; i < argc; ++i) args.push_back(argv[i]);
  report_["schema"] = "libsnow.run_report/1";
  report_["libsnow_version"] = version();
  report_["command_line"] = std::move(args);
  report_["config"] = nlohmann::json::parse(pipeline_config_to_json(config));
  report_["sequence"] = {{"name", info.name},
                         {"dataloader", info.dataloader},
                         {"num_frames", info.num_frames},
                         {"frame_period_s", info.frame_period_s},
                         {"cameras", nlohmann::json::array()}};
  for (const auto& c : info.cameras) report_["sequence"]["cameras"].push_back(c.name);
}

RunOutputs::~RunOutputs() {
  if (finished_) return;
  std::error_code ec;
  for (const auto& p : written_) fs::remove(p, ec);
  // Children before parents; only folders that are empty now (fs::remove leaves others).
  for (auto it = created_dirs_.rbegin(); it != created_dirs_.rend(); ++it) fs::remove(*it, ec);
}

void RunOutputs::make_dir(const fs::path& dir) {
  std::vector<fs::path> missing;
  std::error_code ec;
  for (fs::path p = dir; !p.empty() && !fs::exists(p, ec); p = p.parent_path()) {
    missing.push_back(p);
    if (p == p.parent_path()) break;
  }
  fs::create_directories(dir, ec);
  if (ec) throw IoError(dir.string() + ": cannot create the output folder: " + ec.message());
  created_dirs_.insert(created_dirs_.end(), missing.rbegin(), missing.rend());
}

template <class Write>
void RunOutputs::track(const fs::path& path, Write&& write) {
  written_.push_back(path);
  write();
}

void RunOutputs::add_frame(const Frame& frame, const FrameResult& r, const Pipeline& pipeline) {
  const fs::path labels = out_ / "labels" / frame_name(r.frame_index, ".label");
  track(labels, [&] { write_labels(labels, r.instance_labels); });
  if (every_frame_) {
    make_dir(out_ / "frames");
    const fs::path window = out_ / "frames" / frame_name(r.frame_index, ".json");
    track(window, [&] { write_fourdsg(window, pipeline.scene_graph()); });
  }
  ++frames_;
  points_ += r.num_points;
  objects_ += r.object_ids.size();
  clusters_ += r.num_clusters;
  prompts_ += r.num_prompts;
  released_ += r.released.size();
  capped_proposals_ += r.num_capped_proposals;
  capped_objects_ += r.num_capped_objects;
  if (r.num_capped_proposals + r.num_capped_objects > 0) ++capped_frames_;
  if (r.lidar_only_objects) ++lidar_only_frames_;
  objects_without_views_ += r.num_objects_without_views;
  ++localisation_counts_[static_cast<int>(r.odometry.localisation)];
  if (r.odometry.relocalised) ++relocalised_;
  sum_ += r.times;
  max_total_s_ = std::max(max_total_s_, r.times.total_s);
  per_frame_.push_back({{"frame", r.frame_index},
                        {"points", r.num_points},
                        {"candidate_points", r.num_candidate_points},
                        {"clusters", r.num_clusters},
                        {"prompts", r.num_prompts},
                        {"objects", r.object_ids.size()},
                        {"objects_without_views", r.num_objects_without_views},
                        {"lidar_only_objects", r.lidar_only_objects},
                        {"unassigned_points", r.num_unassigned},
                        {"refine_rounds", r.refine_rounds},
                        {"released", r.released.size()},
                        {"capped_proposals", r.num_capped_proposals},
                        {"capped_objects", r.num_capped_objects},
                        {"tracks_created", r.tracking.created},
                        {"tracks_continued", r.tracking.continued},
                        {"tracks_reidentified", r.tracking.reidentified},
                        {"odometry_iterations", r.odometry.icp_iterations},
                        {"localisation", to_string(r.odometry.localisation)},
                        {"total_s", r.times.total_s}});
  last_index_ = r.frame_index;
  last_images_.clear();
  for (const auto& im : frame.images) last_images_[im.camera] = im.bgr;
  last_masks_ = r.masks;
}

std::string RunOutputs::localisation_summary() const {
  const auto count = [&](LocalisationState st) { return std::to_string(localisation_counts_[static_cast<int>(st)]); };
  std::string s = count(LocalisationState::kLocalised) + " localised, " + count(LocalisationState::kOutsideMap) +
                  " outside the map, " + count(LocalisationState::kLost) + " lost of " + std::to_string(frames_) +
                  " frames";
  if (relocalised_ > 0) s += " (" + std::to_string(relocalised_) + " placed by global relocalisation)";
  return s;
}

void RunOutputs::finish(const Pipeline& pipeline, const std::string& question, bool interrupted) {
  const FourDsg graph = pipeline.scene_graph();
  // Pictures first: the 4DSG file is the marker of a complete run and is written last.
  make_dir(out_ / "viz");
  // The pictures are independent: each is drawn and PNG-encoded on its own thread into its own
  // slot, then written in a fixed order (bytes do not depend on the thread count).
  std::vector<fs::path> paths{out_ / "viz" / "bev.png"};
  std::vector<std::function<cv::Mat()>> draw{[&] { return cv::Mat(render_bev(graph)); }};
  std::vector<std::vector<OverlayObject>> overlays;
  overlays.reserve(last_images_.size());
  for (const auto& [camera, bgr] : last_images_) {
    std::vector<OverlayObject>& objects = overlays.emplace_back();
    for (const auto& m : last_masks_) {
      if (m.camera != camera) continue;
      OverlayObject o;
      o.id = m.id;
      o.mask = m.mask;
      o.bounds_px = m.bounds_px;
      if (const ObjectTrack* t = graph.find_object(m.id)) {
        if (const StepToken* s = t->find_observation(last_index_)) {
          for (const auto& v : s->views) {
            if (v.camera == camera) o.view = &v;
          }
        }
      }
      objects.push_back(o);
    }
    paths.push_back(out_ / "viz" / (camera + "_" + frame_name(last_index_, ".png")));
    draw.emplace_back([&image = bgr, &objects] { return cv::Mat(render_overlay(image, objects)); });
  }
  const std::vector<std::vector<unsigned char>> pngs = encode_pngs(paths, draw);
  for (std::size_t i = 0; i < paths.size(); ++i) {
    track(paths[i], [&] { write_file_atomic(paths[i], std::span<const unsigned char>(pngs[i].data(), pngs[i].size())); });
  }

  PromptConfig prompt_config;
  const CameraImageLookup lookup = [&](std::size_t frame_index, const std::string& camera) {
    if (frame_index != last_index_) return cv::Mat3b();
    const auto it = last_images_.find(camera);
    return it == last_images_.end() ? cv::Mat3b() : it->second;
  };
  const Prompt prompt = build_prompt(graph, question, prompt_config, lookup);
  track(out_ / "prompt.txt", [&] { write_file_atomic(out_ / "prompt.txt", std::string_view(prompt_text(prompt))); });
  track(out_ / "poses_kitti.txt", [&] { write_poses_kitti(out_ / "poses_kitti.txt", pipeline.poses()); });

  const double mean = frames_ ? 1.0 / static_cast<double>(frames_) : 0.0;
  report_["frames_processed"] = frames_;
  report_["interrupted"] = interrupted;
  report_["frames_per_second"] = sum_.total_s > 0 ? static_cast<double>(frames_) / sum_.total_s : 0.0;
  // End to end: reading (prefetched), processing and the per-frame outputs, without start-up and
  // the final pictures.
  report_["loop_wall_s"] = loop_wall_s_;
  report_["wall_frames_per_second"] = loop_wall_s_ > 0 ? static_cast<double>(frames_) / loop_wall_s_ : 0.0;
  report_["mean_stage_times"] = times_json(sum_, mean);
  report_["total_stage_times"] = times_json(sum_, 1.0);
  report_["max_frame_s"] = max_total_s_;
  report_["counts"] = {{"points", points_},     {"objects", objects_}, {"clusters", clusters_},
                       {"prompts", prompts_},   {"released", released_},
                       {"frames_over_max_objects", capped_frames_},
                       {"capped_proposals", capped_proposals_},
                       {"capped_objects", capped_objects_},
                       {"objects_without_views", objects_without_views_},
                       {"objects_in_window", graph.objects.size()},
                       {"frames_in_window", graph.frames.size()}};
  // The effective lidar_only_objects over the processed frames (auto resolves per frame).
  report_["lidar_only_objects"] = {
      {"config", report_["config"]["lidar_only_objects"]},
      {"effective", lidar_only_frames_ == 0 ? "off" : lidar_only_frames_ == frames_ ? "on" : "mixed"},
      {"frames", lidar_only_frames_}};
  report_["prompt"] = {{"estimated_tokens", prompt.report.estimated_text_tokens}, {"images", prompt.images.size()}};
  const auto count = [&](LocalisationState st) { return localisation_counts_[static_cast<int>(st)]; };
  if (count(LocalisationState::kOff) < frames_) {
    report_["localisation"] = {{"localised", count(LocalisationState::kLocalised)},
                               {"outside_map", count(LocalisationState::kOutsideMap)},
                               {"lost", count(LocalisationState::kLost)},
                               {"relocalised", relocalised_}};
  }
  report_["per_frame"] = per_frame_;
  track(out_ / "run_report.json",
        [&] { write_file_atomic(out_ / "run_report.json", std::string_view(dump_json(report_, 2) + "\n")); });
  write_fourdsg(out_ / "4dsg.json", graph);
  finished_ = true;
}

}  // namespace snow::app
