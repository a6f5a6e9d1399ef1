// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow_info: opens a recorded sequence with a dataloader and prints what it holds (frame count,
// cameras, ground truth, and the point count of one frame); --all reads every frame.
#include <cstdio>
#include <iostream>
#include <string>

#include <CLI/CLI.hpp>

#include "common/cli.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"

namespace {

std::string yes_no(bool b) { return b ? "yes" : "no"; }

std::string fmt(const char* f, double v) {
  char buf[64];
  std::snprintf(buf, sizeof(buf), f, v);
  return buf;
}

void print_frame(const snow::Frame& f) {
  std::cout << "frame " << f.index << ": stamp_s=" << fmt("%.6f", f.stamp_s)
            << " points=" << f.cloud.size() << " dropped_nonfinite=" << f.dropped_nonfinite
            << " images=" << f.images.size();
  if (f.T_world_lidar_gt) {
    const Eigen::Vector3d t = f.T_world_lidar_gt->translation();
    std::cout << " gt_xyz_m=(" << fmt("%.3f", t.x()) << ", " << fmt("%.3f", t.y()) << ", "
              << fmt("%.3f", t.z()) << ")";
  }
  std::cout << "\n";
}

}  // namespace

int main(int argc, char** argv) {
  return snow::app::run_main("snow_info", [&]() -> int {
    CLI::App app{"Print what a recorded sequence holds: frames, cameras, ground truth, points."};
    std::string dataloader;
    std::string sequence;
    std::string path;
    std::size_t frame = 0;
    bool all = false;
    std::string names;
    for (const auto& n : snow::dataloader_names()) names += (names.empty() ? "" : ", ") + n;
    app.add_option("--dataloader", dataloader, "reader: " + names)->required();
    app.add_option("--sequence", sequence, "sequence id (kitti: 00, kitti_tracking: 0000)");
    app.add_option("--frame", frame, "frame whose cloud is read and summarised")->capture_default_str();
    app.add_flag("--all", all, "read every frame (validates the whole sequence)");
    app.add_option("path", path, "dataset root, sequence folder, manifest or cloud file")->required();
    try {
      app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
      return app.exit(e) == 0 ? snow::app::kExitOk : snow::app::kExitUsage;
    }

    auto loader = snow::open_dataloader(dataloader, path, sequence);
    const snow::SequenceInfo& info = loader->info();
    std::cout << "sequence: " << info.name << "\n"
              << "dataloader: " << info.dataloader << "\n"
              << "frames: " << info.num_frames << "\n"
              << "frame_period_s: " << fmt("%.6f", info.frame_period_s) << "\n"
              << "sweep_period_s: " << fmt("%.6f", info.sweep_period_s) << "\n"
              << "azimuth_zero_time_s: " << fmt("%.6f", info.azimuth_zero_time_s) << "\n"
              << "vertical_correction_deg: " << fmt("%.3f", info.vertical_correction_deg) << "\n"
              << "motion_compensated: " << yes_no(info.motion_compensated) << "\n"
              << "ground_truth_poses: " << yes_no(info.has_ground_truth_poses) << "\n"
              << "point_times: " << yes_no(info.has_point_times) << "\n"
              << "cameras: " << info.cameras.size() << "\n";
    for (const auto& c : info.cameras) {
      const Eigen::Vector3d t = c.T_lidar_camera.translation();
      std::cout << "  " << c.name << " " << c.width_px << "x" << c.height_px
                << " fx=" << fmt("%.3f", c.fx) << " fy=" << fmt("%.3f", c.fy)
                << " cx=" << fmt("%.3f", c.cx) << " cy=" << fmt("%.3f", c.cy)
                << " position_in_lidar_m=(" << fmt("%.3f", t.x()) << ", " << fmt("%.3f", t.y())
                << ", " << fmt("%.3f", t.z()) << ")\n";
    }
    if (info.num_frames == 0) return snow::app::kExitOk;
    if (all) {
      std::size_t points = 0;
      std::size_t dropped = 0;
      for (std::size_t i = 0; i < loader->size(); ++i) {
        const snow::Frame f = loader->load(i);
        print_frame(f);
        points += f.cloud.size();
        dropped += f.dropped_nonfinite;
      }
      std::cout << "total: points=" << points << " dropped_nonfinite=" << dropped << "\n";
      return snow::app::kExitOk;
    }
    if (frame >= info.num_frames) {
      throw snow::ConfigError("--frame " + std::to_string(frame) + " is out of range (sequence has " +
                              std::to_string(info.num_frames) + " frames)");
    }
    print_frame(loader->load(frame));
    return snow::app::kExitOk;
  });
}
