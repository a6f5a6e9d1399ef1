// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_odometry: runs LidarOdometry over a recorded sequence and writes one pose per frame.
// With --slam, the KISS-SLAM-style backend (submaps, loop closure, Ceres pose graph) corrects them.
// --map exports a global map; --prior-map localises in one instead.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <iostream>
#include <sstream>
#include <set>
#include <string>

#include <CLI/CLI.hpp>
#include <opencv2/imgcodecs.hpp>

#include "common/cli.hpp"
#include "common/prior_map.hpp"
#include "common/staged_outputs.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/global_map.hpp"
#include "snow/io.hpp"
#include "snow/odometry.hpp"
#include "snow/slam.hpp"
#include "snow/trajectory_eval.hpp"
#include "snow/viz.hpp"

namespace {

/// Exit code of a --prior-map run in which no frame was localised (nothing is written).
constexpr int kExitNotLocalised = 4;

std::string diagnostics_line(std::size_t index, const snow::OdometryFrameResult& r) {
  char buf[512];
  std::snprintf(buf, sizeof(buf),
                "%zu\t%.6f\t%d\t%d\t%zu\t%zu\t%zu\t%zu\t%.4f\t%d\t%zu\t%.3f\t%.3f\t%.3f\t%.3f\t%.3f"
                "\t%.3f\t%.6g\t%d\t%d\t%s\t%.4f\t%.4f\t%.4f\t%.4f\t%.3f\t%d\t%s\t%.3f\n",
                index, r.stamp_s, r.icp_iterations, r.icp_converged ? 1 : 0, r.num_input_points,
                r.num_source_points, r.num_correspondences, r.num_plane_residuals,
                r.max_correspondence_distance_m, r.deskewed ? 1 : 0, r.map_points,
                r.timings.preprocess_ms, r.timings.downsample_ms, r.timings.deskew_ms,
                r.timings.icp_ms, r.timings.map_update_ms, r.timings.total_ms, r.icp_min_eigenvalue,
                r.icp_degenerate_directions, r.icp_damped_iterations,
                snow::to_string(r.localisation).c_str(), r.map_coverage, r.inlier_rms_m, r.inlier_plane_rms_m,
                r.prior_correction_m, r.prior_correction_deg, r.icp_weak_directions,
                r.relocalised ? "relocalised" : r.relocalisation_tried ? "failed" : "-",
                r.timings.relocalise_ms);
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
    std::string map_path;
    double map_voxel_m = snow::GlobalMapConfig{}.voxel_size_m;
    std::string map_bev_path;
    double map_bev_px_m = snow::CloudBevOptions{}.metres_per_px;
    std::string prior_map_path;
    std::string initial_pose_text;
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
    auto* map_opt = app.add_option("--map", map_path, "global map to write (binary PLY, LiDAR world frame)");
    auto* map_voxel_opt = app.add_option("--map-voxel-m", map_voxel_m,
                                         "--map, --map-bev: one point per voxel of this size, metres")
                              ->check(CLI::PositiveNumber)
                              ->capture_default_str();
    auto* bev_opt = app.add_option("--map-bev", map_bev_path,
                                   "bird's-eye view PNG of the global map (highest point per pixel) with the trajectory");
    app.add_option("--map-bev-px-m", map_bev_px_m, "--map-bev: metres per pixel")
        ->check(CLI::PositiveNumber)
        ->needs(bev_opt)
        ->capture_default_str();
    auto* prior_opt = app.add_option("--prior-map", prior_map_path,
                                     "localise in this fixed map (a cloud file, e.g. a --map PLY)");
    app.add_option("--initial-pose", initial_pose_text,
                   "--prior-map: guess of frame 0's pose in the map, \"x y z roll pitch yaw\" (m, deg) or "
                   "12 KITTI numbers; default identity (a start anywhere is found by the global relocalisation)")
        ->needs(prior_opt);
    prior_opt->excludes("--slam");
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }
    if (map_voxel_opt->count() > 0 && map_opt->count() == 0 && bev_opt->count() == 0) {
      std::cerr << "--map-voxel-m requires --map or --map-bev\n";
      return snow::app::kExitUsage;
    }
    snow::app::install_stderr_log_sink("snow_odometry", verbose);
    Eigen::Isometry3d T_map_lidar0 = Eigen::Isometry3d::Identity();
    if (!initial_pose_text.empty()) {
      const std::string error = snow::app::parse_initial_pose(initial_pose_text, T_map_lidar0);
      if (!error.empty()) {
        std::cerr << "snow_odometry: " << error << "\n";
        return snow::app::kExitUsage;
      }
    }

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
    if (!prior_map_path.empty()) {
      odometry.set_prior_map(snow::app::read_prior_map(prior_map_path), T_map_lidar0);
    }
    std::optional<snow::GlobalMapBuilder> map_builder;
    if (!map_path.empty() || !map_bev_path.empty()) map_builder.emplace(snow::GlobalMapConfig{map_voxel_m});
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
            "min_eigenvalue\tdegenerate_directions\tdamped_iterations\tlocalisation\t"
            "map_coverage\tinlier_rms_m\tinlier_plane_rms_m\tprior_correction_m\tprior_correction_deg\t"
            "weak_directions\trelocalisation\trelocalise_ms\n";
    double total_ms = 0;
    std::vector<snow::LocalisationState> states;
    std::size_t relocalised = 0;
    for (std::size_t i = 0; i < loader->size(); ++i) {
      if (snow::app::interrupted()) {
        std::cerr << "snow_odometry: interrupted after " << i << " frames; nothing written\n";
        return snow::app::kExitInterrupted;
      }
      const snow::Frame f = loader->load(i);
      snow::OdometryFrameResult r;
      if (slam_backend) {
        const snow::SlamFrameResult s = slam_backend->register_frame(f);
        r = s.odometry;
        if (map_builder) map_builder->add_odometry_frame(slam_backend->odometry(), r, s.T_world_lidar);
      } else {
        r = odometry.register_frame(f);
        if (map_builder) map_builder->add_odometry_frame(odometry, r, r.T_world_lidar);
      }
      stamps.push_back(f.stamp_s);
      states.push_back(r.localisation);
      if (r.relocalised) ++relocalised;
      total_ms += r.timings.total_ms;
      diag << diagnostics_line(i, r);
      if (verbose) std::cerr << "frame " << i << ": " << r.brief_report() << "\n";
    }
    if (!prior_map_path.empty()) {
      // Localisation summary; a run in which no frame was localised has no pose in the map
      // frame worth writing: it fails (exit 4) and writes nothing.
      std::size_t counts[4] = {0, 0, 0, 0};
      for (const auto s : states) ++counts[static_cast<int>(s)];
      const std::size_t localised = counts[static_cast<int>(snow::LocalisationState::kLocalised)];
      const std::size_t outside = counts[static_cast<int>(snow::LocalisationState::kOutsideMap)];
      const std::size_t lost = counts[static_cast<int>(snow::LocalisationState::kLost)];
      std::cerr << "snow_odometry: localisation: " << localised << " localised, " << outside
                << " outside the map, " << lost << " lost of " << states.size() << " frames";
      if (relocalised > 0) std::cerr << " (" << relocalised << " placed by global relocalisation)";
      std::cerr << "\n";
      if (!states.empty() && localised == 0) {
        std::cerr << "snow_odometry: error: no frame was localised in " << prior_map_path
                  << " (frame 0: " << snow::to_string(states.front())
                  << (cfg.localisation_relocalise_interval_frames > 0
                          ? "); neither the search from --initial-pose nor the global relocalisation "
                            "found one place in the map that fits the sweeps (a map of another place?); "
                          : "); is --initial-pose within a few metres and ~20 deg of the truth "
                            "(global relocalisation is off)? ")
                  << "nothing written\n";
        return kExitNotLocalised;
      }
      if (lost > 0) {
        std::string first_lost;
        for (std::size_t k = 0; k < states.size(); ++k) {
          if (states[k] == snow::LocalisationState::kLost) {
            first_lost = std::to_string(k);
            break;
          }
        }
        std::cerr << "snow_odometry: warning: " << lost << (lost == 1 ? " frame" : " frames")
                  << " lost (first: frame " << first_lost
                  << "): their poses are dead-reckoned, not localised (--diagnostics: column "
                     "localisation)\n";
      }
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
    // Poses, map and diagnostics appear together or not at all.
    snow::app::StagedOutputs staged;
    std::size_t map_points = 0;
    if (map_builder) {  // with the final (refined, SLAM-corrected) LiDAR poses
      const snow::PointCloud map = map_builder->map(poses);
      map_points = map.size();
      if (!map_path.empty()) snow::write_cloud_ply(staged.stage(map_path), map);
      if (!map_bev_path.empty()) {
        std::vector<Eigen::Vector3d> points;
        points.reserve(map.size());
        for (const Eigen::Vector3f& p : map.xyz) points.push_back(p.cast<double>());
        snow::CloudBevOptions bev;
        bev.metres_per_px = map_bev_px_m;
        std::vector<unsigned char> png;
        if (!cv::imencode(".png", snow::render_cloud_bev(points, poses, bev), png)) {
          throw snow::IoError(map_bev_path + ": PNG encoding failed");
        }
        snow::write_file_atomic(staged.stage(map_bev_path), std::span<const unsigned char>(png.data(), png.size()));
      }
    }
    if (frame == "camera") poses = snow::change_pose_frame(poses, T_camera_lidar);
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
    if (map_builder) {
      std::snprintf(buf, sizeof(buf), "snow_odometry: map %zu points (%.3g m voxels)\n", map_points,
                    map_voxel_m);
      std::cerr << buf;
    }
    return snow::app::kExitOk;
  });
}
