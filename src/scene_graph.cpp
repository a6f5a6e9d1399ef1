// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/scene_graph.hpp"

#include <algorithm>
#include <numeric>
#include <string>

#include "snow/error.hpp"

namespace snow {

void validate(const SceneGraphConfig& config, std::string_view path) {
  const auto nonneg = [&](double v, const char* name) {
    if (!(v >= 0.0)) throw ConfigError(std::string(path) + "." + name + " must be >= 0, got " + std::to_string(v));
  };
  if (config.k < 0) throw ConfigError(std::string(path) + ".k must be >= 0, got " + std::to_string(config.k));
  nonneg(config.radius_m, "radius_m");
  nonneg(config.near_m, "near_m");
  nonneg(config.direction_min_m, "direction_min_m");
  nonneg(config.contact_m, "contact_m");
  nonneg(config.on_gap_m, "on_gap_m");
  nonneg(config.inside_margin_m, "inside_margin_m");
}

std::vector<Relation> spatial_relations(const StepToken& source, const StepToken& target,
                                        const Eigen::Isometry3d& T_world_ego,
                                        const SceneGraphConfig& config) {
  std::vector<Relation> out;
  // Offset of the centroids in the ego frame (rotation only: offsets are free vectors).
  const Eigen::Vector3d d_ego =
      T_world_ego.linear().transpose() * (source.centroid_world_m - target.centroid_world_m);
  const double distance = (source.centroid_world_m - target.centroid_world_m).norm();
  const ShapeToken& s = source.shape;
  const ShapeToken& t = target.shape;
  const bool footprints_overlap = s.min_m.x() <= t.max_m.x() && t.min_m.x() <= s.max_m.x() &&
                                  s.min_m.y() <= t.max_m.y() && t.min_m.y() <= s.max_m.y();
  const bool above = s.min_m.z() >= t.max_m.z() - config.contact_m;
  const bool below = s.max_m.z() <= t.min_m.z() + config.contact_m;
  const bool on = above && footprints_overlap && s.min_m.z() - t.max_m.z() <= config.on_gap_m;
  const Eigen::Vector3d m = Eigen::Vector3d::Constant(config.inside_margin_m);
  const bool inside = (s.min_m.array() >= (t.min_m - m).array()).all() &&
                      (s.max_m.array() <= (t.max_m + m).array()).all() &&
                      (s.extent_m().prod() < t.extent_m().prod());

  if (d_ego.y() > config.direction_min_m) out.push_back(Relation::kLeftOf);
  if (d_ego.y() < -config.direction_min_m) out.push_back(Relation::kRightOf);
  if (d_ego.x() > config.direction_min_m) out.push_back(Relation::kInFrontOf);
  if (d_ego.x() < -config.direction_min_m) out.push_back(Relation::kBehind);
  // A box inside another is neither above nor below it.
  if (above && !inside) out.push_back(Relation::kAbove);
  if (below && !inside && !above) out.push_back(Relation::kBelow);
  if (distance <= config.near_m) out.push_back(Relation::kNear);
  if (on && !inside) out.push_back(Relation::kOn);
  if (inside) out.push_back(Relation::kInside);
  return out;
}

FrameGraph build_frame_graph(std::size_t frame_index, double stamp_s,
                             const Eigen::Isometry3d& T_world_ego, std::span<const ObjectId> ids,
                             std::span<const StepToken> tokens, const SceneGraphConfig& config) {
  SNOW_CHECK(ids.size() == tokens.size(), "build_frame_graph: one id per token");
  validate(config);
  FrameGraph g;
  g.frame_index = frame_index;
  g.stamp_s = stamp_s;
  g.T_world_ego = T_world_ego;
  std::vector<std::size_t> order(ids.size());
  std::iota(order.begin(), order.end(), std::size_t{0});
  std::sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return ids[a] < ids[b]; });
  for (std::size_t i = 1; i < order.size(); ++i) {
    SNOW_CHECK(ids[order[i - 1]] != ids[order[i]], "build_frame_graph: duplicate object id");
  }
  for (const std::size_t i : order) g.nodes.push_back(ids[i]);

  struct Candidate {
    double distance_m;
    std::size_t index;
  };
  for (const std::size_t i : order) {
    std::vector<Candidate> near;
    for (const std::size_t j : order) {
      if (j == i) continue;
      const double d = (tokens[i].centroid_world_m - tokens[j].centroid_world_m).norm();
      if (d <= config.radius_m) near.push_back({d, j});
    }
    std::sort(near.begin(), near.end(), [&](const Candidate& a, const Candidate& b) {
      if (a.distance_m != b.distance_m) return a.distance_m < b.distance_m;
      return ids[a.index] < ids[b.index];
    });
    const std::size_t k = std::min(near.size(), static_cast<std::size_t>(config.k));
    for (std::size_t n = 0; n < k; ++n) {
      const std::size_t j = near[n].index;
      g.edges.push_back({ids[i], ids[j], near[n].distance_m,
                         spatial_relations(tokens[i], tokens[j], T_world_ego, config)});
    }
  }
  return g;
}

}  // namespace snow
