// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/box_eval.hpp"

#include <bit>
#include <cmath>
#include <cstdio>
#include <limits>
#include <map>
#include <set>

#include "detail/label_overlap.hpp"
#include "snow/error.hpp"

namespace snow {

bool OrientedBox::contains(const Eigen::Vector3d& p_m) const {
  const Eigen::Vector3d d = p_m - center_m;
  const double c = std::cos(yaw_rad);
  const double s = std::sin(yaw_rad);
  // Into the box frame: rotate by −yaw about z.
  const double along = c * d.x() + s * d.y();
  const double across = -s * d.x() + c * d.y();
  return std::abs(along) <= 0.5 * size_m.x() && std::abs(across) <= 0.5 * size_m.y() &&
         std::abs(d.z()) <= 0.5 * size_m.z();
}

namespace {

/// Per point: (index + 1) << 16 of the box holding it (nearest centre when several do), else 0.
std::vector<std::uint32_t> box_labels(const BoxEvalFrame& f) {
  std::vector<std::uint32_t> out(f.xyz.size(), 0);
  // A cheap radius test first: most points are far from every box.
  std::vector<double> radius2(f.boxes.size());
  for (std::size_t b = 0; b < f.boxes.size(); ++b) radius2[b] = (0.5 * f.boxes[b].box.size_m).squaredNorm();
  for (std::size_t i = 0; i < f.xyz.size(); ++i) {
    const Eigen::Vector3d p = f.xyz[i].cast<double>();
    double best = std::numeric_limits<double>::infinity();
    for (std::size_t b = 0; b < f.boxes.size(); ++b) {
      const double d2 = (p - f.boxes[b].box.center_m).squaredNorm();
      if (d2 > radius2[b] || d2 >= best || !f.boxes[b].box.contains(p)) continue;
      best = d2;
      out[i] = static_cast<std::uint32_t>(b + 1) << 16U;
    }
  }
  return out;
}

std::string class_label(int class_id, const std::string& name) {
  return name.empty() ? "class " + std::to_string(class_id) : name;
}

}  // namespace

BoxEvalResult evaluate_boxes(std::span<const BoxEvalFrame> frames, const BoxEvalConfig& config) {
  if (!(config.min_iou >= 0.5 && config.min_iou < 1.0)) {
    throw ConfigError("box evaluation: min_iou must lie in [0.5, 1), got " + std::to_string(config.min_iou));
  }
  BoxEvalResult out;
  out.min_iou = config.min_iou;
  out.min_points = config.min_points;
  out.cross_camera.objects_known = !frames.empty();
  std::map<int, ClassRecall> classes;
  double iou_sum = 0;
  for (const BoxEvalFrame& f : frames) {
    const std::size_t n = f.xyz.size();
    if (f.labels.size() != n || (!f.camera_mask.empty() && f.camera_mask.size() != n)) {
      throw Error("box evaluation: frame " + std::to_string(f.frame) + " has " + std::to_string(n) +
                  " points but " + std::to_string(f.labels.size()) + " labels and " +
                  std::to_string(f.camera_mask.size()) + " camera masks");
    }
    if (f.boxes.size() > 0xFFFFU) {
      throw Error("box evaluation: frame " + std::to_string(f.frame) + " has " + std::to_string(f.boxes.size()) +
                  " boxes (at most 65535)");
    }
    std::vector<bool> counted;
    if (!f.camera_mask.empty()) {
      counted.resize(n);
      for (std::size_t i = 0; i < n; ++i) counted[i] = f.camera_mask[i] != 0;
    }
    const std::vector<std::uint32_t> gt = box_labels(f);
    const detail::LabelOverlap ov = detail::label_overlap(gt, f.labels, f.xyz, counted);

    // Every box with counted points takes part in the matching, care or not, so that an object on a
    // don't-care box is recognised as such.
    std::vector<std::uint32_t> gt_ids, est_ids;
    for (const auto& [g, s] : ov.gt) gt_ids.push_back(g);
    for (const auto& [e, s] : ov.est) est_ids.push_back(e);
    const auto pairs = detail::match_by_iou(ov, gt_ids, est_ids, config.min_iou);
    std::map<std::uint32_t, std::uint32_t> object_of_box, box_of_object;
    for (const auto& [g, e] : pairs) {
      object_of_box[g] = e;
      box_of_object[e] = g;
    }

    // Boxes.
    std::vector<std::size_t> points(f.boxes.size(), 0);
    std::vector<std::uint32_t> cameras(f.boxes.size(), 0);
    for (std::size_t i = 0; i < n; ++i) {
      if (gt[i] == 0) continue;
      const std::size_t b = (gt[i] >> 16U) - 1;
      ++points[b];
      if (!f.camera_mask.empty()) cameras[b] |= f.camera_mask[i];
    }
    std::map<std::uint32_t, std::size_t> boxes_of_object;
    for (const auto& [ge, count] : ov.inter) ++boxes_of_object[ge.second];
    std::vector<bool> box_care(f.boxes.size(), false);
    for (std::size_t b = 0; b < f.boxes.size(); ++b) {
      const AnnotatedBox& a = f.boxes[b];
      const auto g = static_cast<std::uint32_t>(b + 1);
      BoxScore s;
      s.frame = f.frame;
      s.index = b;
      s.class_id = a.class_id;
      s.class_name = class_label(a.class_id, a.class_name);
      s.points = points[b];
      const auto it = ov.gt.find(g);
      s.counted_points = it == ov.gt.end() ? 0 : it->second.count;
      s.annotated_points = a.annotated_points;
      s.cameras = static_cast<std::size_t>(std::popcount(cameras[b]));
      s.care = a.care && s.counted_points >= config.min_points && s.counted_points > 0;
      box_care[b] = s.care;
      for (auto p = ov.inter.lower_bound({g, 0}); p != ov.inter.end() && p->first.first == g; ++p) {
        ++s.objects;
        const double iou = ov.iou(g, p->first.second);
        if (iou > s.best_iou) {
          s.best_iou = iou;
          s.best_object = p->first.second;
        }
      }
      if (s.best_object != 0) s.best_object_boxes = boxes_of_object[s.best_object];
      s.matched = object_of_box.contains(g);
      if (s.care) {
        ClassRecall& c = classes[a.class_id];
        c.class_id = a.class_id;
        c.name = s.class_name;
        ++c.boxes;
        ++out.care_boxes;
        if (s.cameras >= 2) ++out.cross_camera.boxes_multi_camera;
        if (s.matched) {
          ++c.matched;
          c.mean_iou += s.best_iou;  // the match is the best overlap: IoU > 0.5 is unique
          ++out.matched_boxes;
          iou_sum += s.best_iou;
          if (s.cameras >= 2) ++out.cross_camera.boxes_multi_camera_matched;
        }
      }
      out.boxes.push_back(std::move(s));
    }

    // Objects.
    std::set<std::uint32_t> matched_care;
    for (const auto& [e, s] : ov.est) {
      ++out.objects.objects;
      const auto m = box_of_object.find(e);
      if (m != box_of_object.end()) {
        if (box_care[m->second - 1]) {
          ++out.objects.matched;
          matched_care.insert(e);
        } else {
          ++out.objects.matched_dont_care;
        }
        continue;
      }
      ++out.objects.unmatched;
      const auto st = ov.est_on_stuff.find(e);
      const std::size_t in_boxes = s.count - (st == ov.est_on_stuff.end() ? 0 : st->second);
      if (in_boxes == 0) {
        ++out.objects.unannotated;
      } else {
        ++out.objects.fragments;
        if (2 * in_boxes > s.count) ++out.objects.fragments_mostly_inside;
      }
    }
    if (f.object_cameras.empty()) out.cross_camera.objects_known = false;
    for (const ObjectCameraCount& oc : f.object_cameras) {
      if (oc.cameras < 2 || !ov.est.contains(oc.object_id)) continue;
      ++out.cross_camera.objects_multi_camera;
      if (matched_care.contains(oc.object_id)) ++out.cross_camera.objects_multi_camera_matched;
    }
  }
  for (auto& [id, c] : classes) {
    if (c.matched > 0) c.mean_iou /= static_cast<double>(c.matched);
    c.recall = c.boxes > 0 ? static_cast<double>(c.matched) / static_cast<double>(c.boxes) : 0.0;
    out.per_class.push_back(c);
  }
  if (out.care_boxes > 0) out.recall = static_cast<double>(out.matched_boxes) / static_cast<double>(out.care_boxes);
  if (out.matched_boxes > 0) out.mean_iou = iou_sum / static_cast<double>(out.matched_boxes);
  return out;
}

std::string BoxEvalResult::report() const {
  std::string r;
  char buf[256];
  std::snprintf(buf, sizeof buf,
                "%zu boxes, %zu counted (>= %zu points seen by a camera), match: point IoU > %g\n"
                "recall %.3f (%zu/%zu), mean IoU of matches %.3f\n",
                boxes.size(), care_boxes, min_points, min_iou, recall, matched_boxes, care_boxes, mean_iou);
  r += buf;
  for (const ClassRecall& c : per_class) {
    std::snprintf(buf, sizeof buf, "  %-22s %3zu/%-3zu recall %.3f  mean IoU %.3f\n", c.name.c_str(), c.matched,
                  c.boxes, c.recall, c.mean_iou);
    r += buf;
  }
  for (const BoxScore& b : boxes) {
    if (!b.care || b.matched) continue;
    if (b.best_object == 0) {
      std::snprintf(buf, sizeof buf, "  missed: frame %zu box %zu (%s, %zu points): no object\n", b.frame, b.index,
                    b.class_name.c_str(), b.counted_points);
    } else {
      std::snprintf(buf, sizeof buf,
                    "  missed: frame %zu box %zu (%s, %zu points): %zu object(s) on it, best object %u IoU %.3f, "
                    "which lies in %zu boxes\n",
                    b.frame, b.index, b.class_name.c_str(), b.counted_points, b.objects, b.best_object, b.best_iou,
                    b.best_object_boxes);
    }
    r += buf;
  }
  std::snprintf(buf, sizeof buf,
                "%zu objects: %zu matched a counted box, %zu a don't-care box; %zu match no box: %zu fragments "
                "(points in a box; %zu mostly inside), %zu unannotated (no point in any box)\n",
                objects.objects, objects.matched, objects.matched_dont_care, objects.unmatched, objects.fragments,
                objects.fragments_mostly_inside, objects.unannotated);
  r += buf;
  if (cross_camera.objects_known) {
    std::snprintf(buf, sizeof buf, "cross-camera: %zu objects with views in >= 2 cameras (%zu matched); ",
                  cross_camera.objects_multi_camera, cross_camera.objects_multi_camera_matched);
    r += buf;
  } else {
    r += "cross-camera: object views unknown; ";
  }
  std::snprintf(buf, sizeof buf, "%zu counted boxes seen by >= 2 cameras (%zu matched)\n",
                cross_camera.boxes_multi_camera, cross_camera.boxes_multi_camera_matched);
  r += buf;
  return r;
}

}  // namespace snow
