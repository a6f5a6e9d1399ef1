// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/global_map.hpp"

#include <cmath>
#include <limits>
#include <optional>
#include <string>

#include "detail/voxel_internal.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

constexpr std::uint64_t kEmptySlot = std::numeric_limits<std::uint64_t>::max();
constexpr double kKeyLimit = static_cast<double>(std::int64_t{1} << 20);

// 21 bits per axis: voxel coordinates in [-2^20, 2^20) are packed without wrapping (at 0.2 m,
// +-209 km around the origin); anything else (non-finite, farther) has no key. A packed key is
// below 2^63, so it never equals kEmptySlot.
std::optional<std::uint64_t> voxel_key(const Eigen::Vector3d& p, double inv_voxel) {
  std::uint64_t key = 0;
  for (int a = 0; a < 3; ++a) {
    const double s = std::floor(p(a) * inv_voxel);
    if (!(s >= -kKeyLimit && s < kKeyLimit)) return std::nullopt;  // also NaN
    const auto u = static_cast<std::uint64_t>(static_cast<std::int64_t>(s) + (std::int64_t{1} << 20));
    key |= u << (21 * a);
  }
  return key;
}

}  // namespace

void validate(const GlobalMapConfig& config) {
  if (!(config.voxel_size_m > 0) || !std::isfinite(config.voxel_size_m)) {
    throw ConfigError("global_map.voxel_size_m must be > 0, got " + std::to_string(config.voxel_size_m));
  }
}

bool GlobalMapBuilder::KeySet::insert(std::uint64_t key) {
  if (2 * (size_ + 1) > slots_.size()) grow();
  const std::size_t mask = slots_.size() - 1;
  for (std::size_t slot = detail::mix_voxel_key(key) & mask;; slot = (slot + 1) & mask) {
    if (slots_[slot] == kEmptySlot) {
      slots_[slot] = key;
      ++size_;
      return true;
    }
    if (slots_[slot] == key) return false;
  }
}

void GlobalMapBuilder::KeySet::grow() {
  std::vector<std::uint64_t> old = std::move(slots_);
  slots_.assign(old.empty() ? 1024 : 2 * old.size(), kEmptySlot);
  const std::size_t mask = slots_.size() - 1;
  for (const std::uint64_t key : old) {
    if (key == kEmptySlot) continue;
    std::size_t slot = detail::mix_voxel_key(key) & mask;
    while (slots_[slot] != kEmptySlot) slot = (slot + 1) & mask;
    slots_[slot] = key;
  }
}

GlobalMapBuilder::GlobalMapBuilder(const GlobalMapConfig& config) : config_(config) {
  validate(config_);
}

void GlobalMapBuilder::add_frame(std::size_t frame, const std::vector<Eigen::Vector3d>& points_lidar,
                                 const Eigen::Isometry3d& T_world_lidar) {
  SNOW_CHECK(!any_frame_ || frame > last_frame_,
             "GlobalMapBuilder::add_frame: frames must arrive in increasing order");
  SNOW_CHECK(frame <= std::numeric_limits<std::uint32_t>::max(),
             "GlobalMapBuilder::add_frame: frame index beyond 2^32");
  any_frame_ = true;
  last_frame_ = frame;
  const double inv = 1.0 / config_.voxel_size_m;
  for (const Eigen::Vector3d& p : points_lidar) {
    // The voxel of the point as stored (float), so that `map` with the same poses keeps it.
    const Eigen::Vector3f p_lidar = p.cast<float>();
    const auto key = voxel_key(T_world_lidar * p_lidar.cast<double>(), inv);
    if (!key || !p.allFinite()) {
      ++skipped_;
      continue;
    }
    if (keys_.insert(*key)) entries_.push_back({static_cast<std::uint32_t>(frame), p_lidar});
  }
}

void GlobalMapBuilder::add_odometry_frame(const LidarOdometry& odometry,
                                          const OdometryFrameResult& result,
                                          const Eigen::Isometry3d& T_world_lidar) {
  SNOW_CHECK(!odometry.poses().empty(), "GlobalMapBuilder::add_odometry_frame: no frame registered");
  const std::size_t index = odometry.poses().size() - 1;
  if (result.revised_poses > 0 && !odometry.revised_frame_points().empty()) {
    // The refinement re-deskewed frames 0..index and moved their poses: take both. (A first
    // localisation in a prior map moves poses only; map() places every frame with its final one.)
    const auto& revised = odometry.revised_frame_points();
    SNOW_CHECK(revised.size() == index + 1,
               "GlobalMapBuilder::add_odometry_frame: revised frames do not match the poses");
    pending_.clear();
    for (std::size_t k = 0; k < revised.size(); ++k) add_frame(k, revised[k], odometry.poses()[k]);
    return;
  }
  const std::size_t startup = odometry.config().startup_refine_frames;
  if (!odometry.has_prior_map() && startup > 0 && index < startup) {
    pending_.push_back({index, odometry.last_frame_points()});
    return;
  }
  add_frame(index, odometry.last_frame_points(), T_world_lidar);
}

PointCloud GlobalMapBuilder::map(const std::vector<Eigen::Isometry3d>& T_world_lidar) const {
  const auto covers = [&](std::size_t frame) { return frame < T_world_lidar.size(); };
  SNOW_CHECK(!any_frame_ || covers(last_frame_), "GlobalMapBuilder::map: fewer poses than frames");
  for (const auto& f : pending_) {
    SNOW_CHECK(covers(f.frame), "GlobalMapBuilder::map: fewer poses than frames");
  }
  PointCloud out;
  KeySet keys;
  const double inv = 1.0 / config_.voxel_size_m;
  const auto keep = [&](const Eigen::Vector3d& p_world) {
    const auto key = voxel_key(p_world, inv);
    if (key && keys.insert(*key)) out.xyz.push_back(p_world.cast<float>());
  };
  // Merge the pending frames and the kept points in frame order.
  std::size_t e = 0;
  for (const auto& f : pending_) {
    for (; e < entries_.size() && entries_[e].frame < f.frame; ++e) {
      keep(T_world_lidar[entries_[e].frame] * entries_[e].p_lidar.cast<double>());
    }
    for (const auto& p : f.points_lidar) {
      if (p.allFinite()) keep(T_world_lidar[f.frame] * p.cast<float>().cast<double>());
    }
  }
  for (; e < entries_.size(); ++e) {
    keep(T_world_lidar[entries_[e].frame] * entries_[e].p_lidar.cast<double>());
  }
  return out;
}

}  // namespace snow
