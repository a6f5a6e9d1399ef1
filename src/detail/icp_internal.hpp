// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <vector>

#include "detail/odometry_parallel.hpp"
#include "snow/icp.hpp"

namespace snow::detail {

/// `align_points_to_map` on a caller-owned runner (LidarOdometry keeps one per instance).
/// `T_map_source_anchor`: the pose the soft band's prior pulls towards (IcpConfig::
/// degeneracy_soft_threshold), when this solve continues an earlier one that started from it
/// (a second pass after refreshed normals, a re-deskewed source); null = the guess. Without
/// it, each continuation would pull towards the previous pass's result and the weak
/// directions' steps would compound towards plain Gauss-Newton (1 - (1 - alpha)^passes).
IcpResult align_points_to_map(const std::vector<Eigen::Vector3d>& source, const VoxelHashMap& map,
                              const Eigen::Isometry3d& T_map_source_guess, const IcpConfig& config,
                              ChunkRunner& runner,
                              const Eigen::Isometry3d* T_map_source_anchor = nullptr);
/// Same on its own runner (config.num_threads), continuing from `T_map_source_anchor` (tests).
IcpResult align_points_to_map_continued(const std::vector<Eigen::Vector3d>& source,
                                        const VoxelHashMap& map,
                                        const Eigen::Isometry3d& T_map_source_guess,
                                        const IcpConfig& config,
                                        const Eigen::Isometry3d& T_map_source_anchor);

}  // namespace snow::detail
