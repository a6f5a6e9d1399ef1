// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// --prior-map / --initial-pose of snow_odometry and snow_run.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace snow::app {

/// Parses --initial-pose: "x y z roll pitch yaw" (metres, degrees; R = Rz(yaw) Ry(pitch) Rx(roll))
/// or the 12 numbers of a KITTI pose line (row-major 3x4). Returns the error message (naming
/// the option and the offending token or count) on bad text, empty on success.
std::string parse_initial_pose(const std::string& text, Eigen::Isometry3d& T_map_lidar0);

/// Reads a prior map (any cloud file `read_cloud` reads, e.g. a `snow_odometry --map` PLY).
/// Throws IoError naming the file when it cannot be read or has no points.
std::vector<Eigen::Vector3d> read_prior_map(const std::string& path);

}  // namespace snow::app
