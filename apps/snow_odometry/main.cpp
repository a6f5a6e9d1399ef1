// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_odometry: runs LidarOdometry over a recorded sequence and writes one pose per frame.
// With --slam, the KISS-SLAM-style backend (submaps, loop closure, Ceres pose graph) corrects them.
#include <cstdio>
#include <optional>
#include <iostream>
#include <sstream>
#include <set>
#include <string>

#include <CLI/CLI.hpp>

#include "common/cli.hpp"
#include "common/staged_outputs.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "snow/odometry.hpp"
#include "snow/slam.hpp"
#include "snow/trajectory_eval.hpp"

namespace {

std::string diagnostics_line(std::size_t index, const snow::OdometryFrameResult& r) {
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "%zu\t%.6f\t%d\t%d\t%zu\t%zu\t%zu\t%zu\t%.4f\t%d\t%zu\t%.3f\t%.3f\t%.3f\t%.3f\t%.3f"
                "\t%.3f\t%.6g\t%d\t%d\n",
                index, r.stamp_s, r.icp_iterations, r.icp_converged ? 1 : 0, r.num_input_points,
                r.num_source_points, r.num_correspondences, r.num_plane_residuals,
                r.max_correspondence_distance_m, r.deskewed ? 1 : 0, r.map_points,
                r.timings.preprocess_ms, r.timings.downsample_ms, r.timings.deskew_ms,
                r.timings.icp_ms, r.timings.map_update_ms, r.timings.total_ms, r.icp_min_eigenvalue,
                r.icp_degenerate_directions, r.icp_damped_iterations);
  return buf;
}

}  // namespace

int main(int argc, char** argv) {
  return snow::app::run_main("snow_odometry", [&]() -> int {
    CLI::App app{"LiDAR odometry (KISS-style ICP) over a recorded sequence: one pose per frame."};
    std::string dataloader;
    std::string sequence;
    std::string path;
    std::string output;
    std::string config_file;
    std::string format = "kitti";
    std::string frame = "lidar";
    std::string diagnostics;
    int threads = -1;
    bool verbose = false;
    bool slam = false;
    double splitting_distance_m = 100.0;
    std::string names;
    for (const auto& n : snow::dataloader_names()) names += (names.empty() ? "" : ", ") + n;
    app.add_option("--dataloader", dataloader, "reader: " + names)->required();
    app.add_option("--sequence", sequence, "sequence id (kitti: 00)");
    app.add_option("path", path, "dataset root, sequence folder, manifest or cloud folder")->required();
    app.add_option("--output", output, "poses file to write")->required();
    app.add_option("--config", config_file, "JSON object of OdometryConfig fields");
    app.add_option("--format", format, "kitti (12 numbers per line) or tum")
        ->check(CLI::IsMember({"kitti", "tum"}))
        ->capture_default_str();
    app.add_option("--frame", frame, "lidar (T_world_lidar) or camera (first camera, KITTI cam0)")
        ->check(CLI::IsMember({"lidar", "camera"}))
        ->capture_default_str();
    app.add_option("--threads", threads, "worker threads (0 = all); overrides the config")
        ->check(CLI::Range(0, 1024));
    app.add_option("--diagnostics", diagnostics, "per-frame diagnostics table (TSV) to write");
    app.add_flag("--verbose", verbose, "one line per frame on stderr");
    app.add_flag("--slam", slam, "correct the poses with submaps, loop closure and a pose graph");
    app.add_option("--splitting-distance", splitting_distance_m, "--slam: metres per submap")
        ->check(CLI::PositiveNumber)
        ->capture_default_str();
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }
    snow::app::install_stderr_log_sink("snow_odometry", verbose);

    snow::OdometryConfig cfg;
    std::set<std::string> named;  // the fields the config file sets
    if (!config_file.empty()) {
      const std::string config_text = snow::read_file(config_file, 1U << 20);
      cfg = snow::odometry_config_from_json(config_text, config_file);
      named = snow::json_keys(config_text, config_file);
    }
    if (threads >= 0) cfg.num_threads = threads;

    auto loader = snow::open_dataloader(dataloader, path, sequence);
    const snow::SequenceInfo& info = loader->info();
    // What the sequence knows about its sensor (no deskew of motion-compensated sweeps, sweep
    // period and phase, the KITTI HDL-64's elevation correction), unless the config names it.
    snow::apply_sequence_defaults(cfg, info, named);
    snow::validate(cfg);
    Eigen::Isometry3d T_camera_lidar = Eigen::Isometry3d::Identity();
    if (frame == "camera") {
      if (info.cameras.empty()) {
        throw snow::ConfigError("--frame camera: sequence " + info.name + " has no calibrated camera");
      }
      T_camera_lidar = info.cameras.front().T_camera_lidar();
    }

    snow::app::install_interrupt_handler();
    snow::LidarOdometry odometry(cfg);
    std::optional<snow::LidarSlam> slam_backend;
    if (slam) {
      snow::SlamConfig slam_config;
      slam_config.odometry = cfg;
      slam_config.splitting_distance_m = splitting_distance_m;
      slam_backend.emplace(slam_config);
    }
    std::vector<double> stamps;
    std::ostringstream diag;
    diag << "frame\tstamp_s\ticp_iterations\tconverged\tinput_points\tsource_points\t"
            "correspondences\tplane_residuals\tmax_corr_dist_m\tdeskewed\tmap_points\t"
            "preprocess_ms\tdownsample_ms\tdeskew_ms\ticp_ms\tmap_update_ms\ttotal_ms\t"
            "min_eigenvalue\tdegenerate_directions\tdamped_iterations\n";
    double total_ms = 0;
    for (std::size_t i = 0; i < loader->size(); ++i) {
      if (snow::app::interrupted()) {
        std::cerr << "snow_odometry: interrupted after " << i << " frames; nothing written\n";
        return snow::app::kExitInterrupted;
      }
      const snow::Frame f = loader->load(i);
      const auto r = slam_backend ? slam_backend->register_frame(f).odometry : odometry.register_frame(f);
      stamps.push_back(f.stamp_s);
      total_ms += r.timings.total_ms;
      diag << diagnostics_line(i, r);
      if (verbose) std::cerr << "frame " << i << ": " << r.brief_report() << "\n";
    }
    std::vector<Eigen::Isometry3d> poses;
    if (slam_backend) {
      slam_backend->finish();
      poses = slam_backend->poses();
      std::cerr << "snow_odometry: " << slam_backend->submaps().size() << " submaps, "
                << slam_backend->closures().size() << " loop closures\n";
    } else {
      poses = odometry.poses();
    }
    if (frame == "camera") poses = snow::change_pose_frame(poses, T_camera_lidar);
    // Poses and diagnostics appear together or not at all.
    snow::app::StagedOutputs staged;
    if (format == "kitti") {
      snow::write_poses_kitti(staged.stage(output), poses);
    } else {
      snow::write_poses_tum(staged.stage(output), poses, stamps);
    }
    if (!diagnostics.empty()) snow::write_file_atomic(staged.stage(diagnostics), diag.str());
    staged.commit();
    char buf[160];
    std::snprintf(buf, sizeof(buf), "snow_odometry: %zu frames, %.1f ms/frame (%s frame, %s)\n",
                  poses.size(), poses.empty() ? 0.0 : total_ms / static_cast<double>(poses.size()),
                  frame.c_str(), format.c_str());
    std::cerr << buf;
    return snow::app::kExitOk;
  });
}
