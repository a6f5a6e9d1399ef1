// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// `nuscenes_info`: an mmdetection3d-style info JSON (data_list entries with lidar_points and six
// camera images), one frame per data_list entry.
#include <algorithm>
#include <array>

#include "detail/io_dataloaders.hpp"
#include "detail/io_json.hpp"
#include "detail/io_util.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow::detail {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr std::array<const char*, 6> kCameras = {"CAM_FRONT",      "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT",
                                                 "CAM_BACK",       "CAM_BACK_LEFT",   "CAM_BACK_RIGHT"};

struct CamEntry {
  std::string name;
  fs::path image;
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  Eigen::Isometry3d T_cam_lidar = Eigen::Isometry3d::Identity();
  double stamp_s = 0;  // absolute
};

struct Sample {
  double stamp_s = 0;  // absolute
  fs::path lidar;
  std::size_t feats = 5;
  Eigen::Isometry3d T_ego_lidar = Eigen::Isometry3d::Identity();
  Eigen::Isometry3d T_global_ego = Eigen::Isometry3d::Identity();
  std::vector<CamEntry> cams;
};

// mmdetection3d v1.1+ writes seconds; older infos wrote integer microseconds.
double to_seconds(double t) { return t > 1e14 ? t * 1e-6 : t; }

// Resolves a data path: relative to the info file's folder, or (mmdetection3d convention, file
// names only) below samples/<SENSOR>/.
fs::path resolve(const fs::path& base, const std::string& rel, const char* sensor) {
  const fs::path p = fs::path(rel).is_absolute() ? fs::path(rel) : base / rel;
  if (fs::exists(p)) return p;
  const fs::path alt = base / "samples" / sensor / fs::path(rel).filename();
  if (fs::exists(alt)) return alt;
  return p;  // reported as missing when the frame is loaded
}

class NuscenesInfo final : public Dataloader {
 public:
  explicit NuscenesInfo(const fs::path& path) {
    fs::path file = path;
    if (fs::is_directory(path)) {
      file = path / "info.json";
      if (!fs::exists(file)) {
        const auto jsons = list_files(path, {".json"});
        if (jsons.size() != 1) {
          io_fail(path, "no info.json in the folder, and " + std::to_string(jsons.size()) +
                            " other .json files (pass the info file itself)");
        }
        file = jsons.front();
      }
    }
    const json root = read_json(file, kMaxJsonFileBytes);
    const JsonCtx ctx{file};
    const fs::path base = file.parent_path();
    const json& list = ctx.at(root, "(root)", "data_list");
    if (!list.is_array() || list.empty()) ctx.fail("data_list", "expected a non-empty array");
    if (list.size() > kMaxFramesPerSequence) ctx.fail("data_list", "too many entries");
    for (std::size_t i = 0; i < list.size(); ++i) samples_.push_back(parse_sample(ctx, base, list[i], i));
    for (std::size_t i = 1; i < samples_.size(); ++i) {
      if (!(samples_[i].stamp_s > samples_[i - 1].stamp_s)) {
        ctx.fail("data_list[" + std::to_string(i) + "].timestamp",
                 "timestamps not strictly increasing");
      }
    }
    t0_s_ = samples_.front().stamp_s;
    const Eigen::Isometry3d T_lidar0_global =
        (samples_.front().T_global_ego * samples_.front().T_ego_lidar).inverse();
    std::vector<double> stamps;
    for (const auto& s : samples_) {
      stamps.push_back(s.stamp_s - t0_s_);
      gt_.push_back(T_lidar0_global * s.T_global_ego * s.T_ego_lidar);
    }
    info_.name = escape_invalid_utf8("nuscenes/" + file.stem().string());
    info_.dataloader = "nuscenes_info";
    info_.num_frames = samples_.size();
    info_.frame_period_s = median_period(stamps, 0.5);  // keyframes at 2 Hz
    info_.sweep_period_s = 0.05;                          // of a LiDAR spinning at 20 Hz
    // LIDAR_TOP is stamped at the end of its clockwise sweep, which starts and ends at the
    // sensor's -x (the vehicle's left): +x is crossed half a sweep before the stamp. The
    // cameras, triggered as the laser crosses their axes, confirm it (docs/datasets.md).
    info_.azimuth_zero_time_s = -0.5 * info_.sweep_period_s;
    info_.has_ground_truth_poses = true;
    info_.T_vehicle_lidar = samples_.front().T_ego_lidar;
    // Camera sizes from frame 0's images (nuScenes: 1600x900).
    for (const auto& c : samples_.front().cams) {
      const auto wh = image_size(c.image);
      if (!wh) {
        checked_file_size(c.image, kMaxCloudFileBytes);
        io_fail(c.image, "cannot read the image size (not a PNG/JPEG, or corrupt)");
      }
      sizes_.push_back(*wh);
    }
    info_.cameras = cameras_for_frame(0);
  }

  [[nodiscard]] const SequenceInfo& info() const override { return info_; }

  [[nodiscard]] std::vector<PinholeCamera> cameras_for_frame(std::size_t index) const override {
    SNOW_CHECK(index < samples_.size(), "frame index out of range");
    std::vector<PinholeCamera> out;
    const auto& cams = samples_[index].cams;
    for (std::size_t k = 0; k < cams.size(); ++k) {
      PinholeCamera p;
      p.name = cams[k].name;
      p.width_px = sizes_[k].first;
      p.height_px = sizes_[k].second;
      p.fx = cams[k].K(0, 0);
      p.fy = cams[k].K(1, 1);
      p.cx = cams[k].K(0, 2);
      p.cy = cams[k].K(1, 2);
      p.T_lidar_camera = cams[k].T_cam_lidar.inverse();
      out.push_back(std::move(p));
    }
    return out;
  }

  [[nodiscard]] Frame load(std::size_t index) override {
    SNOW_CHECK(index < samples_.size(), "frame index out of range");
    const Sample& s = samples_[index];
    Frame f;
    f.index = index;
    f.stamp_s = s.stamp_s - t0_s_;
    FloatLayout layout{s.feats, 3, -1, s.feats >= 5 ? 4 : -1};
    CloudReadResult r = read_float_cloud(s.lidar, layout);
    f.cloud = std::move(r.cloud);
    f.dropped_nonfinite = r.dropped_nonfinite;
    for (const auto& c : s.cams) {
      if (!fs::exists(c.image)) {
        io_fail(c.image, "missing image for frame " + std::to_string(index) + " (camera " + c.name + ")");
      }
      CameraImage ci;
      ci.camera = c.name;
      ci.bgr = read_image_bgr(c.image);
      ci.stamp_s = c.stamp_s - t0_s_;
      f.images.push_back(std::move(ci));
    }
    f.T_world_lidar_gt = gt_[index];
    return f;
  }

  [[nodiscard]] std::vector<Eigen::Isometry3d> ground_truth_poses() const override { return gt_; }

 private:
  static Sample parse_sample(const JsonCtx& ctx, const fs::path& base, const json& e, std::size_t i) {
    const std::string f = "data_list[" + std::to_string(i) + "]";
    Sample s;
    s.stamp_s = to_seconds(ctx.number(ctx.at(e, f, "timestamp"), f + ".timestamp"));
    s.T_global_ego = ctx.rigid(ctx.at(e, f, "ego2global"), f + ".ego2global");
    const json& lp = ctx.at(e, f, "lidar_points");
    const std::string lf = f + ".lidar_points";
    s.lidar = resolve(base, ctx.string(ctx.at(lp, lf, "lidar_path"), lf + ".lidar_path"), "LIDAR_TOP");
    if (lp.contains("num_pts_feats")) {
      const double feats = ctx.number(lp["num_pts_feats"], lf + ".num_pts_feats");
      if (feats < 4 || feats > 64 || feats != static_cast<double>(static_cast<int>(feats))) {
        ctx.fail(lf + ".num_pts_feats", "expected an integer in 4..64");
      }
      s.feats = static_cast<std::size_t>(feats);
    }
    s.T_ego_lidar = ctx.rigid(ctx.at(lp, lf, "lidar2ego"), lf + ".lidar2ego");
    const json& images = ctx.at(e, f, "images");
    for (const char* name : kCameras) {
      const std::string cf = f + ".images." + name;
      const json& c = ctx.at(images, f + ".images", name);
      CamEntry cam;
      cam.name = name;
      cam.image = resolve(base, ctx.string(ctx.at(c, cf, "img_path"), cf + ".img_path"), name);
      const json& k = ctx.at(c, cf, "cam2img");
      // cam2img is 3x3; some converters pad it to 4x4.
      const int rows = k.is_array() && k.size() == 4 ? 4 : 3;
      cam.K = ctx.matrix(k, cf + ".cam2img", rows, rows).topLeftCorner<3, 3>();
      if (!(cam.K(0, 0) > 0 && cam.K(1, 1) > 0)) ctx.fail(cf + ".cam2img", "focal lengths must be > 0");
      // lidar2cam, not inv(cam2ego) * lidar2ego: it includes the ego motion up to the exposure.
      cam.T_cam_lidar = ctx.rigid(ctx.at(c, cf, "lidar2cam"), cf + ".lidar2cam");
      cam.stamp_s = c.contains("timestamp") ? to_seconds(ctx.number(c["timestamp"], cf + ".timestamp"))
                                            : s.stamp_s;
      s.cams.push_back(std::move(cam));
    }
    return s;
  }

  SequenceInfo info_;
  std::vector<Sample> samples_;
  std::vector<std::pair<int, int>> sizes_;
  std::vector<Eigen::Isometry3d> gt_;
  double t0_s_ = 0;
};

}  // namespace

std::unique_ptr<Dataloader> open_nuscenes_info(const fs::path& path) {
  return std::make_unique<NuscenesInfo>(path);
}

}  // namespace snow::detail
