// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/voxel_map.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>

#include "detail/odometry_parallel.hpp"
#include "detail/voxel_internal.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

constexpr std::uint64_t kEmptySlot = std::numeric_limits<std::uint64_t>::max();

// 21 bits per axis (+-1,048,576 voxels) packed into 63 bits; never equals kEmptySlot.
std::uint64_t pack_key(int x, int y, int z) {
  constexpr std::int64_t kOffset = std::int64_t{1} << 20;
  constexpr std::uint64_t kMask = (std::uint64_t{1} << 21) - 1;
  const auto ux = static_cast<std::uint64_t>(x + kOffset) & kMask;
  const auto uy = static_cast<std::uint64_t>(y + kOffset) & kMask;
  const auto uz = static_cast<std::uint64_t>(z + kOffset) & kMask;
  return ux | (uy << 21) | (uz << 42);
}

std::size_t table_size_for(std::size_t n) {
  std::size_t size = 16;
  while (size < 2 * n) size <<= 1;
  return size;
}

// Saturating and NaN-safe (no undefined conversion): coordinates beyond +-2^30 voxels, far outside
// the packed key's range anyway, and NaN map to the limits. Callers skip non-finite points.
int floor_to_int(double v) {
  constexpr int kLimit = 1 << 30;
  const double f = std::floor(v);
  if (!(f > -kLimit)) return -kLimit;  // also NaN
  if (f > kLimit) return kLimit;
  return static_cast<int>(f);
}

// Open-addressing set of voxel keys, sized for `n` insertions: `insert_key` of the voxel holding
// `p` is true for the first point of each voxel (the downsampling rule: keep the first point).
class VoxelKeySet {
 public:
  VoxelKeySet(std::size_t n, double voxel_size_m)
      : slots_(table_size_for(n), kEmptySlot), mask_(slots_.size() - 1), inv_(1.0 / voxel_size_m) {}

  bool insert_voxel_of(const Eigen::Vector3d& p) {
    const std::uint64_t key =
        pack_key(floor_to_int(p.x() * inv_), floor_to_int(p.y() * inv_), floor_to_int(p.z() * inv_));
    std::size_t slot = detail::mix_voxel_key(key) & mask_;
    while (true) {
      if (slots_[slot] == kEmptySlot) {
        slots_[slot] = key;
        return true;
      }
      if (slots_[slot] == key) return false;
      slot = (slot + 1) & mask_;
    }
  }

 private:
  std::vector<std::uint64_t> slots_;
  std::size_t mask_;
  double inv_;
};

// Offsets of the Chebyshev shells around a voxel, shell r at index r (shell 0 = {0,0,0}).
constexpr int kMaxPrecomputedRings = 6;
const std::vector<std::vector<Eigen::Vector3i>>& ring_offsets() {
  static const std::vector<std::vector<Eigen::Vector3i>> rings = [] {
    std::vector<std::vector<Eigen::Vector3i>> out(kMaxPrecomputedRings + 1);
    for (int x = -kMaxPrecomputedRings; x <= kMaxPrecomputedRings; ++x) {
      for (int y = -kMaxPrecomputedRings; y <= kMaxPrecomputedRings; ++y) {
        for (int z = -kMaxPrecomputedRings; z <= kMaxPrecomputedRings; ++z) {
          const int r = std::max({std::abs(x), std::abs(y), std::abs(z)});
          out[static_cast<std::size_t>(r)].emplace_back(x, y, z);
        }
      }
    }
    return out;
  }();
  return rings;
}

}  // namespace

std::vector<std::size_t> voxel_downsample_indices(const std::vector<Eigen::Vector3d>& points,
                                                  double voxel_size_m) {
  SNOW_CHECK(voxel_size_m > 0, "voxel_downsample: voxel_size_m must be > 0");
  VoxelKeySet voxels(points.size(), voxel_size_m);
  std::vector<std::size_t> kept;
  kept.reserve(points.size() / 2);
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (points[i].allFinite() && voxels.insert_voxel_of(points[i])) kept.push_back(i);
  }
  return kept;
}

namespace detail {

std::vector<std::size_t> range_filtered_voxel_indices(const std::vector<Eigen::Vector3f>& xyz,
                                                      double voxel_size_m, double min2_m2,
                                                      double max2_m2) {
  SNOW_CHECK(voxel_size_m > 0, "voxel_downsample: voxel_size_m must be > 0");
  VoxelKeySet voxels(xyz.size(), voxel_size_m);
  std::vector<std::size_t> kept;
  kept.reserve(xyz.size() / 4);
  for (std::size_t i = 0; i < xyz.size(); ++i) {
    const Eigen::Vector3d p = xyz[i].cast<double>();
    const double d2 = p.squaredNorm();
    if (!(d2 > min2_m2 && d2 < max2_m2)) continue;  // also drops non-finite points
    if (voxels.insert_voxel_of(p)) kept.push_back(i);
  }
  return kept;
}

}  // namespace detail

std::vector<Eigen::Vector3d> voxel_downsample(const std::vector<Eigen::Vector3d>& points,
                                              double voxel_size_m) {
  const auto idx = voxel_downsample_indices(points, voxel_size_m);
  std::vector<Eigen::Vector3d> out;
  out.reserve(idx.size());
  for (std::size_t i : idx) out.push_back(points[i]);
  return out;
}

VoxelHashMap::VoxelHashMap(const VoxelMapConfig& config) : config_(config) {
  SNOW_CHECK(config_.voxel_size_m > 0, "VoxelHashMap: voxel_size_m must be > 0");
  SNOW_CHECK(config_.max_points_per_voxel > 0, "VoxelHashMap: max_points_per_voxel must be > 0");
  const double d = config_.min_point_distance_m >= 0
                       ? config_.min_point_distance_m
                       : std::sqrt(config_.voxel_size_m * config_.voxel_size_m /
                                   static_cast<double>(config_.max_points_per_voxel));
  min_point_distance2_m2_ = d * d;
  slot_keys_.assign(16, kEmptySlot);
  slot_values_.assign(16, 0);
  slot_mask_ = 15;
}

VoxelKey VoxelHashMap::key_of(const Eigen::Vector3d& p) const {
  const double inv = 1.0 / config_.voxel_size_m;
  return {floor_to_int(p.x() * inv), floor_to_int(p.y() * inv), floor_to_int(p.z() * inv)};
}

std::int64_t VoxelHashMap::find_slot(const VoxelKey& key) const {
  const std::uint64_t packed = pack_key(key.x(), key.y(), key.z());
  std::size_t slot = detail::mix_voxel_key(packed) & slot_mask_;
  while (true) {
    const std::uint64_t k = slot_keys_[slot];
    if (k == packed) return static_cast<std::int64_t>(slot_values_[slot]);
    if (k == kEmptySlot) return -1;
    slot = (slot + 1) & slot_mask_;
  }
}

void VoxelHashMap::insert_index(const VoxelKey& key, std::uint32_t voxel_index) {
  const std::uint64_t packed = pack_key(key.x(), key.y(), key.z());
  std::size_t slot = detail::mix_voxel_key(packed) & slot_mask_;
  while (slot_keys_[slot] != kEmptySlot) slot = (slot + 1) & slot_mask_;
  slot_keys_[slot] = packed;
  slot_values_[slot] = voxel_index;
}

void VoxelHashMap::rebuild_index() {
  const std::size_t size = table_size_for(voxels_.size() + 1);
  slot_keys_.assign(size, kEmptySlot);
  slot_values_.assign(size, 0);
  slot_mask_ = size - 1;
  for (std::size_t i = 0; i < voxels_.size(); ++i) {
    insert_index(voxels_[i].key, static_cast<std::uint32_t>(i));
  }
}

void VoxelHashMap::update_normal(Voxel& voxel, std::vector<Eigen::Vector3d>& scratch) const {
  voxel.planar = false;
  voxel.fitted = false;
  voxel.normal_at = update_counter_;
  const double radius = config_.normal_radius_m >= 0 ? config_.normal_radius_m : config_.voxel_size_m;
  const double r2 = radius * radius;
  const Eigen::Vector3d& center = voxel.points.front();
  scratch.clear();
  for (const Eigen::Vector3i& o : ring_offsets()[0]) {
    const std::int64_t found = find_slot(voxel.key + o);
    if (found >= 0) {
      for (const auto& p : voxels_[static_cast<std::size_t>(found)].points) {
        if ((p - center).squaredNorm() <= r2) scratch.push_back(p);
      }
    }
  }
  for (const Eigen::Vector3i& o : ring_offsets()[1]) {
    const std::int64_t found = find_slot(voxel.key + o);
    if (found >= 0) {
      for (const auto& p : voxels_[static_cast<std::size_t>(found)].points) {
        if ((p - center).squaredNorm() <= r2) scratch.push_back(p);
      }
    }
  }
  const std::size_t n = scratch.size();
  if (n < std::max<std::size_t>(3, config_.min_points_for_normal)) return;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : scratch) mean += p;
  mean /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : scratch) {
    const Eigen::Vector3d d = p - mean;
    cov += d * d.transpose();
  }
  cov /= static_cast<double>(n);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(cov);
  const Eigen::Vector3d ev = solver.eigenvalues();  // ascending
  if (ev(1) <= 0) return;
  voxel.normal = solver.eigenvectors().col(0).normalized();
  // A neighbourhood spread along one line (one scan ring, early in a map) has no normal: the
  // least-spread direction is any perpendicular of the line, and would claim information the
  // scene may not have.
  const bool finite = voxel.normal.allFinite();
  voxel.fitted = finite && ev(1) >= config_.planarity_ratio * ev(2);
  voxel.planar = finite && ev(0) <= config_.planarity_ratio * ev(1);
}

void VoxelHashMap::add_points(const std::vector<Eigen::Vector3d>& points_world) {
  add_points(points_world, nullptr);
}

void VoxelHashMap::add_points(const std::vector<Eigen::Vector3d>& points_world,
                              detail::ChunkRunner* runner, bool defer_normals) {
  ++update_counter_;
  std::vector<std::uint32_t> dirty;
  std::vector<char> is_dirty(voxels_.size(), 0);
  for (const auto& p : points_world) {
    if (!p.allFinite()) continue;  // a NaN or infinite point has no voxel
    const VoxelKey key = key_of(p);
    const std::int64_t found = find_slot(key);
    if (found < 0) {
      if (2 * (voxels_.size() + 1) > slot_keys_.size()) {
        rebuild_index();  // grows the table; keeps the load factor at most 1/2
      }
      Voxel voxel;
      voxel.key = key;
      voxel.points.reserve(config_.max_points_per_voxel);
      voxel.points.push_back(p);
      voxel.modified_at = update_counter_;
      const auto index = static_cast<std::uint32_t>(voxels_.size());
      voxels_.push_back(std::move(voxel));
      insert_index(key, index);
      is_dirty.push_back(1);
      dirty.push_back(index);
      continue;
    }
    const auto index = static_cast<std::size_t>(found);
    Voxel& voxel = voxels_[index];
    if (voxel.points.size() >= config_.max_points_per_voxel) continue;
    const bool too_close = std::any_of(voxel.points.begin(), voxel.points.end(), [&](const auto& q) {
      return (q - p).squaredNorm() < min_point_distance2_m2_;
    });
    if (too_close) continue;
    voxel.points.push_back(p);
    voxel.modified_at = update_counter_;
    if (is_dirty[index] == 0) {
      is_dirty[index] = 1;
      dirty.push_back(static_cast<std::uint32_t>(index));
    }
  }
  if (defer_normals) return;
  // Each voxel's normal reads the (now fixed) points and writes only that voxel: any chunking
  // gives the same result.
  constexpr std::size_t kChunk = 256;
  const std::size_t chunks = (dirty.size() + kChunk - 1) / kChunk;
  const auto body = [&](std::size_t c) {
    std::vector<Eigen::Vector3d> scratch;
    scratch.reserve(256);
    const std::size_t end = std::min(dirty.size(), (c + 1) * kChunk);
    for (std::size_t k = c * kChunk; k < end; ++k) update_normal(voxels_[dirty[k]], scratch);
  };
  if (runner != nullptr) {
    runner->for_each_chunk(chunks, body);
  } else {
    for (std::size_t c = 0; c < chunks; ++c) body(c);
  }
}

void VoxelHashMap::remove_far(const Eigen::Vector3d& origin_world, double max_distance_m) {
  const double max2 = max_distance_m * max_distance_m;
  const auto far = [&](const Voxel& v) {
    return (v.points.front() - origin_world).squaredNorm() >= max2;
  };
  const auto it = std::remove_if(voxels_.begin(), voxels_.end(), far);
  if (it == voxels_.end()) return;
  voxels_.erase(it, voxels_.end());
  rebuild_index();
}

void VoxelHashMap::clear() {
  voxels_.clear();
  rebuild_index();
}

VoxelHashMap::Nearest VoxelHashMap::nearest_impl(const Eigen::Vector3d& query_world,
                                                 double max_distance_m, int max_rings) const {
  Nearest best;
  if (voxels_.empty() || !(max_distance_m > 0)) return best;
  const double v = config_.voxel_size_m;
  const VoxelKey c = key_of(query_world);
  const Eigen::Vector3d lo = c.cast<double>() * v;
  const Eigen::Vector3d in_lo = query_world - lo;            // in [0, v)
  const double face = std::min(in_lo.minCoeff(), (Eigen::Vector3d::Constant(v) - in_lo).minCoeff());
  double best2 = max_distance_m * max_distance_m;
  const int rings = std::clamp(max_rings, 0, kMaxPrecomputedRings);
  const auto& offsets = ring_offsets();
  for (int r = 0; r <= rings; ++r) {
    if (r > 0) {
      const double bound = static_cast<double>(r - 1) * v + face;
      if (bound * bound >= best2) break;
    }
    for (const Eigen::Vector3i& o : offsets[static_cast<std::size_t>(r)]) {
      double box2 = 0;
      for (int a = 0; a < 3; ++a) {
        double d = 0;
        if (o(a) > 0) {
          d = static_cast<double>(o(a)) * v - in_lo(a);
        } else if (o(a) < 0) {
          d = in_lo(a) + static_cast<double>(-o(a) - 1) * v;
        }
        box2 += d * d;
      }
      if (box2 >= best2) continue;
      const std::int64_t found = find_slot(c + o);
      if (found < 0) continue;
      const Voxel& voxel = voxels_[static_cast<std::size_t>(found)];
      for (const auto& p : voxel.points) {
        const double d2 = (p - query_world).squaredNorm();
        if (d2 < best2) {
          best2 = d2;
          best.voxel = found;
          best.point = &p;
        }
      }
    }
  }
  best.distance2 = best2;
  return best;
}

std::optional<MapNeighbor> VoxelHashMap::nearest(const Eigen::Vector3d& query_world,
                                                 double max_distance_m, int max_rings) const {
  const Nearest n = nearest_impl(query_world, max_distance_m, max_rings);
  if (n.point == nullptr) return std::nullopt;
  MapNeighbor out;
  out.point = *n.point;
  out.distance_m = std::sqrt(n.distance2);
  const Voxel& voxel = voxels_[static_cast<std::size_t>(n.voxel)];
  if (voxel.planar) out.normal = voxel.normal;
  if (voxel.fitted) out.fit_normal = voxel.normal;
  return out;
}

bool VoxelHashMap::normal_stale(const Voxel& voxel) const {
  if (voxel.normal_at == 0) return true;
  for (int r = 0; r <= 1; ++r) {
    for (const Eigen::Vector3i& o : ring_offsets()[static_cast<std::size_t>(r)]) {
      const std::int64_t found = find_slot(voxel.key + o);
      if (found >= 0 && voxels_[static_cast<std::size_t>(found)].modified_at > voxel.normal_at) {
        return true;
      }
    }
  }
  return false;
}

void VoxelHashMap::refresh_normals_near(const std::vector<Eigen::Vector3d>& queries_world,
                                        double max_distance_m, int max_rings,
                                        detail::ChunkRunner* runner) {
  constexpr std::size_t kChunk = 128;
  const std::size_t chunks = (queries_world.size() + kChunk - 1) / kChunk;
  std::vector<std::int64_t> hit(queries_world.size(), -1);
  const auto find_body = [&](std::size_t c) {
    const std::size_t end = std::min(queries_world.size(), (c + 1) * kChunk);
    for (std::size_t i = c * kChunk; i < end; ++i) {
      hit[i] = nearest_impl(queries_world[i], max_distance_m, max_rings).voxel;
    }
  };
  if (runner != nullptr) {
    runner->for_each_chunk(chunks, find_body);
  } else {
    for (std::size_t c = 0; c < chunks; ++c) find_body(c);
  }
  std::sort(hit.begin(), hit.end());
  hit.erase(std::unique(hit.begin(), hit.end()), hit.end());
  std::vector<std::uint32_t> todo;
  for (std::int64_t h : hit) {
    if (h >= 0 && normal_stale(voxels_[static_cast<std::size_t>(h)])) {
      todo.push_back(static_cast<std::uint32_t>(h));
    }
  }
  const std::size_t todo_chunks = (todo.size() + kChunk - 1) / kChunk;
  const auto normal_body = [&](std::size_t c) {
    std::vector<Eigen::Vector3d> scratch;
    scratch.reserve(256);
    const std::size_t end = std::min(todo.size(), (c + 1) * kChunk);
    for (std::size_t k = c * kChunk; k < end; ++k) update_normal(voxels_[todo[k]], scratch);
  };
  if (runner != nullptr) {
    runner->for_each_chunk(todo_chunks, normal_body);
  } else {
    for (std::size_t c = 0; c < todo_chunks; ++c) normal_body(c);
  }
}

std::vector<Eigen::Vector3d> VoxelHashMap::points() const {
  std::vector<Eigen::Vector3d> out;
  out.reserve(num_points());
  for (const auto& v : voxels_) out.insert(out.end(), v.points.begin(), v.points.end());
  return out;
}

std::size_t VoxelHashMap::num_points() const {
  std::size_t n = 0;
  for (const auto& v : voxels_) n += v.points.size();
  return n;
}

}  // namespace snow
