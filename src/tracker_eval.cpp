// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/tracker_eval.hpp"

#include <cmath>
#include <cstdio>
#include <string>
#include <vector>
#include <limits>
#include <map>

#include "detail/label_overlap.hpp"
#include "detail/min_cost_assignment.hpp"
#include "snow/error.hpp"

namespace snow {

std::string TrackingMetrics::brief_report() const {
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "IDF1 %.3f IDP %.3f IDR %.3f IDSW %zu FRAG %zu MOTA %.3f MOTP %.3f m FN %zu FP %zu "
                "GT %zu/%zu traj HYP %zu/%zu traj",
                idf1, idp, idr, id_switches, fragmentations, mota, motp_m, misses, false_positives,
                gt_detections, gt_trajectories, hyp_detections, hyp_trajectories);
  return buf;
}

namespace {

/// The candidate matches of one frame: `cost(i, j)` for GT object i and hypothesis j, +inf when
/// the pair may not match; `error(i, j)` is what MOTP averages over the matched pairs.
struct CandidateFrame {
  std::vector<std::uint32_t> gt_ids;
  std::vector<std::uint32_t> hyp_ids;
  Eigen::MatrixXd cost;
  Eigen::MatrixXd error;
};

/// CLEAR-MOT and IDF1 over candidate frames; `max_cost` bounds every admissible cost.
TrackingMetrics evaluate_candidates(std::span<const CandidateFrame> frames, double max_cost) {
  TrackingMetrics m;
  std::map<std::uint32_t, std::uint32_t> last_match;  // gt id -> hyp id of its last match
  std::map<std::uint32_t, bool> tracked_before;       // gt id -> was it matched in its last frame
  std::map<std::uint32_t, bool> ever_tracked;
  std::map<std::uint32_t, std::size_t> gt_count, hyp_count;
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::size_t> co;  // (gt, hyp) -> admissible frames
  std::map<std::uint32_t, std::uint32_t> prev_frame;  // gt id -> hyp id matched in the previous frame
  double error_sum = 0;
  const auto admissible = [](const CandidateFrame& f, std::size_t i, std::size_t j) {
    return std::isfinite(f.cost(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)));
  };

  for (const CandidateFrame& f : frames) {
    const std::size_t n_gt = f.gt_ids.size();
    const std::size_t n_hyp = f.hyp_ids.size();
    m.gt_detections += n_gt;
    m.hyp_detections += n_hyp;
    for (const std::uint32_t g : f.gt_ids) ++gt_count[g];
    for (const std::uint32_t h : f.hyp_ids) ++hyp_count[h];
    for (std::size_t i = 0; i < n_gt; ++i) {
      for (std::size_t j = 0; j < n_hyp; ++j) {
        if (admissible(f, i, j)) ++co[{f.gt_ids[i], f.hyp_ids[j]}];
      }
    }
    // CLEAR-MOT matching: keep still-valid correspondences of the previous frame.
    std::vector<int> hyp_of_gt(n_gt, -1);
    std::vector<bool> hyp_used(n_hyp, false);
    for (std::size_t i = 0; i < n_gt; ++i) {
      const auto it = prev_frame.find(f.gt_ids[i]);
      if (it == prev_frame.end()) continue;
      for (std::size_t j = 0; j < n_hyp; ++j) {
        if (!hyp_used[j] && f.hyp_ids[j] == it->second && admissible(f, i, j)) {
          hyp_of_gt[i] = static_cast<int>(j);
          hyp_used[j] = true;
          break;
        }
      }
    }
    std::vector<std::size_t> free_gt, free_hyp;
    for (std::size_t i = 0; i < n_gt; ++i) {
      if (hyp_of_gt[i] < 0) free_gt.push_back(i);
    }
    for (std::size_t j = 0; j < n_hyp; ++j) {
      if (!hyp_used[j]) free_hyp.push_back(j);
    }
    Eigen::MatrixXd cost(static_cast<Eigen::Index>(free_gt.size()), static_cast<Eigen::Index>(free_hyp.size()));
    for (std::size_t a = 0; a < free_gt.size(); ++a) {
      for (std::size_t b = 0; b < free_hyp.size(); ++b) {
        cost(static_cast<Eigen::Index>(a), static_cast<Eigen::Index>(b)) =
            f.cost(static_cast<Eigen::Index>(free_gt[a]), static_cast<Eigen::Index>(free_hyp[b]));
      }
    }
    // Every admissible pair is worth making (cost below 2·max_cost), cheaper pairs preferred.
    const auto col = detail::min_cost_assignment(cost, 2.0 * max_cost + 1.0);
    for (std::size_t a = 0; a < free_gt.size(); ++a) {
      if (col[a] >= 0) hyp_of_gt[free_gt[a]] = static_cast<int>(free_hyp[static_cast<std::size_t>(col[a])]);
    }
    std::map<std::uint32_t, std::uint32_t> this_frame;
    std::size_t matched = 0;
    for (std::size_t i = 0; i < n_gt; ++i) {
      const std::uint32_t gid = f.gt_ids[i];
      if (hyp_of_gt[i] < 0) {
        ++m.misses;
        tracked_before[gid] = false;
        continue;
      }
      const auto j = static_cast<std::size_t>(hyp_of_gt[i]);
      const std::uint32_t hid = f.hyp_ids[j];
      ++matched;
      error_sum += f.error(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j));
      const auto lm = last_match.find(gid);
      if (lm != last_match.end() && lm->second != hid) ++m.id_switches;
      if (ever_tracked[gid] && !tracked_before[gid]) ++m.fragmentations;
      last_match[gid] = hid;
      tracked_before[gid] = true;
      ever_tracked[gid] = true;
      this_frame[gid] = hid;
    }
    m.matches += matched;
    m.false_positives += n_hyp - matched;
    prev_frame = std::move(this_frame);
  }
  m.gt_trajectories = gt_count.size();
  m.hyp_trajectories = hyp_count.size();
  if (m.gt_detections > 0) {
    m.mota = 1.0 - static_cast<double>(m.misses + m.false_positives + m.id_switches) /
                       static_cast<double>(m.gt_detections);
  }
  if (m.matches > 0) m.motp_m = error_sum / static_cast<double>(m.matches);

  // IDF1: maximise Σ IDTP over a one-to-one trajectory matching. Pair cost 1 − IDTP/(max+1) is
  // in (0, 1]; leaving both unpaired costs 1, so the minimum-cost matching maximises Σ IDTP.
  std::vector<std::uint32_t> gids, hids;
  for (const auto& [id, n] : gt_count) gids.push_back(id);
  for (const auto& [id, n] : hyp_count) hids.push_back(id);
  std::size_t max_co = 0;
  for (const auto& [k, n] : co) max_co = std::max(max_co, n);
  Eigen::MatrixXd c = Eigen::MatrixXd::Constant(static_cast<Eigen::Index>(gids.size()),
                                                static_cast<Eigen::Index>(hids.size()),
                                                std::numeric_limits<double>::infinity());
  std::map<std::uint32_t, Eigen::Index> col_of;
  for (std::size_t b = 0; b < hids.size(); ++b) col_of[hids[b]] = static_cast<Eigen::Index>(b);
  std::map<std::uint32_t, Eigen::Index> row_of;
  for (std::size_t a = 0; a < gids.size(); ++a) row_of[gids[a]] = static_cast<Eigen::Index>(a);
  for (const auto& [k, n] : co) {
    c(row_of[k.first], col_of[k.second]) = 1.0 - static_cast<double>(n) / static_cast<double>(max_co + 1);
  }
  const auto pair = detail::min_cost_assignment(c, 1.0);
  std::size_t idtp = 0;
  for (std::size_t a = 0; a < gids.size(); ++a) {
    if (pair[a] < 0) continue;
    const auto it = co.find({gids[a], hids[static_cast<std::size_t>(pair[a])]});
    if (it != co.end()) idtp += it->second;
  }
  if (m.gt_detections + m.hyp_detections > 0) {
    m.idf1 = 2.0 * static_cast<double>(idtp) / static_cast<double>(m.gt_detections + m.hyp_detections);
  }
  if (m.hyp_detections > 0) m.idp = static_cast<double>(idtp) / static_cast<double>(m.hyp_detections);
  if (m.gt_detections > 0) m.idr = static_cast<double>(idtp) / static_cast<double>(m.gt_detections);
  return m;
}

}  // namespace

TrackingMetrics evaluate_tracking(std::span<const TrackingFrame> frames, double match_radius_m) {
  SNOW_CHECK(match_radius_m > 0, "evaluate_tracking: match radius must be > 0");
  std::vector<CandidateFrame> candidates(frames.size());
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const TrackingFrame& f = frames[k];
    CandidateFrame& c = candidates[k];
    for (const auto& g : f.gt) c.gt_ids.push_back(g.id);
    for (const auto& h : f.hyp) c.hyp_ids.push_back(h.id);
    c.error.resize(static_cast<Eigen::Index>(f.gt.size()), static_cast<Eigen::Index>(f.hyp.size()));
    for (std::size_t i = 0; i < f.gt.size(); ++i) {
      for (std::size_t j = 0; j < f.hyp.size(); ++j) {
        c.error(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) = (f.gt[i].p_world - f.hyp[j].p_world).norm();
      }
    }
    c.cost = c.error.unaryExpr([match_radius_m](double d) {
      return d <= match_radius_m ? d : std::numeric_limits<double>::infinity();
    });
  }
  return evaluate_candidates(candidates, match_radius_m);
}

LabelTrackingMetrics evaluate_tracking_labels(std::span<const LabelTrackingFrame> frames,
                                              const LabelTrackingConfig& config) {
  if (!(config.min_iou >= 0.5 && config.min_iou < 1.0)) {
    throw ConfigError("tracking evaluation: min_iou must lie in [0.5, 1), got " + std::to_string(config.min_iou));
  }
  LabelTrackingMetrics out;
  std::vector<CandidateFrame> candidates(frames.size());
  double iou_sum = 0;
  std::size_t iou_n = 0;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const LabelTrackingFrame& f = frames[k];
    const std::size_t n = f.gt.size();
    if (f.est.size() != n || f.xyz.size() != n || (!f.evaluated.empty() && f.evaluated.size() != n)) {
      throw Error("tracking evaluation: frame " + std::to_string(k) + " has " + std::to_string(n) +
                  " GT labels but " + std::to_string(f.est.size()) + " estimated labels, " +
                  std::to_string(f.xyz.size()) + " points and " + std::to_string(f.evaluated.size()) +
                  " evaluation flags");
    }
    // Point sets (evaluated points only) per GT and estimated instance.
    const detail::LabelOverlap ov = detail::label_overlap(f.gt, f.est, f.xyz, f.evaluated);
    CandidateFrame& c = candidates[k];
    for (const auto& [g, s] : ov.gt) {
      if (s.count >= config.min_gt_points) c.gt_ids.push_back(g);
    }
    // A hypothesis is a don't-care when it does not overlap a counted GT instance enough to match
    // and most of its points lie on stuff or on GT instances too small to count.
    for (const auto& [e, s] : ov.est) {
      std::size_t on_counted = 0;
      bool can_match = false;
      for (const std::uint32_t g : c.gt_ids) {
        on_counted += ov.shared(g, e);
        can_match = can_match || ov.iou(g, e) > config.min_iou;
      }
      if (!can_match && 2 * on_counted < s.count) {
        ++out.ignored_hypotheses;
        continue;
      }
      c.hyp_ids.push_back(e);
    }
    const auto rows = static_cast<Eigen::Index>(c.gt_ids.size());
    const auto cols = static_cast<Eigen::Index>(c.hyp_ids.size());
    c.cost = Eigen::MatrixXd::Constant(rows, cols, std::numeric_limits<double>::infinity());
    c.error = Eigen::MatrixXd::Zero(rows, cols);
    for (Eigen::Index a = 0; a < rows; ++a) {
      const std::uint32_t g = c.gt_ids[static_cast<std::size_t>(a)];
      for (Eigen::Index b = 0; b < cols; ++b) {
        const std::uint32_t e = c.hyp_ids[static_cast<std::size_t>(b)];
        const double iou = ov.iou(g, e);
        if (iou <= config.min_iou) continue;
        c.cost(a, b) = 1.0 - iou;
        c.error(a, b) = (ov.gt.at(g).centroid() - ov.est.at(e).centroid()).norm();
        iou_sum += iou;  // pairs with IoU > 0.5 are unique per row and column: each is a match
        ++iou_n;
      }
    }
  }
  out.mot = evaluate_candidates(candidates, 1.0);
  out.mean_iou = iou_n > 0 ? iou_sum / static_cast<double>(iou_n) : 0.0;
  return out;
}

}  // namespace snow
