// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

namespace snow::detail {

/// splitmix64 finaliser: the slot hash of libsnow's open-addressing voxel key sets (the odometry's
/// voxel-hash map and the global map builder).
inline std::uint64_t mix_voxel_key(std::uint64_t k) {
  k ^= k >> 30;
  k *= 0xbf58476d1ce4e5b9ULL;
  k ^= k >> 27;
  k *= 0x94d049bb133111ebULL;
  k ^= k >> 31;
  return k;
}

/// Range filter (min2 < |p|^2 < max2, strict) fused with `voxel_downsample_indices`: indices of
/// the first in-range point of each voxel, in input order, without materialising the filtered
/// cloud.
std::vector<std::size_t> range_filtered_voxel_indices(const std::vector<Eigen::Vector3f>& xyz,
                                                      double voxel_size_m, double min2_m2,
                                                      double max2_m2);

}  // namespace snow::detail
