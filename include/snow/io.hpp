// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <map>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Geometry>

#include "snow/types.hpp"

namespace snow {

/// Resource caps of the readers (see docs/formats.md). Inputs over a cap are rejected with an
/// IoError naming the file and the cap; nothing is allocated from an untrusted count before the
/// count has been checked against the file size and these caps.
inline constexpr std::size_t kMaxPointsPerCloud = std::size_t{1} << 25;       ///< 33,554,432
inline constexpr std::uintmax_t kMaxCloudFileBytes = std::uintmax_t{1} << 32; ///< 4 GiB (clouds, label files)
inline constexpr std::uintmax_t kMaxTextFileBytes = std::uintmax_t{1} << 28;  ///< 256 MiB (calib, poses, times)
inline constexpr std::uintmax_t kMaxJsonFileBytes = std::uintmax_t{1} << 30;  ///< 1 GiB (manifests, info JSON)
inline constexpr std::size_t kMaxFramesPerSequence = 10'000'000;
inline constexpr std::int64_t kMaxImagePixels = std::int64_t{1} << 27;        ///< 134 Mpx per image

/// `text` with every byte that is not part of a well-formed UTF-8 sequence (RFC 3629: no
/// overlong forms, no surrogates, nothing above U+10FFFF) replaced by the four characters `\xHH`
/// (uppercase hex); valid text is returned unchanged. Every JSON writer of libsnow applies it to
/// names and paths (a folder name in Latin-1 becomes e.g. `seq_\xE9`), so JSON output is always
/// valid UTF-8 and the same bytes always give the same text (docs/robustness.md).
std::string escape_invalid_utf8(std::string_view text);

/// True when `text` is well-formed UTF-8 (then `escape_invalid_utf8(text) == text`).
bool is_valid_utf8(std::string_view text);

/// Result of reading a single point cloud file.
struct CloudReadResult {
  PointCloud cloud;                   ///< finite points only, in file order
  std::size_t dropped_nonfinite = 0;  ///< points with NaN/Inf coordinates that were removed
};

/// Reads a single cloud; format chosen by extension: `.bin` (KITTI float32 x,y,z,i),
/// `.pcd.bin` (nuScenes float32 x,y,z,i,ring), `.pcd` (ascii / binary / binary_compressed),
/// `.ply` (ascii / binary_little_endian), `.txt`/`.xyz` (x y z [i] per line). One bulk read per
/// binary file; NaN/Inf points are dropped and counted; a file with zero points is valid.
/// Throws IoError naming the file and the problem (see docs/formats.md for the caps).
CloudReadResult read_cloud(const std::filesystem::path& path);

/// Writes a cloud as KITTI `.bin` (x, y, z, intensity; 0 when absent), atomically.
void write_cloud_bin(const std::filesystem::path& path, const PointCloud& cloud);

/// Writes a cloud as binary little-endian PLY, atomically: one vertex element with `float x`,
/// `float y`, `float z` (and `float intensity` when the cloud has intensities); read back by
/// `read_cloud`. Used for global maps (`GlobalMapBuilder`, `snow_odometry --map`).
void write_cloud_ply(const std::filesystem::path& path, const PointCloud& cloud);

/// Poses, one per line. KITTI: 12 numbers (row-major 3x4). Throws IoError with the line number.
std::vector<Eigen::Isometry3d> read_poses_kitti(const std::filesystem::path& path);
/// TUM: `stamp_s tx ty tz qx qy qz qw`; `stamps_s` receives the stamps when non-null.
std::vector<Eigen::Isometry3d> read_poses_tum(const std::filesystem::path& path,
                                              std::vector<double>* stamps_s = nullptr);
/// Writes poses atomically (KITTI: 12 numbers per line, %.9g).
void write_poses_kitti(const std::filesystem::path& path, const std::vector<Eigen::Isometry3d>& poses);
/// Writes poses atomically in TUM format; `stamps_s.size()` must equal `poses.size()`.
void write_poses_tum(const std::filesystem::path& path, const std::vector<Eigen::Isometry3d>& poses,
                     const std::vector<double>& stamps_s);

/// A KITTI calibration file (odometry `P0: ...` or tracking/raw `key: values` / `key values`),
/// every key with its numbers. Keys are stored as written.
struct KittiCalib {
  std::map<std::string, std::vector<double>> values;
  /// The numbers of the first key present among `names` (alternative spellings, e.g.
  /// {"Tr_velo_to_cam", "Tr_velo_cam"}) with exactly `count` numbers; throws IoError naming the
  /// file and the key otherwise.
  [[nodiscard]] std::vector<double> at(std::initializer_list<const char*> names, std::size_t count) const;
  [[nodiscard]] bool has(const char* name) const { return values.count(name) != 0; }
  std::filesystem::path source;  ///< file it was read from (for messages)
};
/// Reads a KITTI calibration file. Lines are `key: n n n ...` or `key n n n ...`; blank lines are
/// skipped. Throws IoError naming the file and line on a malformed or non-finite number.
KittiCalib read_kitti_calib(const std::filesystem::path& path);

/// Converts KITTI odometry ground truth (T_world_cam0 per frame, world = cam0 at frame 0) to
/// LiDAR poses: T_world_lidar(i) = T_cam0_lidar^-1 * T_world_cam0(i) * T_cam0_lidar, so that
/// frame 0 is the identity when the camera pose of frame 0 is. `T_cam0_lidar` is the calib `Tr`.
std::vector<Eigen::Isometry3d> kitti_poses_cam0_to_lidar(
    const std::vector<Eigen::Isometry3d>& T_world_cam0, const Eigen::Isometry3d& T_cam0_lidar);

/// KITTI odometry ground truth, in both frames.
struct KittiGroundTruth {
  std::vector<Eigen::Isometry3d> T_world_cam0;   ///< as written in poses/SS.txt
  std::vector<Eigen::Isometry3d> T_world_lidar;  ///< converted with `kitti_poses_cam0_to_lidar`
  Eigen::Isometry3d T_cam0_lidar = Eigen::Isometry3d::Identity();  ///< calib `Tr`
};
/// Reads `poses_file` (KITTI format, camera-0 frame) and the `Tr` of `calib_file`.
KittiGroundTruth read_kitti_ground_truth(const std::filesystem::path& poses_file,
                                         const std::filesystem::path& calib_file);

/// SemanticKITTI `.label`: one uint32 per point (class low 16 bits, instance high 16 bits).
std::vector<std::uint32_t> read_labels(const std::filesystem::path& path);
void write_labels(const std::filesystem::path& path, const std::vector<std::uint32_t>& labels);

/// A recorded sequence, read frame by frame (no whole-sequence load).
/// Not thread-safe; `load` may be called in any order.
class Dataloader {
 public:
  virtual ~Dataloader() = default;
  /// Static description: frame count, cameras, what ground truth exists.
  [[nodiscard]] virtual const SequenceInfo& info() const = 0;
  [[nodiscard]] std::size_t size() const { return info().num_frames; }
  /// Reads frame `index` (0-based). Throws IoError naming the file on bad or missing data.
  [[nodiscard]] virtual Frame load(std::size_t index) = 0;
  /// Ground-truth `T_world_lidar` of every frame (empty when the sequence has none), without
  /// reading any cloud. Frame i's pose equals `load(i).T_world_lidar_gt`.
  [[nodiscard]] virtual std::vector<Eigen::Isometry3d> ground_truth_poses() const { return {}; }
  /// The cameras valid for frame `index`. Equal to `info().cameras` except where a dataset
  /// calibrates per frame (nuScenes `lidar2cam` folds in the ego motion between the LiDAR time
  /// and each exposure, so it changes from sample to sample; `info().cameras` holds frame 0's).
  [[nodiscard]] virtual std::vector<PinholeCamera> cameras_for_frame(std::size_t index) const {
    (void)index;
    return info().cameras;
  }
};

/// Opens a sequence, as kiss-icp users know it: `--dataloader NAME [--sequence ID] PATH`.
/// Names: "kitti" (odometry layout), "kitti_tracking", "nuscenes_info", "native",
/// "cloud" (a single cloud file, or a folder of them, no cameras).
/// Throws IoError / ConfigError naming the problem (unknown dataloader, sequence not found, ...).
std::unique_ptr<Dataloader> open_dataloader(const std::string& name,
                                            const std::filesystem::path& path,
                                            const std::string& sequence = {});

/// The names accepted by `open_dataloader`.
std::vector<std::string> dataloader_names();

}  // namespace snow
