// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// Per-frame spatial scene graph G_t = (V_t, E_t) (SNOW §3, stage 5). The paper builds edges
// from "proximity and relative orientation" without a vocabulary; libsnow's deterministic rules
// are below and in docs/4dsg.md.

#include <span>
#include <string_view>
#include <vector>

#include <Eigen/Geometry>

#include "snow/fourdsg.hpp"

namespace snow {

/// Edge and relation rules. Offsets are "source minus target".
struct SceneGraphConfig {
  int k = 3;                  ///< edges per node: its k nearest neighbours ...
  double radius_m = 20.0;     ///< ... whose world-frame centroid distance is <= radius_m
  double near_m = 3.0;        ///< `near` when the centroid distance is <= near_m
  /// left_of / right_of when the ego-frame y offset exceeds this; in_front_of / behind when the
  /// ego-frame x offset does (both may hold).
  double direction_min_m = 1.0;
  /// above / below when the source box's bottom is at least this far above the target's top
  /// minus `contact_m` (boxes = shape-token min/max, world z): i.e. vertically separated.
  double contact_m = 0.2;
  double on_gap_m = 0.3;      ///< `on`: above, bottom within on_gap_m of the target's top, footprints overlap
  double inside_margin_m = 0.1;  ///< `inside`: box within the target's box grown by this margin
};

/// Throws ConfigError naming the field (as `path.field`) when a value is out of range.
void validate(const SceneGraphConfig& config, std::string_view path = "graph");

/// The relations of `source` with respect to `target` in the ego frame of a frame whose pose is
/// `T_world_ego`, in enum order (see `SceneGraphConfig` for the rules).
std::vector<Relation> spatial_relations(const StepToken& source, const StepToken& target,
                                        const Eigen::Isometry3d& T_world_ego,
                                        const SceneGraphConfig& config = {});

/// Builds the graph of one frame from the objects observed in it: nodes = `ids` (ascending in
/// the result), one directed edge from every node to each of its k nearest neighbours within
/// the radius (ties broken by id). `ids[i]` is the id of `tokens[i]`; ids must be unique.
/// Deterministic; O(N² log N) for N objects.
FrameGraph build_frame_graph(std::size_t frame_index, double stamp_s,
                             const Eigen::Isometry3d& T_world_ego, std::span<const ObjectId> ids,
                             std::span<const StepToken> tokens, const SceneGraphConfig& config = {});

}  // namespace snow
