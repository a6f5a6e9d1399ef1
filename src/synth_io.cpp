// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Writes a synthetic sequence in the native format (docs/formats.md) with ground truth
// (docs/synthetic.md).
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "detail/json_text.hpp"
#include "detail/synth_world.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "snow/log.hpp"
#include "snow/synth.hpp"

namespace snow {
namespace {

namespace fs = std::filesystem;
using Json = nlohmann::ordered_json;

static_assert(std::endian::native == std::endian::little, "cloud files are little-endian");

std::string frame_name(std::size_t i, const char* ext) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06zu%s", i, ext);
  return buf;
}

// Rounded to 1e-6 (micrometres, microseconds): readable and stable; +0.0 turns -0 into 0.
double r6(double v) { return std::round(v * 1e6) / 1e6 + 0.0; }

Json vec3(const Eigen::Vector3d& v) { return Json::array({r6(v.x()), r6(v.y()), r6(v.z())}); }

void write_cloud_xyzitr(const fs::path& path, const PointCloud& cloud) {
  std::vector<float> buf;
  buf.reserve(cloud.size() * 6);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    buf.push_back(cloud.xyz[i].x());
    buf.push_back(cloud.xyz[i].y());
    buf.push_back(cloud.xyz[i].z());
    buf.push_back(cloud.intensity[i]);
    buf.push_back(cloud.time_s[i]);
    buf.push_back(static_cast<float>(cloud.ring[i]));
  }
  std::vector<unsigned char> bytes(buf.size() * sizeof(float));
  if (!bytes.empty()) std::memcpy(bytes.data(), buf.data(), bytes.size());
  write_file_atomic(path, std::span<const unsigned char>(bytes));
}

void write_png(const fs::path& path, const cv::Mat& image) {
  std::vector<unsigned char> bytes;
  if (!cv::imencode(".png", image, bytes, {cv::IMWRITE_PNG_COMPRESSION, 3})) {
    throw IoError(path.string() + ": PNG encoding failed");
  }
  write_file_atomic(path, std::span<const unsigned char>(bytes));
}

Json camera_json(const PinholeCamera& c) {
  Json rows = Json::array();
  const Eigen::Matrix4d m = c.T_lidar_camera.matrix();
  for (int r = 0; r < 4; ++r) {
    Json row = Json::array();
    for (int k = 0; k < 4; ++k) row.push_back(r6(m(r, k)));
    rows.push_back(row);
  }
  return Json{{"name", c.name},
              {"width_px", c.width_px},
              {"height_px", c.height_px},
              {"fx", r6(c.fx)},
              {"fy", r6(c.fy)},
              {"cx", r6(c.cx)},
              {"cy", r6(c.cy)},
              {"distortion", Json::array({0, 0, 0, 0, 0})},
              {"T_lidar_camera", rows}};
}

// Pretty at the top, one line per object frame: readable and a quarter of the indented size.
std::string dump_tracks(const Json& doc) {
  std::string out = "{\n";
  for (const auto& [key, value] : doc.items()) {
    if (key == "objects") continue;
    out.append(" ").append(Json(key).dump()).append(": ").append(value.dump()).append(",\n");
  }
  out.append(" \"objects\": [");
  bool first_object = true;
  for (const auto& o : doc.at("objects")) {
    out.append(first_object ? "\n  {" : ",\n  {");
    first_object = false;
    bool first_key = true;
    for (const auto& [key, value] : o.items()) {
      if (key == "frames") continue;
      if (!first_key) out.append(", ");
      out.append(Json(key).dump()).append(": ").append(value.dump());
      first_key = false;
    }
    out.append(",\n   \"frames\": [");
    bool first_frame = true;
    for (const auto& f : o.at("frames")) {
      out.append(first_frame ? "\n    " : ",\n    ").append(f.dump());
      first_frame = false;
    }
    out.append("]}");
  }
  out.append("\n ]\n}\n");
  return out;
}

// True when `dir` holds an earlier synthetic sequence (safe to replace).
bool is_synthetic_sequence(const fs::path& dir) {
  const fs::path manifest = dir / "sequence.json";
  std::error_code ec;
  if (!fs::is_regular_file(manifest, ec)) return false;
  try {
    const auto j = nlohmann::json::parse(read_file(manifest, std::size_t{64} << 20));
    return j.value("schema", "") == "libsnow.sequence/1" && j.contains("metadata") &&
           j["metadata"].is_object() && j["metadata"].value("generator", "") == "snow_synth";
  } catch (const std::exception&) {
    return false;
  }
}

void check_output_dir(const fs::path& out) {
  std::error_code ec;
  if (!fs::exists(out, ec)) return;
  if (!fs::is_directory(out, ec)) throw IoError(out.string() + ": exists and is not a folder");
  if (fs::is_empty(out, ec) || is_synthetic_sequence(out)) return;
  throw IoError(out.string() +
                ": folder exists, is not empty and is not a synthetic sequence; refusing to "
                "overwrite it");
}

void move_into_place(const fs::path& tmp, const fs::path& out) {
  std::error_code ec;
  fs::path old;
  if (fs::exists(out, ec)) {
    if (fs::is_empty(out, ec)) {
      fs::remove(out, ec);
    } else {
      old = out.string() + ".old";
      fs::remove_all(old, ec);
      fs::rename(out, old, ec);
      if (ec) throw IoError(out.string() + ": cannot move the earlier sequence aside: " + ec.message());
    }
  }
  fs::rename(tmp, out, ec);
  if (ec) throw IoError(out.string() + ": cannot move the new sequence into place: " + ec.message());
  if (!old.empty()) fs::remove_all(old, ec);
}

}  // namespace

SynthSummary generate_sequence(const SynthConfig& config, const fs::path& output_dir) {
  validate(config);
  SNOW_CHECK(!output_dir.empty(), "generate_sequence: empty output folder");
  fs::path out = fs::absolute(output_dir).lexically_normal();
  if (out.filename().empty()) out = out.parent_path();  // "dir/" -> "dir"
  if (out == out.root_path()) throw IoError(output_dir.string() + ": refusing to write into the root folder");
  check_output_dir(out);
  const SynthScene scene(config);
  const auto& cams = scene.cameras();
  const auto& objects = scene.objects();
  const std::size_t n_frames = scene.num_frames();

  const fs::path tmp = out.string() + ".partial";
  std::error_code ec;
  fs::remove_all(tmp, ec);
  fs::create_directories(tmp, ec);
  if (ec) throw IoError(tmp.string() + ": cannot create folder: " + ec.message());

  SynthSummary summary;
  try {
    std::vector<Eigen::Isometry3d> poses;
    std::vector<double> stamps;
    Json frames = Json::array();
    // Per object, per frame: the box plus how much of it the sensors saw.
    std::vector<std::size_t> object_of_instance(65536, SIZE_MAX);
    for (std::size_t i = 0; i < objects.size(); ++i) {
      if (objects[i].instance_id != 0) object_of_instance[objects[i].instance_id] = i;
    }
    std::vector<Json> track_frames(objects.size(), Json::array());

    for (std::size_t f = 0; f < n_frames; ++f) {
      const SynthFrame frame = render_frame(scene, f);
      const std::string bin = frame_name(f, ".bin");
      const std::string png = frame_name(f, ".png");
      write_cloud_xyzitr(tmp / "lidar" / bin, frame.cloud);
      write_labels(tmp / "gt" / "labels" / frame_name(f, ".label"), frame.labels);
      Json images = Json::object();
      std::vector<std::vector<std::size_t>> pixels(cams.size(), std::vector<std::size_t>(objects.size(), 0));
      for (std::size_t c = 0; c < cams.size(); ++c) {
        const std::string rel = cams[c].name + "/" + png;
        write_png(tmp / rel, frame.images[c]);
        write_png(tmp / "gt" / "masks" / cams[c].name / png, frame.masks[c]);
        images[cams[c].name] = rel;
        const cv::Mat1w& m = frame.masks[c];
        for (int v = 0; v < m.rows; ++v) {
          const auto* row = m.ptr<std::uint16_t>(v);
          for (int u = 0; u < m.cols; ++u) {
            if (row[u] != 0 && object_of_instance[row[u]] != SIZE_MAX) ++pixels[c][object_of_instance[row[u]]];
          }
        }
      }
      std::vector<std::size_t> points(objects.size(), 0);
      for (const std::uint32_t l : frame.labels) {
        const std::size_t o = object_of_instance[l >> 16];
        if ((l >> 16) != 0 && o != SIZE_MAX) ++points[o];
      }
      for (std::size_t i = 0; i < objects.size(); ++i) {
        if (objects[i].instance_id == 0) continue;
        const SynthBox& b = frame.boxes[i];
        Json seen = Json::object();
        for (std::size_t c = 0; c < cams.size(); ++c) seen[cams[c].name] = pixels[c][i];
        track_frames[i].push_back(Json{{"frame", f},
                                       {"stamp_s", r6(frame.stamp_s)},
                                       {"center_m", vec3(b.center_world)},
                                       {"size_m", vec3(b.size_m)},
                                       {"yaw_rad", r6(b.yaw_rad)},
                                       {"velocity_mps", vec3(b.velocity_world_mps)},
                                       {"lidar_points", points[i]},
                                       {"mask_pixels", seen}});
      }
      poses.push_back(frame.T_world_lidar);
      stamps.push_back(frame.stamp_s);
      frames.push_back(Json{{"stamp_s", r6(frame.stamp_s)}, {"cloud", "lidar/" + bin}, {"images", images}});
      summary.num_points += frame.cloud.size();
      if (log_enabled()) {
        log(LogLevel::kDebug, "synth: frame " + std::to_string(f) + ": " +
                                  std::to_string(frame.cloud.size()) + " points");
      }
    }
    write_poses_kitti(tmp / "gt" / "poses_kitti.txt", poses);
    write_poses_tum(tmp / "gt" / "poses_tum.txt", poses, stamps);

    Json tracks = Json::array();
    for (std::size_t i = 0; i < objects.size(); ++i) {
      const auto& o = objects[i];
      if (o.instance_id == 0) continue;
      tracks.push_back(Json{{"id", o.instance_id},
                            {"class", synth_class_name(o.class_id)},
                            {"class_id", o.class_id},
                            {"name", o.name},
                            {"dynamic", o.dynamic},
                            {"size_m", vec3(o.size_m)},
                            {"frames", std::move(track_frames[i])}});
    }
    const Json tracks_doc{{"schema", "libsnow.synth_tracks/1"},
                          {"frame", "world = LiDAR frame of frame 0 (gt/poses_kitti.txt)"},
                          {"frame_period_s", r6(config.frame_period_s)},
                          {"objects", tracks}};
    write_file_atomic(tmp / "gt" / "tracks.json", dump_tracks(tracks_doc));

    // Vehicle frame on the road surface below the LiDAR (x forward, z up).
    Json vehicle_lidar = Json::array();
    for (int r = 0; r < 4; ++r) {
      Json row = Json::array({r == 0 ? 1 : 0, r == 1 ? 1 : 0, r == 2 ? 1 : 0, 0});
      if (r == 2) row[3] = r6(config.lidar.mount_height_m);
      if (r == 3) row = Json::array({0, 0, 0, 1});
      vehicle_lidar.push_back(row);
    }
    Json cam_list = Json::array();
    for (const auto& c : cams) cam_list.push_back(camera_json(c));
    const Json manifest{{"schema", "libsnow.sequence/1"},
                        {"name", scene.world().name},
                        {"frame_period_s", r6(config.frame_period_s)},
                        {"lidar", Json{{"name", "lidar"},
                                       {"point_layout", "xyzitr"},
                                       {"T_vehicle_lidar", vehicle_lidar}}},
                        {"cameras", cam_list},
                        {"frames", frames},
                        {"ground_truth", Json{{"poses_kitti", "gt/poses_kitti.txt"}}},
                        {"metadata", Json{{"generator", "snow_synth"},
                                          {"preset", to_string(config.preset)},
                                          {"seed", config.seed},
                                          {"ground_truth",
                                           Json{{"poses_tum", "gt/poses_tum.txt"},
                                                {"labels", "gt/labels/NNNNNN.label"},
                                                {"tracks", "gt/tracks.json"},
                                                {"masks", "gt/masks/<camera>/NNNNNN.png"}}},
                                          {"documentation", "docs/synthetic.md"}}}};
    write_file_atomic(tmp / "sequence.json", detail::dump_json(manifest, 1) + "\n");
    move_into_place(tmp, out);
  } catch (...) {
    fs::remove_all(tmp, ec);
    throw;
  }
  summary.num_frames = n_frames;
  summary.manifest = out / "sequence.json";
  return summary;
}

}  // namespace snow
