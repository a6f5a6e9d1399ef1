// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <algorithm>
#include <cstddef>
#include <numeric>
#include <vector>

namespace snow::detail {

/// Indices of the `cap` largest entries of `sizes` (ties: the lower index wins), in ascending
/// index order; every index when `sizes.size() <= cap`. Deterministic: the objects-per-frame cap
/// (PipelineConfig::max_objects_per_frame) drops the smallest proposals with it.
inline std::vector<std::size_t> keep_largest(const std::vector<std::size_t>& sizes, std::size_t cap) {
  std::vector<std::size_t> order(sizes.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  if (sizes.size() <= cap) return order;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return sizes[a] > sizes[b]; });
  order.resize(cap);
  std::sort(order.begin(), order.end());
  return order;
}

}  // namespace snow::detail
