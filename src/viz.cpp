// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/viz.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>

#include <Eigen/Geometry>

#include <opencv2/imgproc.hpp>

#include "detail/mask_util.hpp"
#include "snow/prompt.hpp"

namespace snow {
namespace {

// World → pixel through the newest ego frame: ego x (forward) points up the picture.
struct BevMapping {
  Eigen::Isometry3d T_ego_world = Eigen::Isometry3d::Identity();
  double ahead_m = 20;
  double m_per_px = 0.08;
  int size = 1000;
  [[nodiscard]] cv::Point to_px(double x_world, double y_world) const {
    const Eigen::Vector3d p = T_ego_world * Eigen::Vector3d(x_world, y_world, 0);
    const double u = 0.5 * size - p.y() / m_per_px;
    const double v = 0.5 * size - (p.x() - ahead_m) / m_per_px;
    return {static_cast<int>(std::lround(u)), static_cast<int>(std::lround(v))};
  }
};

}  // namespace

cv::Mat3b render_bev(const FourDsg& graph, const BevOptions& options) {
  const int size = std::max(64, options.size_px);
  cv::Mat3b img(size, size, cv::Vec3b(30, 30, 30));
  BevMapping map;
  map.size = size;
  map.m_per_px = options.metres_per_px > 0 ? options.metres_per_px : 0.08;
  map.ahead_m = options.ahead_m;
  if (!graph.frames.empty()) {
    // Keep the picture level: only the ego's yaw is removed.
    const Eigen::Isometry3d& T = graph.frames.back().T_world_ego;
    const Eigen::Vector3d fwd = T.linear().col(0);
    const double yaw = std::atan2(fwd.y(), fwd.x());
    Eigen::Isometry3d T_world_level = Eigen::Isometry3d::Identity();
    T_world_level.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T_world_level.translation() = T.translation();
    map.T_ego_world = T_world_level.inverse();
  }

  // 10 m grid in the ego frame.
  const double half = 0.5 * size * map.m_per_px;
  for (double g = -std::floor(half / 10) * 10; g <= half; g += 10) {
    const int px = static_cast<int>(std::lround(0.5 * size + g / map.m_per_px));
    cv::line(img, {px, 0}, {px, size - 1}, cv::Scalar(55, 55, 55), 1);
    cv::line(img, {0, px}, {size - 1, px}, cv::Scalar(55, 55, 55), 1);
  }

  // Object tracks and footprints (newest observation).
  for (const auto& o : graph.objects) {
    if (o.observations.empty()) continue;
    const cv::Scalar colour = object_colour(o.id);
    if (options.draw_tracks && o.observations.size() > 1) {
      for (std::size_t k = 1; k < o.observations.size(); ++k) {
        const auto& a = o.observations[k - 1].centroid_world_m;
        const auto& b = o.observations[k].centroid_world_m;
        cv::line(img, map.to_px(a.x(), a.y()), map.to_px(b.x(), b.y()), colour, 1, cv::LINE_AA);
      }
    }
    const StepToken& last = o.observations.back();
    const std::vector<cv::Point> box = {map.to_px(last.shape.min_m.x(), last.shape.min_m.y()),
                                        map.to_px(last.shape.max_m.x(), last.shape.min_m.y()),
                                        map.to_px(last.shape.max_m.x(), last.shape.max_m.y()),
                                        map.to_px(last.shape.min_m.x(), last.shape.max_m.y())};
    cv::polylines(img, box, true, colour, 2, cv::LINE_AA);
    const cv::Point c = map.to_px(last.centroid_world_m.x(), last.centroid_world_m.y());
    cv::putText(img, std::to_string(o.id), c + cv::Point(4, -4), cv::FONT_HERSHEY_SIMPLEX, 0.45,
                colour, 1, cv::LINE_AA);
  }

  // Relation edges of the newest frame.
  if (options.draw_edges && !graph.frames.empty()) {
    const FrameGraph& newest = graph.frames.back();
    for (const auto& e : newest.edges) {
      const ObjectTrack* a = graph.find_object(e.source);
      const ObjectTrack* b = graph.find_object(e.target);
      if (!a || !b) continue;
      const StepToken* oa = a->find_observation(newest.frame_index);
      const StepToken* ob = b->find_observation(newest.frame_index);
      if (!oa || !ob) continue;
      cv::line(img, map.to_px(oa->centroid_world_m.x(), oa->centroid_world_m.y()),
               map.to_px(ob->centroid_world_m.x(), ob->centroid_world_m.y()), cv::Scalar(140, 140, 140),
               1, cv::LINE_AA);
    }
  }

  // Ego trajectory and the newest ego pose with its heading.
  for (std::size_t k = 1; k < graph.frames.size(); ++k) {
    const auto a = graph.frames[k - 1].T_world_ego.translation();
    const auto b = graph.frames[k].T_world_ego.translation();
    cv::line(img, map.to_px(a.x(), a.y()), map.to_px(b.x(), b.y()), cv::Scalar(255, 255, 255), 2, cv::LINE_AA);
  }
  if (!graph.frames.empty()) {
    const auto& T = graph.frames.back().T_world_ego;
    const Eigen::Vector3d p = T.translation();
    const Eigen::Vector3d fwd = T * Eigen::Vector3d(4, 0, 0);
    cv::circle(img, map.to_px(p.x(), p.y()), 5, cv::Scalar(255, 255, 255), -1, cv::LINE_AA);
    cv::arrowedLine(img, map.to_px(p.x(), p.y()), map.to_px(fwd.x(), fwd.y()), cv::Scalar(255, 255, 255), 2,
                    cv::LINE_AA, 0, 0.3);
  }
  const std::string caption = "4DSG " + graph.source.sequence + " | " + std::to_string(graph.frames.size()) +
                              " frames, " + std::to_string(graph.objects.size()) +
                              " objects | ego frame, x forward up, grid 10 m";
  cv::putText(img, caption, {10, 22}, cv::FONT_HERSHEY_SIMPLEX, 0.55, cv::Scalar(230, 230, 230), 1, cv::LINE_AA);
  return img;
}

cv::Mat3b render_overlay(const cv::Mat3b& bgr, const std::vector<OverlayObject>& objects) {
  cv::Mat3b out = bgr.clone();
  // Every per-pixel step runs on the mask's non-zero box only (object masks are image-sized but
  // cover a small part of it); the pictures are the same as from whole-image passes.
  std::vector<cv::Rect> boxes(objects.size());
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const OverlayObject& o = objects[i];
    if (o.mask.empty() || o.mask.size() != bgr.size()) continue;
    boxes[i] = detail::nonzero_bounding_rect(o.mask, o.bounds_px);
    const cv::Scalar c = object_colour(o.id);
    const cv::Vec3b colour(static_cast<unsigned char>(c[0]), static_cast<unsigned char>(c[1]),
                           static_cast<unsigned char>(c[2]));
    const cv::Rect& box = boxes[i];
    for (int y = box.y; y < box.y + box.height; ++y) {
      const unsigned char* m = o.mask.ptr<unsigned char>(y);
      cv::Vec3b* p = out.ptr<cv::Vec3b>(y);
      for (int x = box.x; x < box.x + box.width; ++x) {
        if (m[x]) {
          for (int ch = 0; ch < 3; ++ch) {
            p[x][ch] = static_cast<unsigned char>((p[x][ch] + colour[ch]) / 2);
          }
        }
      }
    }
  }
  const cv::Rect image(cv::Point(0, 0), bgr.size());
  for (std::size_t i = 0; i < objects.size(); ++i) {
    const OverlayObject& o = objects[i];
    if (o.mask.empty() || o.mask.size() != bgr.size()) continue;
    const cv::Scalar colour = object_colour(o.id);
    if (o.view) {
      for (const auto& patch : o.view->patches) cv::rectangle(out, patch.crop_px, colour * 0.6, 1);
    }
    const cv::Rect& box = boxes[i];
    if (box.empty()) continue;
    // A one-pixel frame of background around the box: the contours are those of the whole mask.
    const cv::Rect framed = (box + cv::Size(2, 2) - cv::Point(1, 1)) & image;
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(o.mask(framed).clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE, framed.tl());
    cv::drawContours(out, contours, -1, colour, 2, cv::LINE_AA);
    // Centroid from exact integer sums (as cv::moments of the binary mask).
    std::int64_t m00 = 0;
    std::int64_t m10 = 0;
    std::int64_t m01 = 0;
    for (int y = box.y; y < box.y + box.height; ++y) {
      const unsigned char* m = o.mask.ptr<unsigned char>(y);
      std::int64_t row = 0;
      std::int64_t row_x = 0;
      for (int x = box.x; x < box.x + box.width; ++x) {
        if (m[x]) {
          ++row;
          row_x += x;
        }
      }
      m00 += row;
      m10 += row_x;
      m01 += row * y;
    }
    if (m00 > 0) {
      const double n = static_cast<double>(m00);
      const cv::Point c(static_cast<int>(static_cast<double>(m10) / n), static_cast<int>(static_cast<double>(m01) / n));
      const std::string text = std::to_string(o.id);
      cv::putText(out, text, c, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
      cv::putText(out, text, c, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    }
  }
  return out;
}

cv::Mat3b render_cloud_bev(const std::vector<Eigen::Vector3d>& points_world,
                           const std::vector<Eigen::Isometry3d>& trajectory,
                           const CloudBevOptions& options) {
  if (!(options.metres_per_px > 0) || !std::isfinite(options.metres_per_px)) {
    throw std::invalid_argument("render_cloud_bev: metres_per_px must be > 0, got " +
                                std::to_string(options.metres_per_px));
  }
  // Extent of the finite points and the trajectory.
  Eigen::Vector2d lo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity());
  Eigen::Vector2d hi = -lo;
  std::vector<double> heights;
  heights.reserve(points_world.size());
  for (const Eigen::Vector3d& p : points_world) {
    if (!p.allFinite()) continue;
    lo = lo.cwiseMin(p.head<2>());
    hi = hi.cwiseMax(p.head<2>());
    heights.push_back(p.z());
  }
  for (const Eigen::Isometry3d& T : trajectory) {
    if (!T.translation().allFinite()) continue;
    lo = lo.cwiseMin(T.translation().head<2>());
    hi = hi.cwiseMax(T.translation().head<2>());
  }
  if (!(lo.x() <= hi.x())) {  // nothing to draw
    lo.setZero();
    hi.setZero();
  }
  lo.array() -= options.margin_m;
  hi.array() += options.margin_m;
  double m_per_px = options.metres_per_px;
  const double extent_m = std::max(hi.x() - lo.x(), hi.y() - lo.y());
  if (options.max_side_px > 0) m_per_px = std::max(m_per_px, extent_m / options.max_side_px);
  const int width = std::max(1, static_cast<int>(std::ceil((hi.x() - lo.x()) / m_per_px)));
  const int height = std::max(1, static_cast<int>(std::ceil((hi.y() - lo.y()) / m_per_px)));
  const auto to_px = [&](const Eigen::Vector3d& p) {
    const int u = std::clamp(static_cast<int>(std::floor((p.x() - lo.x()) / m_per_px)), 0, width - 1);
    const int v = std::clamp(static_cast<int>(std::floor((hi.y() - p.y()) / m_per_px)), 0, height - 1);
    return cv::Point(u, v);
  };

  double z_low = options.z_low_m;
  double z_high = options.z_high_m;
  if (!(z_high > z_low) && !heights.empty()) {
    // `heights` is not needed afterwards: select in place.
    const auto quantile = [&](double q) {
      const auto k = static_cast<std::ptrdiff_t>(q * static_cast<double>(heights.size() - 1));
      std::nth_element(heights.begin(), heights.begin() + k, heights.end());
      return heights[static_cast<std::size_t>(k)];
    };
    z_low = quantile(0.02);
    z_high = quantile(0.98);
  }
  if (!(z_high > z_low)) z_high = z_low + 1.0;

  cv::Mat1f top(height, width, -std::numeric_limits<float>::infinity());
  for (const Eigen::Vector3d& p : points_world) {
    if (!p.allFinite()) continue;
    const cv::Point px = to_px(p);
    float& z = top(px.y, px.x);
    z = std::max(z, static_cast<float>(p.z()));
  }
  cv::Mat3b img(height, width, cv::Vec3b(0, 0, 0));
  for (int v = 0; v < height; ++v) {
    for (int u = 0; u < width; ++u) {
      const float z = top(v, u);
      if (!std::isfinite(z)) continue;
      const double t = std::clamp((z - z_low) / (z_high - z_low), 0.0, 1.0);
      // BGR: dark blue (low) -> cyan-green -> yellow (high).
      img(v, u) = cv::Vec3b(static_cast<unsigned char>(std::lround(200 * (1 - t))),
                            static_cast<unsigned char>(std::lround(60 + 180 * t)),
                            static_cast<unsigned char>(std::lround(255 * t)));
    }
  }
  const int thickness = std::max(2, static_cast<int>(std::lround(0.3 / m_per_px)));
  for (std::size_t i = 1; i < trajectory.size(); ++i) {
    const Eigen::Vector3d& a = trajectory[i - 1].translation();
    const Eigen::Vector3d& b = trajectory[i].translation();
    if (!a.allFinite() || !b.allFinite()) continue;
    cv::line(img, to_px(a), to_px(b), cv::Scalar(255, 255, 255), thickness, cv::LINE_8);
  }
  if (!trajectory.empty() && trajectory.front().translation().allFinite()) {
    cv::circle(img, to_px(trajectory.front().translation()), 3 * thickness, cv::Scalar(0, 0, 255), -1, cv::LINE_AA);
  }
  return img;
}

}  // namespace snow
