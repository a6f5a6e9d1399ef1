// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace snow {

/// Rotation sense of a spinning LiDAR seen from above (z up).
enum class SpinDirection {
  kClockwise,         ///< Velodyne HDL-64/VLP-16, KITTI: behind -> left -> front -> right
  kCounterClockwise,  ///< the opposite sense
};

/// Per-point times of a spinning sensor derived from the azimuth, relative to the frame stamp:
/// t = azimuth_zero_time_s -+ period * atan2(y, x) / (2 pi) (- clockwise, + counter-clockwise).
/// `azimuth_zero_time_s` is the time at which the laser points along the sensor's +x axis
/// (SequenceInfo::azimuth_zero_time_s). A sweep of `sweep_period_s` starts and ends at -x
/// (azimuth +-pi), so times lie in azimuth_zero_time_s + [-period/2, +period/2). With the
/// default 0 (KITTI: the stamp is the instant the sensor faces forward, mid-sweep) this is
/// KISS-ICP's KITTI-raw timestamps s = 0.5 (1 - atan2(y,x)/pi); nuScenes LIDAR_TOP, stamped at
/// the sweep's end, takes -period/2.
std::vector<double> azimuth_point_times(const std::vector<Eigen::Vector3d>& points_lidar,
                                        double sweep_period_s,
                                        SpinDirection direction = SpinDirection::kClockwise,
                                        double azimuth_zero_time_s = 0.0);

/// Motion-compensates points under constant velocity: a point measured at time `times_s[i]` in
/// the sensor frame of that instant is expressed in the sensor frame at `reference_time_s`,
/// p_ref = exp(xi * (t - t_ref)) p_t, where `twist_per_s` = log(T_prev_curr) / dt is the body
/// twist [v; omega] per second (Sophus ordering, see se3_exp). Times share the stamp's origin.
std::vector<Eigen::Vector3d> deskew_points(const std::vector<Eigen::Vector3d>& points_lidar,
                                           const std::vector<double>& times_s,
                                           const Eigen::Matrix<double, 6, 1>& twist_per_s,
                                           double reference_time_s = 0.0);

/// Rotates every point by `angle_deg` about the axis p x z (the KITTI HDL-64 intrinsic
/// correction of IMLS-SLAM / CT-ICP / KISS-ICP, 0.205 deg): beams are tilted towards +z
/// proportionally to their elevation error. A zero angle returns the input.
std::vector<Eigen::Vector3d> apply_vertical_angle_correction(
    const std::vector<Eigen::Vector3d>& points_lidar, double angle_deg);

}  // namespace snow
