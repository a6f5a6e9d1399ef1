// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/tracker.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "detail/min_cost_assignment.hpp"
#include "snow/error.hpp"

namespace snow {

void validate(const TrackerConfig& config) {
  const auto positive = [](double v, const char* name) {
    if (!(v > 0.0)) throw ConfigError(std::string("tracker.") + name + " must be > 0, got " + std::to_string(v));
  };
  const auto nonneg = [](double v, const char* name) {
    if (!(v >= 0.0)) throw ConfigError(std::string("tracker.") + name + " must be >= 0, got " + std::to_string(v));
  };
  if (config.window_size < 1) throw ConfigError("tracker.window_size must be >= 1, got 0");
  positive(config.max_speed_mps, "max_speed_mps");
  nonneg(config.gate_slack_m, "gate_slack_m");
  nonneg(config.reid_horizon_s, "reid_horizon_s");
  positive(config.distance_scale_m, "distance_scale_m");
  nonneg(config.max_accel_mps2, "max_accel_mps2");
  nonneg(config.stationary_penalty_m, "stationary_penalty_m");
  nonneg(config.weight_distance, "weight_distance");
  nonneg(config.weight_shape, "weight_shape");
  nonneg(config.weight_appearance, "weight_appearance");
  positive(config.max_cost, "max_cost");
  positive(config.velocity_baseline_s, "velocity_baseline_s");
  validate(config.graph, "tracker.graph");
}

double shape_distance(const ShapeToken& a, const ShapeToken& b) {
  const Eigen::Vector3d ea = a.extent_m().cwiseMax(0.0);
  const Eigen::Vector3d eb = b.extent_m().cwiseMax(0.0);
  const double denom = ea.cwiseMax(eb).sum();
  if (denom <= 0.0) return 0.0;
  return (ea - eb).cwiseAbs().sum() / denom;
}

double appearance_distance(const StepToken& a, const StepToken& b) {
  if (!a.embedding.empty() && a.embedding.size() == b.embedding.size()) {
    double dot = 0, na = 0, nb = 0;
    for (std::size_t k = 0; k < a.embedding.size(); ++k) {
      dot += static_cast<double>(a.embedding[k]) * static_cast<double>(b.embedding[k]);
      na += static_cast<double>(a.embedding[k]) * static_cast<double>(a.embedding[k]);
      nb += static_cast<double>(b.embedding[k]) * static_cast<double>(b.embedding[k]);
    }
    if (na > 0 && nb > 0) return std::clamp((1.0 - dot / std::sqrt(na * nb)) / 2.0, 0.0, 1.0);
  }
  if (!a.colour_histogram.empty() && a.colour_histogram.size() == b.colour_histogram.size()) {
    double bc = 0;  // Bhattacharyya coefficient
    for (std::size_t k = 0; k < a.colour_histogram.size(); ++k) {
      bc += std::sqrt(std::max(0.0, static_cast<double>(a.colour_histogram[k])) *
                      std::max(0.0, static_cast<double>(b.colour_histogram[k])));
    }
    return std::sqrt(std::max(0.0, 1.0 - std::min(bc, 1.0)));
  }
  return -1.0;
}

Tracker::Tracker(TrackerConfig config) : config_(std::move(config)) { validate(config_); }

void Tracker::reset() {
  tracks_.clear();
  frames_.clear();
  last_id_ = 0;
  have_frame_ = false;
  last_frame_index_ = 0;
}

ObjectId Tracker::next_id() {
  // Ids must fit the 16-bit instance field of .label files. After 65535 the smallest id that no
  // retained track uses is recycled (terminated tracks that left the window are forgotten).
  constexpr ObjectId kMaxId = 65535;
  if (last_id_ < kMaxId) return ++last_id_;
  ObjectId candidate = 1;
  for (const auto& t : tracks_) {  // ascending ids
    if (t.track.id == candidate) {
      ++candidate;
    } else if (t.track.id > candidate) {
      break;
    }
  }
  SNOW_CHECK(candidate <= kMaxId, "tracker: more than 65535 live tracks");
  return candidate;
}

TrackerUpdate Tracker::update(std::size_t frame_index, double stamp_s,
                              const Eigen::Isometry3d& T_world_ego, std::vector<StepToken> tokens) {
  SNOW_CHECK(!have_frame_ || frame_index > last_frame_index_,
             "tracker: frame indices must increase from update to update");
  SNOW_CHECK(std::isfinite(stamp_s), "tracker: non-finite stamp");
  for (auto& t : tokens) {
    t.frame_index = frame_index;
    t.stamp_s = stamp_s;
  }
  TrackerUpdate result;
  result.ids.assign(tokens.size(), 0);

  const double inf = std::numeric_limits<double>::infinity();
  // Cost of continuing track `tr` with token `tok`, +inf outside the gate.
  const auto pair_cost = [&](const Track& tr, const StepToken& tok) {
    const double dt = std::max(stamp_s - tr.last.stamp_s, 0.0);
    const double gate = config_.max_speed_mps * dt + config_.gate_slack_m;
    const double moved = (tok.centroid_world_m - tr.last.centroid_world_m).norm();
    if (moved > gate) return inf;  // physically impossible at max_speed_mps
    const double scale = config_.distance_scale_m + 0.5 * config_.max_accel_mps2 * dt * dt;
    const Eigen::Vector3d shift =
        tr.has_velocity ? Eigen::Vector3d(tr.velocity_mps * dt) : Eigen::Vector3d::Zero();
    const Eigen::Vector3d predicted = tr.last.centroid_world_m + shift;
    // A partly seen object's centroid jumps as more or less of it is visible, and so does its
    // velocity estimate. The residual is therefore the smallest of: distance to the
    // constant-velocity prediction, distance to the last centroid plus a penalty (so two
    // pedestrians crossing each other follow their predictions), and the gap between the new
    // box and the track's last box moved by the prediction (0 when they overlap, as a partial
    // view and a fuller view of the same object do; used for tracks seen in the previous frame).
    const Eigen::Vector3d gap = (tok.shape.min_m - (tr.last.shape.max_m + shift))
                                    .cwiseMax((tr.last.shape.min_m + shift) - tok.shape.max_m)
                                    .cwiseMax(0.0);
    // The box gap only helps a track seen in the previous frame: after a gap, overlapping boxes
    // of neighbouring objects (parked cars, a pole by a car) would make swaps cheap.
    const bool recent = tr.last.frame_index + 1 == frame_index;
    const double residual =
        std::min({(tok.centroid_world_m - predicted).norm(), moved + config_.stationary_penalty_m,
                  recent ? gap.norm() : std::numeric_limits<double>::infinity()});
    // Shape against the largest extent seen so far (a partial view is smaller than the object,
    // so shrinking costs a quarter of growing beyond it).
    const Eigen::Vector3d e = tok.shape.extent_m().cwiseMax(0.0);
    const double denom = e.cwiseMax(tr.extent_max_m).sum();
    const double shape = denom <= 0.0 ? 0.0
                                      : ((e - tr.extent_max_m).cwiseMax(0.0).sum() +
                                         0.25 * (tr.extent_max_m - e).cwiseMax(0.0).sum()) / denom;
    double total = config_.weight_distance * residual / scale + config_.weight_shape * shape;
    const double a = appearance_distance(tr.last, tok);
    if (a >= 0) total += config_.weight_appearance * a;
    return total;
  };

  // Two-level matching cascade: tracks seen in the previous frame choose first, so a track
  // lost for a while cannot take an object that a current track explains, and two tracks of
  // one object cannot alternate; then all lost tracks compete for the remaining tokens in one
  // Hungarian assignment (a per-age cascade as in DeepSORT would let a recently lost track take
  // what an older track explains much better).
  std::vector<std::size_t> order;
  for (std::size_t k = 0; k < tracks_.size(); ++k) {
    if (tracks_[k].track.active) order.push_back(k);
  }
  const auto level = [&](std::size_t k) {
    return tracks_[k].last.frame_index + 1 == frame_index ? 0 : 1;
  };
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return level(a) < level(b); });
  std::vector<bool> token_used(tokens.size(), false);
  std::vector<bool> track_matched(tracks_.size(), false);
  for (std::size_t lo = 0; lo < order.size();) {
    std::size_t hi = lo;
    while (hi < order.size() && level(order[hi]) == level(order[lo])) ++hi;
    std::vector<std::size_t> free_tokens;
    for (std::size_t c = 0; c < tokens.size(); ++c) {
      if (!token_used[c]) free_tokens.push_back(c);
    }
    Eigen::MatrixXd cost(static_cast<Eigen::Index>(hi - lo), static_cast<Eigen::Index>(free_tokens.size()));
    for (std::size_t r = lo; r < hi; ++r) {
      for (std::size_t c = 0; c < free_tokens.size(); ++c) {
        cost(static_cast<Eigen::Index>(r - lo), static_cast<Eigen::Index>(c)) =
            pair_cost(tracks_[order[r]], tokens[free_tokens[c]]);
      }
    }
    const std::vector<int> col_of_row = detail::min_cost_assignment(cost, config_.max_cost);
    for (std::size_t r = lo; r < hi; ++r) {
      const int c = col_of_row[r - lo];
      if (c < 0) continue;
      const std::size_t ci = free_tokens[static_cast<std::size_t>(c)];
      Track& tr = tracks_[order[r]];
      StepToken& tok = tokens[ci];
      const bool consecutive = tr.last.frame_index + 1 == frame_index;
      // Velocity over a baseline of about velocity_baseline_s (the oldest observation inside it,
      // else the last one): a longer baseline averages out the centroid jitter of partial views.
      const StepToken* from = &tr.last;
      for (const StepToken& o : tr.track.observations) {
        if (o.stamp_s >= stamp_s - config_.velocity_baseline_s - 1e-9) {
          from = &o;
          break;
        }
      }
      if (const double dt = stamp_s - from->stamp_s; dt > 0) {
        tr.velocity_mps = (tok.centroid_world_m - from->centroid_world_m) / dt;
        tr.has_velocity = true;
        tr.velocity_from_frame = from->frame_index;
        tr.velocity_from_stamp_s = from->stamp_s;
        tr.velocity_from_m = from->centroid_world_m;
      }
      if (consecutive && !tr.track.presence.empty()) {
        tr.track.presence.back().last_frame = frame_index;
        tr.track.presence.back().t_end_s = stamp_s;
        ++result.continued;
      } else {
        tr.track.presence.push_back({frame_index, frame_index, stamp_s, stamp_s});
        ++result.reidentified;
      }
      tok.t_start_s = tr.track.presence.back().t_start_s;
      tok.t_end_s = stamp_s;
      tr.last = tok;
      tr.extent_max_m = tr.extent_max_m.cwiseMax(tok.shape.extent_m());
      tr.track.observations.push_back(tok);
      result.ids[ci] = tr.track.id;
      token_used[ci] = true;
      track_matched[order[r]] = true;
    }
    lo = hi;
  }
  // Tracks left unmatched: terminated once unseen for longer than the horizon.
  for (std::size_t k = 0; k < tracks_.size(); ++k) {
    Track& tr = tracks_[k];
    if (!tr.track.active || track_matched[k]) continue;
    if (stamp_s - tr.last.stamp_s > config_.reid_horizon_s) {
      tr.track.active = false;
      ++result.terminated;
    }
  }
  // Unmatched tokens start new tracks.
  for (std::size_t c = 0; c < tokens.size(); ++c) {
    if (token_used[c]) continue;
    Track tr;
    tr.track.id = next_id();
    tr.track.presence.push_back({frame_index, frame_index, stamp_s, stamp_s});
    tokens[c].t_start_s = stamp_s;
    tokens[c].t_end_s = stamp_s;
    tr.last = tokens[c];
    tr.extent_max_m = tokens[c].shape.extent_m().cwiseMax(0.0);
    tr.track.observations.push_back(tokens[c]);
    result.ids[c] = tr.track.id;
    ++result.created;
    const auto pos = std::lower_bound(tracks_.begin(), tracks_.end(), tr.track.id,
                                      [](const Track& t, ObjectId id) { return t.track.id < id; });
    tracks_.insert(pos, std::move(tr));
  }

  frames_.push_back(build_frame_graph(frame_index, stamp_s, T_world_ego, result.ids, tokens, config_.graph));
  while (frames_.size() > config_.window_size) frames_.pop_front();
  const std::size_t first_frame = frames_.front().frame_index;
  for (auto& tr : tracks_) {
    auto& obs = tr.track.observations;
    for (const StepToken& t : obs) {
      if (t.frame_index < first_frame) tr.extent_left_m = tr.extent_left_m.cwiseMax(t.shape.extent_m());
    }
    obs.erase(std::remove_if(obs.begin(), obs.end(),
                             [&](const StepToken& t) { return t.frame_index < first_frame; }),
              obs.end());
    auto& pres = tr.track.presence;
    pres.erase(std::remove_if(pres.begin(), pres.end(),
                              [&](const PresenceInterval& p) { return p.last_frame < first_frame; }),
               pres.end());
  }
  // Terminated tracks that left the window are forgotten.
  std::erase_if(tracks_, [](const Track& t) { return !t.track.active && t.track.observations.empty(); });

  have_frame_ = true;
  last_frame_index_ = frame_index;
  return result;
}

void Tracker::revise_poses(const PoseRevision& revision) {
  SNOW_CHECK(revision.T_new_old && revision.T_world_ego && revision.reencode,
             "Tracker::revise_poses: every member of the revision must be set");
  for (Track& tr : tracks_) {
    auto& obs = tr.track.observations;
    for (StepToken& o : obs) revision.reencode(tr.track.id, o);
    // The newest observation: the window's copy when it is still inside the window.
    if (!obs.empty() && obs.back().frame_index == tr.last.frame_index) {
      tr.last.centroid_world_m = obs.back().centroid_world_m;
      tr.last.shape = obs.back().shape;
    } else {
      // Older than the window, its points are gone: the centroid (the points' mean) moves exactly
      // with the frame's correction; the box moves with it (not rotated).
      const Eigen::Isometry3d dT = revision.T_new_old(tr.last.frame_index);
      const Eigen::Vector3d c = dT * tr.last.centroid_world_m;
      const Eigen::Vector3d shift = c - tr.last.centroid_world_m;
      tr.last.centroid_world_m = c;
      tr.last.shape.mean_m = c;
      tr.last.shape.min_m += shift;
      tr.last.shape.max_m += shift;
    }
    if (tr.has_velocity) {
      const auto it = std::find_if(obs.begin(), obs.end(),
                                   [&](const StepToken& o) { return o.frame_index == tr.velocity_from_frame; });
      tr.velocity_from_m = it != obs.end() ? it->centroid_world_m
                                           : revision.T_new_old(tr.velocity_from_frame) * tr.velocity_from_m;
      tr.velocity_mps = (tr.last.centroid_world_m - tr.velocity_from_m) / (tr.last.stamp_s - tr.velocity_from_stamp_s);
    }
    tr.extent_max_m = tr.extent_left_m;
    for (const StepToken& o : obs) tr.extent_max_m = tr.extent_max_m.cwiseMax(o.shape.extent_m());
  }
  // Each window frame's graph, rebuilt from its re-expressed observations and new ego pose.
  for (FrameGraph& g : frames_) {
    std::vector<ObjectId> ids;
    std::vector<StepToken> tokens;
    for (const Track& tr : tracks_) {
      if (const StepToken* o = tr.track.find_observation(g.frame_index)) {
        ids.push_back(tr.track.id);
        tokens.push_back(*o);
      }
    }
    g = build_frame_graph(g.frame_index, g.stamp_s, revision.T_world_ego(g.frame_index), ids, tokens, config_.graph);
  }
}

FourDsg Tracker::window(const FourDsgSource& source, const StepConfig& step,
                        double frame_period_s) const {
  FourDsg g;
  g.source = source;
  g.params.grid_rows = step.grid_rows;
  g.params.grid_cols = step.grid_cols;
  g.params.patch_rule = step.rule;
  g.params.patch_threshold = step.threshold;
  g.params.edge_k = config_.graph.k;
  g.params.edge_radius_m = config_.graph.radius_m;
  g.params.near_m = config_.graph.near_m;
  g.params.reid_horizon_s = config_.reid_horizon_s;
  g.window_size = config_.window_size;
  g.frame_period_s = frame_period_s;
  g.frames.assign(frames_.begin(), frames_.end());
  for (const auto& tr : tracks_) {
    if (!tr.track.observations.empty()) g.objects.push_back(tr.track);
  }
  return g;
}

}  // namespace snow
