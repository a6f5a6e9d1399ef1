// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/placement_eval.hpp"

#include <algorithm>
#include <map>
#include <set>
#include <string>

#include "snow/error.hpp"

namespace snow {

namespace {

struct PointSum {
  Eigen::Vector3d sum_m = Eigen::Vector3d::Zero();
  std::size_t n = 0;
  [[nodiscard]] Eigen::Vector3d mean() const { return sum_m / static_cast<double>(n); }
};

struct ObjectPoints {
  PointSum world;                             // under the run's pose
  std::map<std::uint32_t, std::size_t> votes;  // GT instance -> points (instance 0 not counted)
};

}  // namespace

std::vector<std::size_t> observed_frames(const FourDsg& graph) {
  std::set<std::size_t> frames;
  for (const ObjectTrack& o : graph.objects) {
    for (const StepToken& t : o.observations) frames.insert(t.frame_index);
  }
  return {frames.begin(), frames.end()};
}

PlacementEvalResult evaluate_placement(const FourDsg& graph, std::span<const PlacementFrame> frames,
                                       const Eigen::Isometry3d& T_gtworld_world,
                                       const PlacementEvalConfig& config) {
  if (!(config.min_share > 0.0 && config.min_share <= 1.0)) {
    throw ConfigError("placement_eval.min_share must be in (0, 1], got " + std::to_string(config.min_share));
  }
  PlacementEvalResult r;
  double error_sum_m = 0;
  const std::vector<std::size_t> wanted = observed_frames(graph);
  if (!wanted.empty()) {
    r.first_frame = wanted.front();
    r.last_frame = wanted.back();
  }
  for (const std::size_t k : wanted) {
    const auto f = std::find_if(frames.begin(), frames.end(),
                                [k](const PlacementFrame& p) { return p.frame_index == k; });
    SNOW_CHECK(f != frames.end(), "evaluate_placement: no PlacementFrame for observed frame " + std::to_string(k));
    SNOW_CHECK(f->est.size() == f->xyz.size() && f->gt.size() == f->xyz.size(),
               "evaluate_placement: frame " + std::to_string(k) + ": labels and points differ in length");
    // One pass over the scan, summing in input order per object and per instance.
    std::map<std::uint32_t, ObjectPoints> objects;
    std::map<std::uint32_t, PointSum> instances;  // under the ground-truth pose
    for (std::size_t i = 0; i < f->xyz.size(); ++i) {
      const Eigen::Vector3d p_lidar = f->xyz[i].cast<double>();
      const std::uint32_t instance = f->gt[i] >> 16;
      if (instance != 0) {
        PointSum& s = instances[instance];
        s.sum_m += f->T_gtworld_lidar * p_lidar;
        ++s.n;
      }
      const std::uint32_t object = f->est[i] >> 16;
      if (object == 0) continue;
      ObjectPoints& o = objects[object];
      o.world.sum_m += f->T_world_lidar * p_lidar;
      ++o.world.n;
      if (instance != 0) ++o.votes[instance];
    }
    for (const ObjectTrack& track : graph.objects) {
      const StepToken* t = track.find_observation(k);
      if (t == nullptr) continue;
      ++r.observations;
      ObservationPlacement p;
      p.object_id = track.id;
      p.frame_index = k;
      const auto o = objects.find(track.id);
      if (o == objects.end()) {
        ++r.without_points;
        r.per_observation.push_back(p);
        continue;
      }
      p.points = o->second.world.n;
      p.consistency_m = (t->centroid_world_m - o->second.world.mean()).norm();
      r.max_consistency_m = std::max(r.max_consistency_m, p.consistency_m);
      for (const auto& [instance, votes] : o->second.votes) {
        if (votes > p.gt_votes) {  // ascending ids: a tie keeps the lowest
          p.gt_instance = instance;
          p.gt_votes = votes;
        }
      }
      if (p.gt_instance == 0) {
        ++r.no_instance;
      } else if (static_cast<double>(p.gt_votes) < config.min_share * static_cast<double>(p.points)) {
        ++r.below_share;
      } else {
        p.matched = true;
        p.error_m = (T_gtworld_world * t->centroid_world_m - instances.at(p.gt_instance).mean()).norm();
        error_sum_m += p.error_m;
        ++r.matched;
      }
      r.per_observation.push_back(p);
    }
  }
  if (r.matched > 0) r.mean_error_m = error_sum_m / static_cast<double>(r.matched);
  return r;
}

}  // namespace snow
