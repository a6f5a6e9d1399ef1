// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <string>
#include <vector>

#include <Eigen/Geometry>

namespace snow::app {

/// Reads a trajectory in KITTI (12 numbers per line) or TUM (8 numbers) format, told apart by
/// the first non-comment line. Errors are those of `read_poses_kitti` / `read_poses_tum`.
std::vector<Eigen::Isometry3d> read_poses_kitti_or_tum(const std::string& path);

}  // namespace snow::app
