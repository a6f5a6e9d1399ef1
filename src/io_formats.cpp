// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Small text/binary formats: poses (KITTI, TUM), KITTI calibration, SemanticKITTI labels, and the
// KITTI .bin writer.
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>

#include "detail/io_util.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"

namespace snow {
namespace fs = std::filesystem;
using detail::io_fail;
using detail::io_fail_line;

namespace {

bool skip_line(const std::vector<std::string_view>& tokens) {
  return tokens.empty() || tokens[0].front() == '#';
}

void append_number(std::string& out, const char* fmt, double v) {
  char buf[64];
  const int n = std::snprintf(buf, sizeof(buf), fmt, v);
  out.append(buf, static_cast<std::size_t>(n));
}


// Length of the well-formed UTF-8 sequence starting at text[i], 0 when the byte there starts
// none (Unicode 15, table 3-7: well-formed byte sequences).
std::size_t utf8_sequence_length(std::string_view text, std::size_t i) {
  const auto at = [&](std::size_t k) { return static_cast<unsigned char>(text[k]); };
  const unsigned char b0 = at(i);
  if (b0 < 0x80) return 1;
  std::size_t n = 0;
  unsigned char lo = 0x80;
  unsigned char hi = 0xBF;
  if (b0 >= 0xC2 && b0 <= 0xDF) {
    n = 2;
  } else if (b0 >= 0xE0 && b0 <= 0xEF) {
    n = 3;
    if (b0 == 0xE0) lo = 0xA0;  // no overlong forms
    if (b0 == 0xED) hi = 0x9F;  // no surrogates
  } else if (b0 >= 0xF0 && b0 <= 0xF4) {
    n = 4;
    if (b0 == 0xF0) lo = 0x90;  // no overlong forms
    if (b0 == 0xF4) hi = 0x8F;  // nothing above U+10FFFF
  } else {
    return 0;
  }
  if (i + n > text.size()) return 0;
  if (at(i + 1) < lo || at(i + 1) > hi) return 0;
  for (std::size_t k = 2; k < n; ++k) {
    if (at(i + k) < 0x80 || at(i + k) > 0xBF) return 0;
  }
  return n;
}

}  // namespace

std::vector<Eigen::Isometry3d> read_poses_kitti(const fs::path& path) {
  const std::string text = detail::read_small_file(path, kMaxTextFileBytes);
  detail::LineReader lines(text);
  std::string_view line;
  std::vector<Eigen::Isometry3d> poses;
  while (lines.next(line)) {
    const auto tokens = detail::split_ws(line);
    if (skip_line(tokens)) continue;
    if (tokens.size() != 12) {
      io_fail_line(path, lines.line_number(),
                   "expected 12 numbers (row-major 3x4 pose), got " + std::to_string(tokens.size()));
    }
    const auto v = detail::parse_numbers(path, lines.line_number(), tokens);
    const Eigen::Isometry3d T = detail::isometry_from_3x4(v);
    if (!detail::is_rotation(T.linear(), 1e-2)) {
      io_fail_line(path, lines.line_number(), "the 3x3 block is not a rotation matrix");
    }
    poses.push_back(T);
  }
  return poses;
}

std::vector<Eigen::Isometry3d> read_poses_tum(const fs::path& path, std::vector<double>* stamps_s) {
  const std::string text = detail::read_small_file(path, kMaxTextFileBytes);
  detail::LineReader lines(text);
  std::string_view line;
  std::vector<Eigen::Isometry3d> poses;
  std::vector<double> stamps;
  while (lines.next(line)) {
    const auto tokens = detail::split_ws(line);
    if (skip_line(tokens)) continue;
    if (tokens.size() != 8) {
      io_fail_line(path, lines.line_number(),
                   "expected 8 numbers (stamp tx ty tz qx qy qz qw), got " +
                       std::to_string(tokens.size()));
    }
    const auto v = detail::parse_numbers(path, lines.line_number(), tokens);
    if (!stamps.empty() && !(v[0] > stamps.back())) {
      io_fail_line(path, lines.line_number(),
                   "timestamps not strictly increasing (" + std::string(tokens[0]) + " after " +
                       std::to_string(stamps.back()) + ")");
    }
    Eigen::Quaterniond q(v[7], v[4], v[5], v[6]);
    const double norm = q.norm();
    if (!(std::abs(norm - 1.0) < 1e-2)) {
      io_fail_line(path, lines.line_number(),
                   "quaternion is not unit length (norm " + std::to_string(norm) + ")");
    }
    q.normalize();
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.linear() = q.toRotationMatrix();
    T.translation() = Eigen::Vector3d(v[1], v[2], v[3]);
    poses.push_back(T);
    stamps.push_back(v[0]);
  }
  if (stamps_s != nullptr) *stamps_s = std::move(stamps);
  return poses;
}

void write_poses_kitti(const fs::path& path, const std::vector<Eigen::Isometry3d>& poses) {
  std::string out;
  out.reserve(poses.size() * 12 * 16);
  for (const auto& T : poses) {
    const Eigen::Matrix4d m = T.matrix();
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) {
        if (r != 0 || c != 0) out.push_back(' ');
        append_number(out, "%.9g", m(r, c));
      }
    }
    out.push_back('\n');
  }
  write_file_atomic(path, out);
}

void write_poses_tum(const fs::path& path, const std::vector<Eigen::Isometry3d>& poses,
                     const std::vector<double>& stamps_s) {
  SNOW_CHECK(stamps_s.size() == poses.size(), "write_poses_tum: one stamp per pose");
  std::string out;
  out.reserve(poses.size() * 8 * 16);
  for (std::size_t i = 0; i < poses.size(); ++i) {
    const Eigen::Quaterniond q(poses[i].linear());
    const Eigen::Vector3d t = poses[i].translation();
    append_number(out, "%.9f", stamps_s[i]);
    for (double v : {t.x(), t.y(), t.z(), q.x(), q.y(), q.z(), q.w()}) {
      out.push_back(' ');
      append_number(out, "%.9g", v);
    }
    out.push_back('\n');
  }
  write_file_atomic(path, out);
}

KittiCalib read_kitti_calib(const fs::path& path) {
  const std::string text = detail::read_small_file(path, kMaxTextFileBytes);
  KittiCalib calib;
  calib.source = path;
  detail::LineReader lines(text);
  std::string_view line;
  while (lines.next(line)) {
    auto tokens = detail::split_ws(line);
    if (skip_line(tokens)) continue;
    std::string key;
    std::size_t first = 1;
    const std::string_view head = tokens[0];
    const std::size_t colon = head.find(':');
    if (colon == std::string_view::npos) {
      key = std::string(head);
    } else {
      key = std::string(head.substr(0, colon));
      // "P0:7.2e+02" (no space after the colon): the rest of the token is the first number.
      if (colon + 1 < head.size()) {
        tokens[0] = head.substr(colon + 1);
        first = 0;
      }
    }
    if (key.empty()) io_fail_line(path, lines.line_number(), "line starts with ':' (no key)");
    // Raw KITTI calib_cam_to_cam.txt has a "calib_time: 09-Jan-2012 13:57:47" line: keep only
    // numeric entries, but name the line when a numeric key holds a bad number.
    if (key == "calib_time") continue;
    try {
      calib.values[key] = detail::parse_numbers(path, lines.line_number(), tokens, first);
    } catch (const IoError& e) {
      throw IoError(std::string(e.what()) + " (key " + key + ")");
    }
  }
  return calib;
}

std::vector<double> KittiCalib::at(std::initializer_list<const char*> names, std::size_t count) const {
  std::string spellings;
  for (const char* name : names) {
    const auto it = values.find(name);
    if (it != values.end()) {
      if (it->second.size() != count) {
        throw IoError(source.string() + ": calibration key " + name + " has " +
                      std::to_string(it->second.size()) + " numbers, expected " +
                      std::to_string(count));
      }
      return it->second;
    }
    if (!spellings.empty()) spellings += " / ";
    spellings += name;
  }
  throw IoError(source.string() + ": missing calibration key " + spellings);
}

std::vector<Eigen::Isometry3d> kitti_poses_cam0_to_lidar(
    const std::vector<Eigen::Isometry3d>& T_world_cam0, const Eigen::Isometry3d& T_cam0_lidar) {
  std::vector<Eigen::Isometry3d> out;
  out.reserve(T_world_cam0.size());
  const Eigen::Isometry3d T_lidar_cam0 = T_cam0_lidar.inverse();
  for (const auto& T : T_world_cam0) out.push_back(T_lidar_cam0 * T * T_cam0_lidar);
  return out;
}

KittiGroundTruth read_kitti_ground_truth(const fs::path& poses_file, const fs::path& calib_file) {
  KittiGroundTruth gt;
  const KittiCalib calib = read_kitti_calib(calib_file);
  gt.T_cam0_lidar = detail::isometry_from_3x4(calib.at({"Tr"}, 12));
  if (!detail::is_rotation(gt.T_cam0_lidar.linear(), 1e-2)) {
    throw IoError(calib_file.string() + ": calibration key Tr is not a rigid transform");
  }
  gt.T_cam0_lidar.linear() = detail::nearest_rotation(gt.T_cam0_lidar.linear());  // as the kitti loader
  gt.T_world_cam0 = read_poses_kitti(poses_file);
  gt.T_world_lidar = kitti_poses_cam0_to_lidar(gt.T_world_cam0, gt.T_cam0_lidar);
  return gt;
}

std::vector<std::uint32_t> read_labels(const fs::path& path) {
  const auto size = detail::checked_file_size(path, kMaxCloudFileBytes);
  if (size % 4 != 0) {
    io_fail(path, "size " + std::to_string(size) + " bytes is not a multiple of 4 (uint32 labels)");
  }
  const std::size_t n = static_cast<std::size_t>(size / 4);
  if (n > kMaxPointsPerCloud) {
    io_fail(path, std::to_string(n) + " labels, over the limit of " +
                      std::to_string(kMaxPointsPerCloud) + " points per cloud");
  }
  const std::string bytes = detail::read_small_file(path, kMaxCloudFileBytes);
  std::vector<std::uint32_t> labels(n);
  if (n > 0) std::memcpy(labels.data(), bytes.data(), n * 4);
  return labels;
}

void write_labels(const fs::path& path, const std::vector<std::uint32_t>& labels) {
  write_file_atomic(path, std::span(reinterpret_cast<const unsigned char*>(labels.data()),
                                    labels.size() * sizeof(std::uint32_t)));
}

void write_cloud_bin(const fs::path& path, const PointCloud& cloud) {
  SNOW_CHECK(cloud.valid(), "write_cloud_bin: channel sizes differ from the point count");
  std::vector<float> raw(cloud.size() * 4);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    raw[i * 4 + 0] = cloud.xyz[i].x();
    raw[i * 4 + 1] = cloud.xyz[i].y();
    raw[i * 4 + 2] = cloud.xyz[i].z();
    raw[i * 4 + 3] = cloud.has_intensity() ? cloud.intensity[i] : 0.0F;
  }
  write_file_atomic(path, std::span(reinterpret_cast<const unsigned char*>(raw.data()),
                                    raw.size() * sizeof(float)));
}

void write_cloud_ply(const fs::path& path, const PointCloud& cloud) {
  SNOW_CHECK(cloud.valid(), "write_cloud_ply: channel sizes differ from the point count");
  const bool with_intensity = cloud.has_intensity();
  std::string header = "ply\nformat binary_little_endian 1.0\ncomment libsnow\nelement vertex " +
                       std::to_string(cloud.size()) +
                       "\nproperty float x\nproperty float y\nproperty float z\n";
  if (with_intensity) header += "property float intensity\n";
  header += "end_header\n";
  const std::size_t per_point = with_intensity ? 4 : 3;
  std::vector<float> raw(cloud.size() * per_point);
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    float* v = raw.data() + i * per_point;
    v[0] = cloud.xyz[i].x();
    v[1] = cloud.xyz[i].y();
    v[2] = cloud.xyz[i].z();
    if (with_intensity) v[3] = cloud.intensity[i];
  }
  std::string bytes = header;
  bytes.append(reinterpret_cast<const char*>(raw.data()), raw.size() * sizeof(float));
  write_file_atomic(path, bytes);
}

bool is_valid_utf8(std::string_view text) {
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t n = utf8_sequence_length(text, i);
    if (n == 0) return false;
    i += n;
  }
  return true;
}

std::string escape_invalid_utf8(std::string_view text) {
  if (is_valid_utf8(text)) return std::string(text);
  constexpr char kHex[] = "0123456789ABCDEF";
  std::string out;
  out.reserve(text.size() + 16);
  for (std::size_t i = 0; i < text.size();) {
    const std::size_t n = utf8_sequence_length(text, i);
    if (n == 0) {
      const auto b = static_cast<unsigned char>(text[i]);
      out += "\\x";
      out += kHex[b >> 4U];
      out += kHex[b & 15U];
      ++i;
    } else {
      out.append(text.substr(i, n));
      i += n;
    }
  }
  return out;
}

}  // namespace snow
