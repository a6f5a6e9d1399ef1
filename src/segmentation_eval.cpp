// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/segmentation_eval.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <map>
#include <numeric>
#include <set>
#include <sstream>
#include <utility>

#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// Forwards to a segmenter and accumulates the wall time of its calls.
class TimedSegmenter final : public Segmenter {
 public:
  TimedSegmenter(Segmenter& inner, double& seconds) : inner_(inner), seconds_(seconds) {}
  [[nodiscard]] std::string_view name() const override { return inner_.name(); }
  std::vector<MaskResult> segment(const cv::Mat3b& bgr, std::span<const ObjectPrompt> prompts) override {
    const auto start = Clock::now();
    std::vector<MaskResult> out = inner_.segment(bgr, prompts);
    seconds_ += seconds_since(start);
    return out;
  }

 private:
  Segmenter& inner_;
  double& seconds_;
};

double median_of(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 == 1 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double mean_of(const std::vector<double>& v) {
  return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / static_cast<double>(v.size());
}

// Points of the sweep expressed in the sensor frame at the stamp (time 0) with the exact ego poses.
void compensate_ego_motion(const SynthScene& scene, double stamp_s, PointCloud& cloud) {
  if (!cloud.has_time()) return;
  const Eigen::Isometry3d T_stamp_world = scene.T_world_lidar(stamp_s).inverse();
  std::map<float, Eigen::Isometry3f> cache;  // the generator stamps points per azimuth column
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    const float t = cloud.time_s[i];
    auto it = cache.find(t);
    if (it == cache.end()) {
      const Eigen::Isometry3d T_stamp_t = T_stamp_world * scene.T_world_lidar(stamp_s + static_cast<double>(t));
      it = cache.emplace(t, T_stamp_t.cast<float>()).first;
    }
    cloud.xyz[i] = it->second * cloud.xyz[i];
    cloud.time_s[i] = 0.F;
  }
}

// Stage 1 as `Pipeline` runs it: HDBSCAN* on the points that project into some camera image.
std::vector<std::vector<std::uint32_t>> hdbscan_proposals(const PointCloud& cloud,
                                                          std::span<const PinholeCamera> cameras,
                                                          const SegmentationEvalConfig& config) {
  std::vector<std::uint8_t> seen(cloud.size(), 0);
  for (const CameraProjection& p : project_cloud(cloud, cameras, config.segmentation.projection)) {
    for (const std::size_t i : p.visible) seen[i] = 1;
  }
  std::vector<std::size_t> candidates;
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (seen[i] != 0) candidates.push_back(i);
  }
  const LidarClusterResult result = cluster_lidar(cloud.select(candidates), config.cluster);
  std::vector<std::vector<std::uint32_t>> out;
  for (const auto& members : result.clusters) {
    std::vector<std::uint32_t> c;
    c.reserve(members.size());
    for (const std::size_t j : members) c.push_back(static_cast<std::uint32_t>(candidates[j]));
    out.push_back(std::move(c));
  }
  return out;
}

}  // namespace

SegmentationEvalResult evaluate_segmentation(const SynthScene& scene, std::span<const std::size_t> frames,
                                             Segmenter& segmenter, const SegmentationEvalConfig& config) {
  const auto start = Clock::now();
  SegmentationEvalResult out;
  std::map<std::uint16_t, std::uint16_t> class_of_instance;
  for (const SynthObjectInfo& o : scene.objects()) {
    if (o.instance_id != 0) class_of_instance[o.instance_id] = o.class_id;
  }
  TimedSegmenter timed(segmenter, out.segment_wall_s);
  const std::vector<PinholeCamera>& cameras = scene.cameras();

  for (const std::size_t index : frames) {
    SNOW_CHECK(index < scene.num_frames(), "evaluate_segmentation: frame " + std::to_string(index) +
                                               " outside the scene's " +
                                               std::to_string(scene.num_frames()) + " frames");
    SynthFrame f = render_frame(scene, index);
    if (config.compensate_ego_motion) compensate_ego_motion(scene, f.stamp_s, f.cloud);

    std::vector<std::vector<std::uint32_t>> clusters;
    std::vector<std::uint16_t> instance_of_cluster;
    std::vector<double> purity_of_cluster;
    if (config.proposals == EvalProposals::kGroundTruth) {
      // One cluster per ground-truth instance, in ascending instance id.
      std::map<std::uint16_t, std::vector<std::uint32_t>> by_instance;
      for (std::size_t i = 0; i < f.labels.size(); ++i) {
        const auto instance = static_cast<std::uint16_t>(f.labels[i] >> 16U);
        if (instance != 0) by_instance[instance].push_back(static_cast<std::uint32_t>(i));
      }
      for (auto& [instance, points] : by_instance) {
        if (points.size() < config.min_instance_points) continue;
        clusters.push_back(std::move(points));
        instance_of_cluster.push_back(instance);
        purity_of_cluster.push_back(1.0);
      }
    } else {
      clusters = hdbscan_proposals(f.cloud, cameras, config);
      for (const auto& c : clusters) {
        std::map<std::uint16_t, std::size_t> votes;
        for (const std::uint32_t i : c) ++votes[static_cast<std::uint16_t>(f.labels[i] >> 16U)];
        const auto best = std::max_element(votes.begin(), votes.end(),
                                           [](const auto& a, const auto& b) { return a.second < b.second; });
        instance_of_cluster.push_back(best->first);
        purity_of_cluster.push_back(static_cast<double>(best->second) / static_cast<double>(c.size()));
      }
    }

    const FrameSegmentation seg =
        segment_frame(f.cloud, cameras, f.images, clusters, timed, config.segmentation);

    for (std::size_t c = 0; c < cameras.size(); ++c) {
      for (std::size_t k = 0; k < seg.masks[c].size(); ++k) {
        const ViewMask& vm = seg.masks[c][k];
        MaskScore s;
        s.frame = index;
        s.camera_index = c;
        s.instance_id = instance_of_cluster[static_cast<std::size_t>(vm.cluster)];
        s.cluster_purity = purity_of_cluster[static_cast<std::size_t>(vm.cluster)];
        if (s.instance_id == 0) {  // a proposal on stuff: no ground-truth mask to compare with
          ++out.stuff_masks;
          continue;
        }
        const auto cls = class_of_instance.find(s.instance_id);
        s.class_id = cls != class_of_instance.end() ? cls->second : 0;
        s.support_points = seg.prompts[c].seeds[k].size();
        cv::Mat1b gt;
        gt = f.masks[c] == s.instance_id;
        cv::Mat1b mask;
        mask = vm.mask != 0;
        s.gt_pixels = cv::countNonZero(gt);
        s.mask_pixels = cv::countNonZero(mask);
        const int inter = cv::countNonZero(gt & mask);
        const int uni = s.gt_pixels + s.mask_pixels - inter;
        s.iou = uni > 0 ? static_cast<double>(inter) / uni : 0.0;
        s.score = vm.score;
        if (config.keep_masks) s.mask = mask;
        out.masks.push_back(std::move(s));
      }
    }

    // Cross-view matching against the instance ids.
    ViewMatchScore m;
    m.frame = index;
    const AssociationResult& assoc = seg.association;
    std::map<std::uint16_t, std::vector<MaskRef>> views_of_instance;
    for (std::size_t c = 0; c < seg.masks.size(); ++c) {
      for (std::size_t k = 0; k < seg.masks[c].size(); ++k) {
        views_of_instance[instance_of_cluster[static_cast<std::size_t>(seg.masks[c][k].cluster)]].push_back({c, k});
      }
    }
    std::map<std::pair<std::size_t, std::size_t>, std::size_t> object_of_view;
    for (std::size_t o = 0; o < assoc.objects.size(); ++o) {
      if (assoc.objects[o].views.empty()) continue;  // every object has a view; be safe
      std::set<std::uint16_t> instances;
      std::set<std::size_t> cams;
      for (const MaskRef& r : assoc.objects[o].views) {
        object_of_view[{r.camera_index, r.mask_index}] = o;
        instances.insert(instance_of_cluster[static_cast<std::size_t>(seg.masks[r.camera_index][r.mask_index].cluster)]);
        cams.insert(r.camera_index);
      }
      if (instances.size() > 1) ++m.mixed_objects;
      const MaskRef& first = assoc.objects[o].views.front();
      const std::uint16_t own =
          instance_of_cluster[static_cast<std::size_t>(seg.masks[first.camera_index][first.mask_index].cluster)];
      m.object_points += assoc.objects[o].point_indices.size();
      for (const std::uint32_t i : assoc.objects[o].point_indices) {
        m.object_points_correct += (f.labels[i] >> 16U) == own ? 1U : 0U;
      }
      if (cams.size() > 1) ++m.multi_view_objects;
    }
    m.objects = assoc.objects.size();
    // An instance's views in two cameras that share associated points must be one object. (With
    // HDBSCAN proposals an instance may have several masks in one camera: those are not pairs.)
    for (const auto& [instance, views] : views_of_instance) {
      if (instance == 0) continue;
      bool matchable = false;
      bool merged = true;
      for (std::size_t a = 0; a < views.size(); ++a) {
        for (std::size_t b = a + 1; b < views.size(); ++b) {
          if (views[a].camera_index == views[b].camera_index) continue;
          const auto& pa = assoc.view_points[views[a].camera_index][views[a].mask_index];
          const auto& pb = assoc.view_points[views[b].camera_index][views[b].mask_index];
          std::vector<std::uint32_t> shared;
          std::set_intersection(pa.begin(), pa.end(), pb.begin(), pb.end(), std::back_inserter(shared));
          if (shared.size() < config.segmentation.association.min_shared_points) continue;
          matchable = true;
          const auto oa = object_of_view.find({views[a].camera_index, views[a].mask_index});
          const auto ob = object_of_view.find({views[b].camera_index, views[b].mask_index});
          merged = merged && oa != object_of_view.end() && ob != object_of_view.end() && oa->second == ob->second;
        }
      }
      if (!matchable) continue;
      ++m.multi_view_instances;
      if (merged) ++m.merged_instances;
    }
    out.matching.push_back(m);
    ++out.num_frames;
  }
  out.total_wall_s = seconds_since(start);
  return out;
}

double SegmentationEvalResult::mean_iou() const {
  std::vector<double> v;
  for (const MaskScore& s : masks) v.push_back(s.iou);
  return mean_of(v);
}

double SegmentationEvalResult::median_iou() const {
  std::vector<double> v;
  for (const MaskScore& s : masks) v.push_back(s.iou);
  return median_of(std::move(v));
}

double SegmentationEvalResult::fraction_above(double threshold) const {
  if (masks.empty()) return 0.0;
  const auto n = std::count_if(masks.begin(), masks.end(), [&](const MaskScore& s) { return s.iou >= threshold; });
  return static_cast<double>(n) / static_cast<double>(masks.size());
}

std::vector<ClassIou> SegmentationEvalResult::per_class() const {
  std::map<std::uint16_t, std::vector<double>> by_class;
  for (const MaskScore& s : masks) by_class[s.class_id].push_back(s.iou);
  std::vector<ClassIou> out;
  for (auto& [cls, v] : by_class) {
    ClassIou c;
    c.class_id = cls;
    c.name = synth_class_name(cls);
    c.count = v.size();
    c.mean_iou = mean_of(v);
    c.median_iou = median_of(std::move(v));
    out.push_back(std::move(c));
  }
  return out;
}

ViewMatchScore SegmentationEvalResult::matching_total() const {
  ViewMatchScore t;
  t.frame = num_frames;
  for (const ViewMatchScore& m : matching) {
    t.multi_view_instances += m.multi_view_instances;
    t.merged_instances += m.merged_instances;
    t.mixed_objects += m.mixed_objects;
    t.objects += m.objects;
    t.multi_view_objects += m.multi_view_objects;
    t.object_points += m.object_points;
    t.object_points_correct += m.object_points_correct;
  }
  return t;
}

std::string SegmentationEvalResult::report() const {
  std::ostringstream os;
  char line[256];
  if (stuff_masks > 0) {
    os << stuff_masks << " masks of proposals on stuff (no instance) not scored\n";
  }
  std::snprintf(line, sizeof line, "%zu frames, %zu masks: mean IoU %.3f, median %.3f, IoU>=0.5 %.1f %%, >=0.7 %.1f %%\n",
                num_frames, masks.size(), mean_iou(), median_iou(), 100.0 * fraction_above(0.5),
                100.0 * fraction_above(0.7));
  os << line;
  os << "per class:\n";
  for (const ClassIou& c : per_class()) {
    std::snprintf(line, sizeof line, "  %-14s %5zu masks  mean %.3f  median %.3f\n", c.name.c_str(), c.count,
                  c.mean_iou, c.median_iou);
    os << line;
  }
  // By support size: small supports are the hard, far-away objects.
  const std::pair<std::size_t, std::size_t> bands[] = {{0, 20}, {20, 100}, {100, 500}, {500, SIZE_MAX}};
  os << "by LiDAR support points:\n";
  for (const auto& [lo, hi] : bands) {
    std::vector<double> v;
    for (const MaskScore& s : masks) {
      if (s.support_points >= lo && s.support_points < hi) v.push_back(s.iou);
    }
    if (v.empty()) continue;
    const std::string range = hi == SIZE_MAX ? (std::to_string(lo) + "+") : (std::to_string(lo) + "-" + std::to_string(hi - 1));
    std::snprintf(line, sizeof line, "  %-14s %5zu masks  mean %.3f  median %.3f\n", range.c_str(), v.size(),
                  mean_of(v), median_of(v));
    os << line;
  }
  const ViewMatchScore t = matching_total();
  std::snprintf(line, sizeof line,
                "cross-view: %zu of %zu instances with shared views became one object, %zu mixed objects "
                "(%zu objects, %zu multi-view)\n",
                t.merged_instances, t.multi_view_instances, t.mixed_objects, t.objects, t.multi_view_objects);
  os << line;
  std::snprintf(line, sizeof line, "point precision: %.4f of %zu object points carry the object's instance id\n",
                t.object_points > 0 ? static_cast<double>(t.object_points_correct) / static_cast<double>(t.object_points) : 0.0,
                t.object_points);
  os << line;
  std::snprintf(line, sizeof line, "time: segmenter %.2f s (%.1f ms per mask), total %.2f s\n", segment_wall_s,
                masks.empty() ? 0.0 : 1000.0 * segment_wall_s / static_cast<double>(masks.size()), total_wall_s);
  os << line;
  return os.str();
}

std::string SegmentationEvalResult::to_json() const {
  nlohmann::ordered_json j;
  j["frames"] = num_frames;
  j["masks"] = masks.size();
  j["stuff_masks"] = stuff_masks;
  j["mean_iou"] = mean_iou();
  j["median_iou"] = median_iou();
  j["fraction_iou_ge_0_5"] = fraction_above(0.5);
  j["fraction_iou_ge_0_7"] = fraction_above(0.7);
  nlohmann::ordered_json classes = nlohmann::ordered_json::array();
  for (const ClassIou& c : per_class()) {
    classes.push_back({{"class_id", c.class_id}, {"name", c.name}, {"masks", c.count},
                       {"mean_iou", c.mean_iou}, {"median_iou", c.median_iou}});
  }
  j["per_class"] = classes;
  const ViewMatchScore t = matching_total();
  j["cross_view"] = {{"multi_view_instances", t.multi_view_instances},
                     {"merged_instances", t.merged_instances},
                     {"mixed_objects", t.mixed_objects},
                     {"objects", t.objects},
                     {"multi_view_objects", t.multi_view_objects},
                     {"object_points", t.object_points},
                     {"object_points_correct", t.object_points_correct}};
  // No timings here: the JSON is deterministic for a deterministic segmenter (report() has them).
  nlohmann::ordered_json per_mask = nlohmann::ordered_json::array();
  for (const MaskScore& s : masks) {
    per_mask.push_back({{"frame", s.frame}, {"camera", s.camera_index}, {"instance", s.instance_id},
                        {"class_id", s.class_id}, {"support_points", s.support_points},
                        {"gt_pixels", s.gt_pixels}, {"mask_pixels", s.mask_pixels}, {"iou", s.iou},
                        {"score", s.score}, {"cluster_purity", s.cluster_purity}});
  }
  j["per_mask"] = per_mask;
  return detail::dump_json(j, 2) + "\n";
}

}  // namespace snow
