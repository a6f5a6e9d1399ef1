// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "detail/label_overlap.hpp"

#include <cassert>
#include <limits>

#include "detail/min_cost_assignment.hpp"

namespace snow::detail {

std::size_t LabelOverlap::shared(std::uint32_t g, std::uint32_t e) const {
  const auto it = inter.find({g, e});
  return it == inter.end() ? 0 : it->second;
}

double LabelOverlap::iou(std::uint32_t g, std::uint32_t e) const {
  const std::size_t n = shared(g, e);
  if (n == 0) return 0.0;
  const std::size_t uni = gt.at(g).count + est.at(e).count - n;
  return static_cast<double>(n) / static_cast<double>(uni);
}

LabelOverlap label_overlap(std::span<const std::uint32_t> gt, std::span<const std::uint32_t> est,
                           std::span<const Eigen::Vector3f> xyz, const std::vector<bool>& evaluated) {
  assert(est.size() == gt.size());
  assert(xyz.empty() || xyz.size() == gt.size());
  assert(evaluated.empty() || evaluated.size() == gt.size());
  LabelOverlap o;
  for (std::size_t i = 0; i < gt.size(); ++i) {
    if (!evaluated.empty() && !evaluated[i]) continue;
    const std::uint32_t g = gt[i] >> 16U;
    const std::uint32_t e = est[i] >> 16U;
    const Eigen::Vector3d p = xyz.empty() ? Eigen::Vector3d::Zero() : Eigen::Vector3d(xyz[i].cast<double>());
    if (g != 0) {
      o.gt[g].count += 1;
      o.gt[g].sum += p;
    }
    if (e != 0) {
      o.est[e].count += 1;
      o.est[e].sum += p;
      if (g != 0) {
        ++o.inter[{g, e}];
      } else {
        ++o.est_on_stuff[e];
      }
    }
  }
  return o;
}

std::vector<std::pair<std::uint32_t, std::uint32_t>> match_by_iou(const LabelOverlap& overlap,
                                                                  std::span<const std::uint32_t> gt_ids,
                                                                  std::span<const std::uint32_t> est_ids,
                                                                  double min_iou) {
  const auto rows = static_cast<Eigen::Index>(gt_ids.size());
  const auto cols = static_cast<Eigen::Index>(est_ids.size());
  Eigen::MatrixXd cost = Eigen::MatrixXd::Constant(rows, cols, std::numeric_limits<double>::infinity());
  for (Eigen::Index a = 0; a < rows; ++a) {
    for (Eigen::Index b = 0; b < cols; ++b) {
      const double iou = overlap.iou(gt_ids[static_cast<std::size_t>(a)], est_ids[static_cast<std::size_t>(b)]);
      if (iou > min_iou) cost(a, b) = 1.0 - iou;
    }
  }
  // Admissible costs are < 1 − min_iou ≤ 0.5 < max_cost: every admissible pair is worth making.
  const std::vector<int> col = min_cost_assignment(cost, 2.0);
  std::vector<std::pair<std::uint32_t, std::uint32_t>> out;
  for (std::size_t a = 0; a < gt_ids.size(); ++a) {
    if (col[a] >= 0) out.emplace_back(gt_ids[a], est_ids[static_cast<std::size_t>(col[a])]);
  }
  return out;
}

}  // namespace snow::detail
