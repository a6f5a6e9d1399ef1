// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// `native`: libsnow's own manifest (docs/formats.md, schema libsnow.sequence/1), and `cloud`: a
// single cloud file or a folder of them.
#include <algorithm>
#include <cmath>
#include <map>
#include <set>

#include "detail/io_dataloaders.hpp"
#include "detail/io_json.hpp"
#include "detail/io_util.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow::detail {
namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kSchema = "libsnow.sequence/1";

void only_keys(const JsonCtx& ctx, const json& obj, const std::string& field,
               std::initializer_list<const char*> allowed) {
  if (!obj.is_object()) ctx.fail(field, "expected an object");
  for (const auto& item : obj.items()) {
    const std::string& key = item.key();  // a named variable: clang 14 cannot capture bindings
    if (std::none_of(allowed.begin(), allowed.end(), [&](const char* a) { return key == a; })) {
      std::string list;
      for (const char* a : allowed) list += (list.empty() ? "" : ", ") + std::string(a);
      ctx.fail(field.empty() ? key : field + "." + key, "unknown key (allowed: " + list + ")");
    }
  }
}

// A manifest path: relative, no `..`, resolved below the manifest's folder.
fs::path safe_path(const JsonCtx& ctx, const fs::path& base, const json& v, const std::string& field) {
  const std::string s = ctx.string(v, field);
  const fs::path p(s);
  if (s.empty()) ctx.fail(field, "empty path");
  if (p.is_absolute() || p.has_root_name() || p.has_root_directory()) {
    ctx.fail(field, "absolute path '" + s + "' is not allowed (paths are relative to the manifest)");
  }
  for (const auto& part : p) {
    if (part == "..") ctx.fail(field, "path '" + s + "' escapes the manifest's folder");
  }
  return base / p;
}

struct NativeFrame {
  double stamp_s = 0;
  fs::path cloud;
  std::vector<std::pair<std::string, fs::path>> images;
};

class Native final : public Dataloader {
 public:
  explicit Native(const fs::path& path) {
    const fs::path file = fs::is_directory(path) ? path / "sequence.json" : path;
    const json root = read_json(file, kMaxJsonFileBytes);
    const JsonCtx ctx{file};
    const fs::path base = file.parent_path();
    only_keys(ctx, root, "", {"schema", "name", "frame_period_s", "lidar", "cameras", "frames",
                              "ground_truth", "metadata"});
    const std::string schema = ctx.string(ctx.at(root, "(root)", "schema"), "schema");
    if (schema != kSchema) {
      ctx.fail("schema", "unsupported schema '" + schema + "' (this reader knows " + kSchema + ")");
    }
    info_.dataloader = "native";
    info_.name = root.contains("name") ? ctx.string(root["name"], "name") : escape_invalid_utf8(base.filename().string());
    if (root.contains("frame_period_s")) {
      info_.frame_period_s = ctx.number(root["frame_period_s"], "frame_period_s");
      if (!(info_.frame_period_s > 0)) ctx.fail("frame_period_s", "must be > 0");
      info_.sweep_period_s = info_.frame_period_s;  // one revolution per frame (snow_synth)
    }
    const json& lidar = ctx.at(root, "(root)", "lidar");
    only_keys(ctx, lidar, "lidar", {"name", "point_layout", "T_vehicle_lidar"});
    const std::string layout = ctx.string(ctx.at(lidar, "lidar", "point_layout"), "lidar.point_layout");
    if (layout == "xyzi") {
      layout_ = {4, 3, -1, -1};
    } else if (layout == "xyzitr") {
      layout_ = {6, 3, 4, 5};
      info_.has_point_times = true;
    } else {
      ctx.fail("lidar.point_layout", "unknown layout '" + layout + "' (expected xyzi or xyzitr)");
    }
    if (lidar.contains("T_vehicle_lidar")) {
      info_.T_vehicle_lidar = ctx.rigid(lidar["T_vehicle_lidar"], "lidar.T_vehicle_lidar");
    }
    if (root.contains("cameras")) parse_cameras(ctx, root["cameras"]);

    const json& frames = ctx.at(root, "(root)", "frames");
    if (!frames.is_array()) ctx.fail("frames", "expected an array");
    if (frames.size() > kMaxFramesPerSequence) ctx.fail("frames", "too many frames");
    for (std::size_t i = 0; i < frames.size(); ++i) {
      const std::string f = "frames[" + std::to_string(i) + "]";
      const json& e = frames[i];
      only_keys(ctx, e, f, {"stamp_s", "cloud", "images"});
      NativeFrame nf;
      nf.stamp_s = ctx.number(ctx.at(e, f, "stamp_s"), f + ".stamp_s");
      if (!frames_.empty() && !(nf.stamp_s > frames_.back().stamp_s)) {
        ctx.fail(f + ".stamp_s", "timestamps not strictly increasing (" + std::to_string(nf.stamp_s) +
                                     " after " + std::to_string(frames_.back().stamp_s) + ")");
      }
      nf.cloud = safe_path(ctx, base, ctx.at(e, f, "cloud"), f + ".cloud");
      if (e.contains("images")) {
        const json& im = e["images"];
        if (!im.is_object()) ctx.fail(f + ".images", "expected an object camera -> path");
        for (const auto& [cam, p] : im.items()) {
          if (info_.find_camera(cam) == nullptr) {
            ctx.fail(f + ".images." + cam, "camera '" + cam + "' is not in cameras[]");
          }
          nf.images.emplace_back(cam, safe_path(ctx, base, p, f + ".images." + cam));
        }
      }
      frames_.push_back(std::move(nf));
    }
    // Frame stamps are seconds since the sequence start (docs/formats.md), as every reader gives
    // them: a manifest with absolute stamps (e.g. UNIX time) starts at 0 like the others.
    if (!frames_.empty()) {
      const double t0_s = frames_.front().stamp_s;
      for (std::size_t i = 0; i < frames_.size(); ++i) {
        frames_[i].stamp_s -= t0_s;
        if (!std::isfinite(frames_[i].stamp_s)) {
          ctx.fail("frames[" + std::to_string(i) + "].stamp_s", "too far from frames[0].stamp_s");
        }
      }
    }
    info_.num_frames = frames_.size();

    if (root.contains("ground_truth")) {
      const json& gt = root["ground_truth"];
      only_keys(ctx, gt, "ground_truth", {"poses_kitti"});
      if (gt.contains("poses_kitti")) {
        const fs::path p = safe_path(ctx, base, gt["poses_kitti"], "ground_truth.poses_kitti");
        gt_ = read_poses_kitti(p);
        if (gt_.size() != frames_.size()) {
          io_fail(p, std::to_string(gt_.size()) + " poses for " + std::to_string(frames_.size()) +
                         " frames in " + file.string());
        }
        info_.has_ground_truth_poses = true;
      }
    }
  }

  [[nodiscard]] const SequenceInfo& info() const override { return info_; }

  [[nodiscard]] Frame load(std::size_t index) override {
    SNOW_CHECK(index < frames_.size(), "frame index out of range");
    const NativeFrame& nf = frames_[index];
    Frame f;
    f.index = index;
    f.stamp_s = nf.stamp_s;
    const std::string ext = to_lower(nf.cloud.extension().string());
    CloudReadResult r = ext == ".bin" ? read_float_cloud(nf.cloud, layout_) : read_cloud(nf.cloud);
    f.cloud = std::move(r.cloud);
    f.dropped_nonfinite = r.dropped_nonfinite;
    for (const auto& [cam, path] : nf.images) {
      std::error_code ec;
      if (!fs::exists(path, ec)) {
        io_fail(path, "missing image for frame " + std::to_string(index) + " (camera " + cam + ")");
      }
      CameraImage ci;
      ci.camera = cam;
      ci.bgr = read_image_bgr(path);
      ci.stamp_s = nf.stamp_s;
      const PinholeCamera* c = info_.find_camera(cam);
      if (ci.bgr.cols != c->width_px || ci.bgr.rows != c->height_px) {
        io_fail(path, "image is " + std::to_string(ci.bgr.cols) + "x" + std::to_string(ci.bgr.rows) +
                          ", camera " + cam + " is " + std::to_string(c->width_px) + "x" +
                          std::to_string(c->height_px));
      }
      f.images.push_back(std::move(ci));
    }
    if (!gt_.empty()) f.T_world_lidar_gt = gt_[index];
    return f;
  }

  [[nodiscard]] std::vector<Eigen::Isometry3d> ground_truth_poses() const override { return gt_; }

 private:
  void parse_cameras(const JsonCtx& ctx, const json& cams) {
    if (!cams.is_array()) ctx.fail("cameras", "expected an array");
    for (std::size_t i = 0; i < cams.size(); ++i) {
      const std::string f = "cameras[" + std::to_string(i) + "]";
      const json& c = cams[i];
      only_keys(ctx, c, f, {"name", "width_px", "height_px", "fx", "fy", "cx", "cy", "distortion",
                            "T_lidar_camera"});
      PinholeCamera cam;
      cam.name = ctx.string(ctx.at(c, f, "name"), f + ".name");
      if (cam.name.empty()) ctx.fail(f + ".name", "empty camera name");
      if (info_.find_camera(cam.name) != nullptr) ctx.fail(f + ".name", "duplicate camera '" + cam.name + "'");
      const auto dim = [&](const char* key) {
        const double d = ctx.number(ctx.at(c, f, key), f + "." + key);
        if (!(d >= 1 && d <= 65536) || d != static_cast<double>(static_cast<int>(d))) {
          ctx.fail(f + "." + key, "expected an integer in 1..65536");
        }
        return static_cast<int>(d);
      };
      cam.width_px = dim("width_px");
      cam.height_px = dim("height_px");
      cam.fx = ctx.number(ctx.at(c, f, "fx"), f + ".fx");
      cam.fy = ctx.number(ctx.at(c, f, "fy"), f + ".fy");
      cam.cx = ctx.number(ctx.at(c, f, "cx"), f + ".cx");
      cam.cy = ctx.number(ctx.at(c, f, "cy"), f + ".cy");
      if (!(cam.fx > 0 && cam.fy > 0)) ctx.fail(f + ".fx", "focal lengths must be > 0");
      if (c.contains("distortion")) {
        const json& d = c["distortion"];
        if (!d.is_array() || d.size() != 5) ctx.fail(f + ".distortion", "expected 5 numbers k1 k2 p1 p2 k3");
        for (std::size_t k = 0; k < 5; ++k) {
          cam.distortion[k] = ctx.number(d[k], f + ".distortion[" + std::to_string(k) + "]");
        }
      }
      cam.T_lidar_camera = ctx.rigid(ctx.at(c, f, "T_lidar_camera"), f + ".T_lidar_camera");
      info_.cameras.push_back(std::move(cam));
    }
  }

  SequenceInfo info_;
  FloatLayout layout_;
  std::vector<NativeFrame> frames_;
  std::vector<Eigen::Isometry3d> gt_;
};

class CloudFiles final : public Dataloader {
 public:
  explicit CloudFiles(const fs::path& path) {
    std::error_code ec;
    if (fs::is_directory(path, ec)) {
      files_ = list_files(path, {".bin", ".pcd", ".ply", ".txt", ".xyz"});
      if (files_.empty()) io_fail(path, "no cloud files (.bin, .pcd, .ply, .txt, .xyz) in the folder");
    } else {
      files_ = {path};
    }
    info_.name = escape_invalid_utf8("cloud/" + path.filename().string());
    info_.dataloader = "cloud";
    info_.num_frames = files_.size();
  }
  [[nodiscard]] const SequenceInfo& info() const override { return info_; }
  [[nodiscard]] Frame load(std::size_t index) override {
    SNOW_CHECK(index < files_.size(), "frame index out of range");
    Frame f;
    f.index = index;
    f.stamp_s = info_.frame_period_s * static_cast<double>(index);
    CloudReadResult r = read_cloud(files_[index]);
    f.cloud = std::move(r.cloud);
    f.dropped_nonfinite = r.dropped_nonfinite;
    return f;
  }

 private:
  SequenceInfo info_;
  std::vector<fs::path> files_;
};

}  // namespace

std::unique_ptr<Dataloader> open_native(const fs::path& path) { return std::make_unique<Native>(path); }

std::unique_ptr<Dataloader> open_cloud_files(const fs::path& path) {
  return std::make_unique<CloudFiles>(path);
}

}  // namespace snow::detail
