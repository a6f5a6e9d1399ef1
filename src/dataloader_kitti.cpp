// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// KITTI odometry (`kitti`) and KITTI tracking (`kitti_tracking`) dataloaders.
#include <algorithm>
#include <cmath>

#include "detail/io_dataloaders.hpp"
#include "detail/io_util.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow::detail {
namespace fs = std::filesystem;

namespace {

// The KITTI HDL-64's elevation correction, degrees (SequenceInfo::vertical_correction_deg).
constexpr double kKittiVerticalCorrectionDeg = 0.205;

bool is_dir(const fs::path& p) {
  std::error_code ec;
  return fs::is_directory(p, ec);
}
bool is_file(const fs::path& p) {
  std::error_code ec;
  return fs::exists(p, ec) && !fs::is_directory(p, ec);
}

// Sub-folder names of `dir` that satisfy `keep`, sorted.
template <typename Keep>
std::vector<std::string> subfolders(const fs::path& dir, Keep keep) {
  std::vector<std::string> out;
  std::error_code ec;
  if (!is_dir(dir)) return out;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_directory(ec) && keep(e.path())) out.push_back(e.path().filename().string());
  }
  std::sort(out.begin(), out.end());
  return out;
}

std::string join(const std::vector<std::string>& v) {
  if (v.empty()) return "none";
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

// "5" -> "05" (width 2) when the argument is all digits.
std::string pad_sequence(const std::string& s, std::size_t width) {
  const bool digits = !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
  if (!digits || s.size() >= width) return s;
  return std::string(width - s.size(), '0') + s;
}

// KITTI image sizes by calibration day, keyed by the rectified focal length (all cameras of a
// day share it); used only when no image folder exists to measure them.
std::pair<int, int> kitti_size_from_focal(double fx) {
  struct Day { double fx; int w, h; };
  static constexpr Day kDays[] = {{718.856, 1241, 376},    // 2011_10_03 (odometry 00-02)
                                  {721.5377, 1242, 375},   // 2011_09_26 (odometry 03)
                                  {707.0912, 1226, 370}};  // 2011_09_30 (odometry 04-10)
  for (const auto& d : kDays) {
    if (std::abs(fx - d.fx) < 0.01) return {d.w, d.h};
  }
  return {0, 0};
}

// Rejects a calibration transform that is not rigid.
Eigen::Isometry3d rigid_3x4(const KittiCalib& calib, std::initializer_list<const char*> names) {
  Eigen::Isometry3d T = isometry_from_3x4(calib.at(names, 12));
  if (!is_rotation(T.linear(), 1e-2)) {
    io_fail(calib.source, std::string("calibration key ") + *names.begin() + " is not a rigid transform");
  }
  T.linear() = nearest_rotation(T.linear());
  return T;
}

struct ImageSource {
  std::string camera;
  fs::path dir;
};

// Shared frame reading of the two KITTI layouts: one .bin per frame, optional PNG folders.
class KittiLoader : public Dataloader {
 public:
  [[nodiscard]] const SequenceInfo& info() const override { return info_; }

  [[nodiscard]] Frame load(std::size_t index) override {
    SNOW_CHECK(index < clouds_.size(), "frame index out of range");
    Frame f;
    f.index = index;
    f.stamp_s = stamps_[index];
    CloudReadResult r = read_float_cloud(clouds_[index], {4, 3, -1, -1});
    f.cloud = std::move(r.cloud);
    f.dropped_nonfinite = r.dropped_nonfinite;
    const std::string stem = clouds_[index].stem().string();
    for (const auto& src : images_) {
      const fs::path img = src.dir / (stem + ".png");
      if (!is_file(img)) {
        io_fail(img, "missing image for frame " + std::to_string(index) + " (camera " + src.camera +
                         ", folder " + src.dir.string() + " exists)");
      }
      CameraImage ci;
      ci.camera = src.camera;
      ci.bgr = read_image_bgr(img);
      ci.stamp_s = f.stamp_s;
      const PinholeCamera* cam = info_.find_camera(src.camera);
      if (cam != nullptr && (ci.bgr.cols != cam->width_px || ci.bgr.rows != cam->height_px)) {
        io_fail(img, "image is " + std::to_string(ci.bgr.cols) + "x" + std::to_string(ci.bgr.rows) +
                         ", the sequence's first image is " + std::to_string(cam->width_px) + "x" +
                         std::to_string(cam->height_px));
      }
      f.images.push_back(std::move(ci));
    }
    if (!gt_lidar_.empty()) f.T_world_lidar_gt = gt_lidar_[index];
    return f;
  }

  [[nodiscard]] std::vector<Eigen::Isometry3d> ground_truth_poses() const override { return gt_lidar_; }

 protected:
  void set_clouds(const fs::path& velodyne_dir) {
    clouds_ = list_files(velodyne_dir, {".bin"});
    if (clouds_.empty()) io_fail(velodyne_dir, "no .bin scans in the folder");
    info_.num_frames = clouds_.size();
  }
  // Adds the camera named `name`, sized from its image folder when that exists.
  void add_camera(const std::string& name, const std::vector<double>& P,
                  const Eigen::Isometry3d& T_rect0_lidar, const fs::path& image_dir) {
    auto wh = first_image_size(image_dir, ".png");
    if (!wh) wh = kitti_size_from_focal(P[0]);
    info_.cameras.push_back(kitti_camera(name, P, T_rect0_lidar, wh->first, wh->second));
    if (is_dir(image_dir)) images_.push_back({name, image_dir});
  }

  SequenceInfo info_;
  std::vector<fs::path> clouds_;
  std::vector<double> stamps_;
  std::vector<ImageSource> images_;
  std::vector<Eigen::Isometry3d> gt_lidar_;
};

class KittiOdometry final : public KittiLoader {
 public:
  KittiOdometry(const fs::path& path, const std::string& sequence_arg) {
    fs::path seq_dir;
    fs::path root = path;
    std::string seq = pad_sequence(sequence_arg, 2);
    const auto has_scans = [](const fs::path& p) { return is_dir(p / "velodyne"); };
    if (seq.empty() && has_scans(path)) {
      seq_dir = path;  // PATH is the sequence folder itself
      seq = path.filename().string();
      root = path.parent_path().parent_path();
    } else {
      const auto found = subfolders(path / "sequences", has_scans);
      if (seq.empty()) {
        if (found.size() != 1) {
          throw IoError(path.string() + ": no sequence given (--sequence); " +
                        (path / "sequences").string() + " holds: " + join(found));
        }
        seq = found.front();
      }
      seq_dir = path / "sequences" / seq;
      if (!has_scans(seq_dir)) {
        throw IoError(path.string() + ": sequence " + seq + " not found (expected " +
                      (seq_dir / "velodyne").string() + "; sequences found: " + join(found) + ")");
      }
    }
    info_.name = escape_invalid_utf8("kitti/" + seq);
    info_.dataloader = "kitti";
    // The odometry release's scans are already motion-compensated (as KISS-ICP's KITTI config
    // and CT-ICP assume): deskewing them again blurs the aggregated map (docs/odometry.md).
    info_.motion_compensated = true;
    info_.vertical_correction_deg = kKittiVerticalCorrectionDeg;
    set_clouds(seq_dir / "velodyne");

    const fs::path times = seq_dir / "times.txt";
    if (fs::exists(times)) {
      stamps_ = read_times(times);
      if (stamps_.size() < clouds_.size()) {
        io_fail(times, std::to_string(stamps_.size()) + " timestamps for " +
                           std::to_string(clouds_.size()) + " scans");
      }
      stamps_.resize(clouds_.size());
      const double t0 = stamps_.front();
      for (double& t : stamps_) t -= t0;
    } else {
      for (std::size_t i = 0; i < clouds_.size(); ++i) stamps_.push_back(0.1 * static_cast<double>(i));
    }
    info_.frame_period_s = median_period(stamps_, 0.1);
    info_.sweep_period_s = info_.frame_period_s;  // every HDL-64 revolution is a frame

    const KittiCalib calib = read_kitti_calib(seq_dir / "calib.txt");
    const Eigen::Isometry3d T_cam0_lidar = rigid_3x4(calib, {"Tr"});
    for (int k = 0; k < 4; ++k) {
      const std::string key = "P" + std::to_string(k);
      if (!calib.has(key.c_str())) continue;
      const std::string name = "image_" + std::to_string(k);
      add_camera(name, calib.at({key.c_str()}, 12), T_cam0_lidar, seq_dir / name);
    }

    const fs::path poses = root / "poses" / (seq + ".txt");
    if (is_file(poses)) {
      // Camera-frame poses stay available through read_kitti_ground_truth().
      std::vector<Eigen::Isometry3d> T_world_cam0 = read_poses_kitti(poses);
      if (T_world_cam0.size() < clouds_.size()) {
        io_fail(poses, std::to_string(T_world_cam0.size()) + " poses for " +
                           std::to_string(clouds_.size()) + " scans");
      }
      T_world_cam0.resize(clouds_.size());
      gt_lidar_ = kitti_poses_cam0_to_lidar(T_world_cam0, T_cam0_lidar);
      info_.has_ground_truth_poses = true;
    }
  }
};

class KittiTracking final : public KittiLoader {
 public:
  KittiTracking(const fs::path& path, const std::string& sequence_arg) {
    const std::string seq_arg = pad_sequence(sequence_arg, 4);
    // Splits to search, in order; PATH may also be a split folder itself.
    std::vector<std::pair<std::string, fs::path>> splits;
    if (is_dir(path / "velodyne")) {
      splits.emplace_back(path.filename().string(), path);
    } else {
      splits.emplace_back("training", path / "training");
      splits.emplace_back("testing", path / "testing");
    }
    std::string listing;
    std::vector<std::pair<fs::path, std::string>> all;  // split dir, sequence
    fs::path split_dir;
    std::string seq;
    for (const auto& [split_name, dir] : splits) {
      const auto found = subfolders(dir / "velodyne", [](const fs::path&) { return true; });
      listing += (listing.empty() ? "" : "; ") + split_name + ": " + join(found);
      for (const auto& s : found) all.emplace_back(dir, s);
      if (split_dir.empty() && !seq_arg.empty() &&
          std::find(found.begin(), found.end(), seq_arg) != found.end()) {
        split_dir = dir;
        seq = seq_arg;
      }
    }
    if (seq_arg.empty()) {
      if (all.size() != 1) {
        throw IoError(path.string() + ": no sequence given (--sequence); sequences found: " + listing);
      }
      split_dir = all.front().first;
      seq = all.front().second;
    } else if (split_dir.empty()) {
      throw IoError(path.string() + ": sequence " + seq_arg + " not found (" + listing + ")");
    }
    info_.name = escape_invalid_utf8("kitti_tracking/" + split_dir.filename().string() + "/" + seq);
    info_.dataloader = "kitti_tracking";
    info_.vertical_correction_deg = kKittiVerticalCorrectionDeg;
    set_clouds(split_dir / "velodyne" / seq);
    // The tracking layout has no timestamps: camera and LiDAR are triggered together at 10 Hz.
    for (std::size_t i = 0; i < clouds_.size(); ++i) stamps_.push_back(0.1 * static_cast<double>(i));
    info_.frame_period_s = 0.1;
    info_.sweep_period_s = 0.1;

    const KittiCalib calib = read_kitti_calib(split_dir / "calib" / (seq + ".txt"));
    const std::vector<double> r = calib.at({"R0_rect", "R_rect"}, 9);
    Eigen::Isometry3d R0 = Eigen::Isometry3d::Identity();
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) R0.linear()(i, j) = r[static_cast<std::size_t>(i * 3 + j)];
    }
    if (!is_rotation(R0.linear(), 1e-2)) io_fail(calib.source, "R0_rect is not a rotation");
    R0.linear() = nearest_rotation(R0.linear());
    const Eigen::Isometry3d T_rect0_lidar = R0 * rigid_3x4(calib, {"Tr_velo_to_cam", "Tr_velo_cam"});
    add_camera("image_02", calib.at({"P2"}, 12), T_rect0_lidar, split_dir / "image_02" / seq);
    if (is_dir(split_dir / "image_03" / seq)) {
      add_camera("image_03", calib.at({"P3"}, 12), T_rect0_lidar, split_dir / "image_03" / seq);
    }
  }
};

}  // namespace

std::unique_ptr<Dataloader> open_kitti_odometry(const fs::path& path, const std::string& sequence) {
  return std::make_unique<KittiOdometry>(path, sequence);
}

std::unique_ptr<Dataloader> open_kitti_tracking(const fs::path& path, const std::string& sequence) {
  return std::make_unique<KittiTracking>(path, sequence);
}

}  // namespace snow::detail
