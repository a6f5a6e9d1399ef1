// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_run: the SNOW pipeline over a recorded sequence → 4dsg.json, poses, labels, report, pictures.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <future>
#include <iostream>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include <unistd.h>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include "common/cli.hpp"
#include "common/prior_map.hpp"
#include "common/segmenter_options.hpp"
#include "run_outputs.hpp"
#include "snow/atomic_file.hpp"
#include "snow/config_io.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "snow/pipeline.hpp"
#include "snow/synth.hpp"

namespace fs = std::filesystem;

namespace {

// The odometry.<key> names that the config file (already validated) or an override sets.
std::set<std::string> named_odometry_keys(const std::string& config_path, const std::vector<std::string>& sets) {
  std::set<std::string> keys;
  const std::string prefix = "odometry.";
  for (const std::string& s : sets) {
    const std::size_t eq = s.find('=');
    if (s.rfind(prefix, 0) == 0 && eq != std::string::npos) keys.insert(s.substr(prefix.size(), eq - prefix.size()));
  }
  if (config_path.empty()) return keys;
  const nlohmann::json j = nlohmann::json::parse(snow::read_file(config_path), nullptr, false);
  if (j.is_object() && j.contains("odometry") && j["odometry"].is_object()) {
    for (const auto& item : j["odometry"].items()) keys.insert(item.key());
  }
  return keys;
}

struct FrameRange {
  std::size_t begin = 0;
  std::optional<std::size_t> end;  // exclusive
};

// "A:B" (B exclusive), "A:", ":B" or "A" (a single frame).
FrameRange parse_frames(const std::string& text) {
  FrameRange r;
  const auto colon = text.find(':');
  const auto parse = [&](const std::string& s) -> std::size_t {
    std::size_t pos = 0;
    unsigned long long v = 0;
    try {
      v = std::stoull(s, &pos);
    } catch (const std::exception&) {
      pos = 0;
    }
    if (s.empty() || pos != s.size() || s[0] == '-') {
      throw std::invalid_argument("--frames: \"" + text + "\" is not A:B with frame numbers");
    }
    return static_cast<std::size_t>(v);
  };
  if (colon == std::string::npos) {
    r.begin = parse(text);
    r.end = r.begin + 1;
    return r;
  }
  const std::string a = text.substr(0, colon);
  const std::string b = text.substr(colon + 1);
  if (!a.empty()) r.begin = parse(a);
  if (!b.empty()) r.end = parse(b);
  if (r.end && *r.end <= r.begin) throw std::invalid_argument("--frames: empty range \"" + text + "\"");
  return r;
}

}  // namespace

/// Exit code of a --prior-map run in which no frame was localised (nothing is written).
constexpr int kExitNotLocalised = 4;

int main(int argc, char** argv) {
  return snow::app::run_main("snow_run", [&]() -> int {
    CLI::App app{"snow_run: SNOW 4D scene graphs from a recorded LiDAR + camera sequence"};
    std::string dataloader;
    std::string sequence;
    std::string data_path;
    std::string output;
    std::string config_path;
    std::vector<std::string> sets;
    std::string frames_text;
    bool demo = false;
    bool every_frame = false;
    bool verbose = false;
    bool quiet = false;
    bool print_config = false;
    std::string question = "Which objects are moving, and which is closest to the ego vehicle?";
    std::string prior_map_path;
    std::string initial_pose_text;
    snow::SegmenterConfig cli_segmenter;  // for --help; re-parsed below onto the loaded config
    app.add_flag("--demo", demo, "run on the embedded synthetic default (generated under OUT/sequence if missing)");
    app.add_option("--dataloader", dataloader, "kitti | kitti_tracking | nuscenes_info | native | cloud");
    app.add_option("--sequence", sequence, "sequence id (kitti: 00, kitti_tracking: 0000)");
    app.add_option("data", data_path, "dataset root (or manifest / info file)");
    app.add_option("--output,-o", output, "output folder");
    app.add_option("--config", config_path, "pipeline config JSON (configs/default.json, kitti.json, nuscenes.json)");
    app.add_option("--set", sets, "override a config key: --set cluster.hdbscan.min_cluster_size=15");
    app.add_option("--frames", frames_text, "frame range A:B (B exclusive), A:, :B or A");
    app.add_flag("--every-frame", every_frame, "also write each frame's 4DSG window to OUT/frames/");
    app.add_option("--question", question, "question for the demo prompt written to OUT/prompt.txt");
    app.add_flag("--verbose,-v", verbose, "log library diagnostics to stderr");
    app.add_flag("--quiet,-q", quiet, "no progress line");
    app.add_flag("--print-config", print_config, "print the resolved config (all keys) and exit");
    auto* prior_opt = app.add_option("--prior-map", prior_map_path,
                                     "localise in this fixed map (e.g. a snow_odometry --map PLY): the 4DSG's "
                                     "world frame is the map's (pose_source odometry)");
    app.add_option("--initial-pose", initial_pose_text,
                   "--prior-map: guess of the first frame's pose in the map, \"x y z roll pitch yaw\" (m, deg) "
                   "or 12 KITTI numbers; default identity (a start anywhere is found)")
        ->needs(prior_opt);
    snow::app::add_segmenter_options(app, cli_segmenter);
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }
    if (!print_config && output.empty()) {
      std::cerr << "snow_run: --output is required\n";
      return snow::app::kExitUsage;
    }
    if (!print_config && demo == !dataloader.empty()) {
      std::cerr << "snow_run: give either --demo or --dataloader NAME DATA\n";
      return snow::app::kExitUsage;
    }
    if (!print_config && !demo && data_path.empty()) {
      std::cerr << "snow_run: --dataloader needs the dataset path\n";
      return snow::app::kExitUsage;
    }
    Eigen::Isometry3d T_map_lidar0 = Eigen::Isometry3d::Identity();
    if (!initial_pose_text.empty()) {
      const std::string error = snow::app::parse_initial_pose(initial_pose_text, T_map_lidar0);
      if (!error.empty()) {
        std::cerr << "snow_run: " << error << "\n";
        return snow::app::kExitUsage;
      }
    }
    snow::app::install_stderr_log_sink("snow_run", verbose);
    snow::app::install_interrupt_handler();

    // Config: file, then --set overrides, then the segmenter command-line options.
    snow::PipelineConfig config = snow::load_pipeline_config(
        config_path.empty() ? std::optional<fs::path>{} : std::optional<fs::path>{config_path}, sets);
    {
      CLI::App seg_app;
      seg_app.allow_extras();
      snow::app::add_segmenter_options(seg_app, config.segmenter);
      seg_app.parse(argc, argv);
    }
    snow::validate(config);
    if (print_config) {
      std::cout << snow::pipeline_config_to_json(config) << '\n';
      return snow::app::kExitOk;
    }
    config.keep_masks = true;

    const fs::path out_dir = output;
    if (demo) {
      data_path = (out_dir / "sequence").string();
      dataloader = "native";
      if (!fs::exists(fs::path(data_path) / "sequence.json")) {
        if (!quiet) std::cerr << "snow_run: generating the synthetic default sequence in " << data_path << '\n';
        snow::SynthConfig synth;
        (void)snow::generate_sequence(synth, data_path);
      }
    }
    auto loader = snow::open_dataloader(dataloader, data_path, sequence);
    const snow::SequenceInfo info = loader->info();
    // Sweeps the provider already motion-compensated (the KITTI odometry release) are not
    // deskewed again, and azimuth deskew times span the sensor's revolution (0.05 s for the
    // 2 Hz nuScenes keyframes) with the sequence's phase (nuScenes stamps the sweep's end),
    // unless the config file or a --set names those keys.
    snow::apply_sequence_defaults(config.odometry, info, named_odometry_keys(config_path, sets));
    const FrameRange range = frames_text.empty() ? FrameRange{} : parse_frames(frames_text);
    const std::size_t end = std::min(range.end.value_or(info.num_frames), info.num_frames);
    if (range.begin >= end) {
      throw snow::ConfigError("--frames " + frames_text + ": the sequence has " +
                              std::to_string(info.num_frames) + " frames");
    }

    snow::app::RunOutputs outputs(out_dir, info, config, every_frame, argc, argv);
    snow::Pipeline pipeline(info, config);
    if (!prior_map_path.empty()) pipeline.set_prior_map(snow::app::read_prior_map(prior_map_path), T_map_lidar0);
    std::size_t localised = 0;  // with --prior-map
    const auto start = std::chrono::steady_clock::now();
    std::size_t done = 0;
    const std::size_t total = end - range.begin;
    const bool progress_on_tty = isatty(fileno(stderr)) == 1;
    const std::size_t progress_step = std::max<std::size_t>(1, (total + 9) / 10);
    bool stopped = false;
    // The next frame is read and decoded on a second thread while this one is processed (the
    // loader is only ever used by one thread at a time; errors surface at get()).
    const auto load_async = [&](std::size_t index) {
      return std::async(std::launch::async, [&loader, index] { return loader->load(index); });
    };
    std::future<snow::Frame> next = load_async(range.begin);
    for (std::size_t i = range.begin; i < end; ++i) {
      if (snow::app::interrupted()) {
        stopped = true;
        break;
      }
      const snow::Frame frame = next.get();
      if (i + 1 < end) next = load_async(i + 1);
      if (i == range.begin && snow::cameras_with_images(info, frame).empty()) {  // even with --quiet
        std::cerr << "snow_run: " << info.name << " has no camera images (frame " << i << "): "
                  << (config.lidar_only_objects == snow::LidarOnlyObjects::kOff
                          ? "lidar_only_objects is off, so there will be no objects (SNOW confirms every "
                            "object with a camera mask; set lidar_only_objects to auto or on)"
                          : "objects come from LiDAR clusters alone (lidar_only_objects " +
                                std::string(config.lidar_only_objects == snow::LidarOnlyObjects::kOn ? "on"
                                                                                                     : "auto") +
                                ")")
                  << '\n';
      }
      const snow::FrameResult result = pipeline.process(frame);
      if (result.odometry.localisation == snow::LocalisationState::kLocalised) ++localised;
      outputs.add_frame(frame, result, pipeline);
      ++done;
      // On a terminal one line is redrawn per frame; in a log (a pipe or a file) a line is written
      // at every tenth of the run and at the end.
      if (!quiet && (progress_on_tty || done == total || done % progress_step == 0)) {
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
        const double fps = static_cast<double>(done) / std::max(elapsed, 1e-9);
        std::fprintf(stderr, "%ssnow_run: frame %zu/%zu  %.2f frames/s  ETA %.0f s  objects %zu%s",
                     progress_on_tty ? "\r" : "", done, total, fps,
                     static_cast<double>(total - done) / std::max(fps, 1e-9), result.object_ids.size(),
                     progress_on_tty ? "   " : "\n");
        std::fflush(stderr);
      }
    }
    if (next.valid()) next.wait();  // an interrupted run still owns the frame being read
    outputs.set_loop_wall_s(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
    if (!quiet && progress_on_tty) std::fputc('\n', stderr);
    if (!prior_map_path.empty() && !stopped) {
      std::cerr << "snow_run: localisation: " << outputs.localisation_summary() << '\n';
      if (localised == 0) {
        // No pose in the map's frame: nothing is written (the outputs remove what they wrote).
        std::cerr << "snow_run: error: no frame was localised in " << prior_map_path
                  << " (the world frame of a 4DSG would be the initial guess's); nothing written\n";
        return kExitNotLocalised;
      }
    }
    if (!stopped) pipeline.finish();  // pose_source slam: last loop search, final corrected poses
    outputs.finish(pipeline, question, stopped);
    if (outputs.capped_frames() > 0) {  // a warning even with --quiet: the graph is incomplete
      std::cerr << "snow_run: warning: " << outputs.capped_frames() << " frame(s) had more objects than "
                << "max_objects_per_frame = " << config.max_objects_per_frame << "; "
                << outputs.capped_proposals() << " cluster proposals and " << outputs.capped_objects()
                << " objects were dropped, smallest first (counts in run_report.json)\n";
    }
    if (!quiet) {
      std::cerr << "snow_run: wrote " << (out_dir / "4dsg.json").string() << " (" << done << " frames"
                << (stopped ? ", interrupted" : "") << ")\n";
    }
    return stopped ? snow::app::kExitInterrupted : snow::app::kExitOk;
  });
}
