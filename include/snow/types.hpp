// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "snow/camera.hpp"

namespace snow {

/// A LiDAR sweep in the sensor frame (x forward, y left, z up, metres), structure of arrays.
/// `xyz` is always filled; each optional channel is either empty or has exactly `xyz.size()`
/// entries. Invariant checked by `valid()`.
struct PointCloud {
  std::vector<Eigen::Vector3f> xyz;   ///< metres, LiDAR frame
  std::vector<float> intensity;       ///< reflectance as recorded (KITTI 0..1, nuScenes 0..255)
  std::vector<float> time_s;          ///< per-point time relative to `Frame::stamp_s`, seconds
  std::vector<std::uint16_t> ring;    ///< laser/beam index

  [[nodiscard]] std::size_t size() const { return xyz.size(); }
  [[nodiscard]] bool empty() const { return xyz.empty(); }
  [[nodiscard]] bool has_intensity() const { return !intensity.empty(); }
  [[nodiscard]] bool has_time() const { return !time_s.empty(); }
  [[nodiscard]] bool has_ring() const { return !ring.empty(); }
  /// True when every non-empty channel has one entry per point.
  [[nodiscard]] bool valid() const {
    const auto ok = [n = xyz.size()](std::size_t m) { return m == 0 || m == n; };
    return ok(intensity.size()) && ok(time_s.size()) && ok(ring.size());
  }
  /// Copies the points whose indices are given (in that order), with all their channels.
  [[nodiscard]] PointCloud select(const std::vector<std::size_t>& indices) const;
};

/// One camera image of a frame. Pixels are BGR (OpenCV order), 8 bit.
struct CameraImage {
  std::string camera;  ///< name of the camera in `SequenceInfo::cameras`
  cv::Mat3b bgr;       ///< image, rows = height_px
  double stamp_s = 0;  ///< exposure time, seconds (same clock as `Frame::stamp_s`)
};

/// One synchronized sample of a recorded sequence.
/// Time convention: `stamp_s` is the frame's reference time (for spinning LiDARs the instant the
/// sensor faces forward, i.e. mid-sweep, as in KITTI; nuScenes stamps the sweep's end, see
/// SequenceInfo::azimuth_zero_time_s); per-point `time_s` is relative to it.
struct Frame {
  std::size_t index = 0;   ///< 0-based position in the sequence
  double stamp_s = 0;      ///< seconds since the sequence start
  PointCloud cloud;        ///< LiDAR frame
  std::vector<CameraImage> images;  ///< zero or more, one per camera that has an image
  /// Ground-truth pose of the LiDAR at `stamp_s`, when the dataset provides one.
  std::optional<Eigen::Isometry3d> T_world_lidar_gt;
  std::size_t dropped_nonfinite = 0;  ///< NaN/Inf points removed by the reader

  /// The image of a camera, or nullptr.
  [[nodiscard]] const CameraImage* find_image(const std::string& camera) const {
    for (const auto& im : images) {
      if (im.camera == camera) return &im;
    }
    return nullptr;
  }
};

/// Static description of a recorded sequence, known before any frame is read.
struct SequenceInfo {
  std::string name;                     ///< e.g. "kitti/00"
  std::string dataloader;               ///< reader that produced it
  std::size_t num_frames = 0;           ///< frame count, known up front
  double frame_period_s = 0.1;          ///< nominal period between frames
  /// Duration of one LiDAR revolution, the time over which a sweep is skewed (azimuth-derived
  /// deskew times). Equal to `frame_period_s` when every sweep is a frame (KITTI, 10 Hz); the
  /// nuScenes keyframes come every 0.5 s from a 20 Hz sensor, so there it is 0.05 s.
  double sweep_period_s = 0.1;
  /// Time, relative to the frame stamp, at which the spinning LiDAR's laser points along the
  /// sensor's +x axis: the phase of azimuth-derived point times (azimuth_point_times). 0 when the
  /// stamp is the instant the sensor faces +x, mid-sweep (KITTI, native); nuScenes stamps
  /// LIDAR_TOP at the end of a clockwise sweep that starts and ends at -x, so -sweep_period_s/2.
  double azimuth_zero_time_s = 0.0;
  /// Elevation correction the sensor's scans need, degrees (OdometryConfig::
  /// vertical_correction_deg): 0.205 for the KITTI HDL-64 (KITTI odometry and raw/tracking), whose
  /// intrinsic calibration leaves each scan slightly flattened, as KISS-ICP's KITTI loaders correct
  /// it; 0 elsewhere.
  double vertical_correction_deg = 0.0;
  std::vector<PinholeCamera> cameras;   ///< calibrated cameras, may be empty
  bool has_ground_truth_poses = false;  ///< frames carry `T_world_lidar_gt`
  bool has_point_times = false;         ///< clouds carry `time_s`
  /// The provider already motion-compensated each sweep (KITTI odometry: a map aggregated from
  /// its scans is crispest without deskewing, docs/odometry.md); odometry should not deskew.
  bool motion_compensated = false;
  /// Pose of the LiDAR in the vehicle frame (x forward, y left, z up): identity for KITTI, whose
  /// Velodyne already is x-forward; nuScenes `lidar2ego`. The 4DSG's ego frame is the vehicle frame.
  Eigen::Isometry3d T_vehicle_lidar = Eigen::Isometry3d::Identity();

  /// Camera by name, or nullptr.
  [[nodiscard]] const PinholeCamera* find_camera(const std::string& camera_name) const {
    for (const auto& c : cameras) {
      if (c.name == camera_name) return &c;
    }
    return nullptr;
  }
};

/// Indices into `info.cameras` of the cameras that have a non-empty image in `frame`, in
/// `info.cameras` order: the cameras the pipeline can segment in this frame.
[[nodiscard]] std::vector<std::size_t> cameras_with_images(const SequenceInfo& info, const Frame& frame);

}  // namespace snow
