// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/projection.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/imgproc.hpp>

#include "snow/error.hpp"

namespace snow {
namespace {

// Largest undistorted normalised radius of the image corners: beyond it (times a margin) the
// distortion polynomial is outside its fitted range and may fold points back into the image.
double corner_radius(const PinholeCamera& camera) {
  double r = 0;
  const double w = camera.width_px;
  const double h = camera.height_px;
  for (const Eigen::Vector2d& c : {Eigen::Vector2d(0, 0), Eigen::Vector2d(w, 0), Eigen::Vector2d(0, h),
                                  Eigen::Vector2d(w, h)}) {
    r = std::max(r, unproject(camera, c, 1.0).head<2>().norm());
  }
  return r;
}

}  // namespace

cv::Point CameraProjection::pixel(std::size_t i) const {
  const Eigen::Vector2f& uv = uv_px[i];
  const int u = std::clamp(static_cast<int>(std::lround(uv.x())), 0, width_px - 1);
  const int v = std::clamp(static_cast<int>(std::lround(uv.y())), 0, height_px - 1);
  return {u, v};
}

CameraProjection project_points(std::span<const Eigen::Vector3f> p_lidar, const PinholeCamera& camera,
                                const ProjectionConfig& config) {
  SNOW_CHECK(camera.width_px > 0 && camera.height_px > 0, "project_points: camera without image size");
  SNOW_CHECK(camera.fx > 0 && camera.fy > 0, "project_points: camera focal lengths must be positive");
  CameraProjection out;
  out.camera = camera.name;
  out.width_px = camera.width_px;
  out.height_px = camera.height_px;
  out.focal_px = 0.5 * (camera.fx + camera.fy);
  const std::size_t n = p_lidar.size();
  out.uv_px.resize(n);
  out.depth_m.resize(n);
  out.visibility.resize(n);
  const Eigen::Isometry3d T_camera_lidar = camera.T_camera_lidar();
  const bool distorted = camera.has_distortion();
  const double max_radius = distorted ? config.distortion_field_margin * corner_radius(camera)
                                      : std::numeric_limits<double>::infinity();
  constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p_camera = T_camera_lidar * p_lidar[i].cast<double>();
    out.depth_m[i] = static_cast<float>(p_camera.z());
    const auto uv = project(camera, p_camera, config.min_depth_m);
    if (!uv) {
      out.uv_px[i] = Eigen::Vector2f(kNaN, kNaN);
      out.visibility[i] = PointVisibility::kBehind;
      continue;
    }
    out.uv_px[i] = uv->cast<float>();
    const bool in_field = !distorted || (p_camera.head<2>() / p_camera.z()).norm() <= max_radius;
    if (in_field && in_image(camera, *uv)) {
      out.visibility[i] = PointVisibility::kInImage;
      out.visible.push_back(i);
    } else {
      out.visibility[i] = PointVisibility::kOutside;
    }
  }
  return out;
}

CameraProjection project_cloud(const PointCloud& cloud, const PinholeCamera& camera,
                               const ProjectionConfig& config) {
  return project_points(cloud.xyz, camera, config);
}

std::vector<CameraProjection> project_cloud(const PointCloud& cloud,
                                            std::span<const PinholeCamera> cameras,
                                            const ProjectionConfig& config) {
  std::vector<CameraProjection> out;
  out.reserve(cameras.size());
  for (const PinholeCamera& camera : cameras) out.push_back(project_cloud(cloud, camera, config));
  return out;
}

cv::Mat1f nearest_depth_buffer(const CameraProjection& projection, const DepthTestConfig& config) {
  SNOW_CHECK(config.half_width_px >= 0 && config.half_height_px >= 0,
             "nearest_depth_buffer: window half sizes must be >= 0");
  constexpr float kInf = std::numeric_limits<float>::infinity();
  cv::Mat1f depth(projection.height_px, projection.width_px, kInf);
  for (std::size_t i : projection.visible) {
    float& d = depth(projection.pixel(i));
    d = std::min(d, projection.depth_m[i]);
  }
  if (config.half_width_px == 0 && config.half_height_px == 0) return depth;
  // Erosion of a float image is a windowed minimum; pixels outside the image count as +inf.
  const cv::Mat kernel = cv::getStructuringElement(
      cv::MORPH_RECT, cv::Size(2 * config.half_width_px + 1, 2 * config.half_height_px + 1));
  cv::Mat1f nearest;
  cv::erode(depth, nearest, kernel, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(kInf));
  return nearest;
}

std::vector<std::uint8_t> unoccluded_points(const CameraProjection& projection,
                                            const DepthTestConfig& config) {
  SNOW_CHECK(config.half_width_px >= 0 && config.half_height_px >= 0,
             "unoccluded_points: window half sizes must be >= 0");
  std::vector<std::uint8_t> out(projection.size(), 0);
  if (projection.visible.empty()) return out;
  // The nearest-depth buffer of nearest_depth_buffer, on the box of the visible pixels only (a
  // LiDAR covers a band of the image): beyond it the buffer is +inf, as its erosion's border.
  std::vector<cv::Point> px;
  px.reserve(projection.visible.size());
  for (std::size_t i : projection.visible) px.push_back(projection.pixel(i));
  const cv::Rect box = cv::boundingRect(px);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  cv::Mat1f depth(box.size(), kInf);
  for (std::size_t k = 0; k < px.size(); ++k) {
    float& d = depth(px[k] - box.tl());
    d = std::min(d, projection.depth_m[projection.visible[k]]);
  }
  cv::Mat1f nearest = depth;
  if (config.half_width_px > 0 || config.half_height_px > 0) {
    const cv::Mat kernel = cv::getStructuringElement(
        cv::MORPH_RECT, cv::Size(2 * config.half_width_px + 1, 2 * config.half_height_px + 1));
    cv::erode(depth, nearest, kernel, cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(kInf));
  }
  for (std::size_t k = 0; k < px.size(); ++k) {
    const std::size_t i = projection.visible[k];
    out[i] = passes_depth_test(projection.depth_m[i], nearest(px[k] - box.tl()), config) ? 1 : 0;
  }
  return out;
}

namespace {
// Median gap along axis `along` within bands of 2 px across axis `across`.
float median_band_gap(std::span<const Eigen::Vector2f> uv_px, int along, int across, float max_gap_px) {
  std::vector<std::pair<long, float>> keyed;
  keyed.reserve(uv_px.size());
  for (const Eigen::Vector2f& uv : uv_px) {
    if (!uv.allFinite()) continue;
    keyed.emplace_back(std::lround(std::floor(uv[across] / 2.F)), uv[along]);
  }
  std::sort(keyed.begin(), keyed.end());
  std::vector<float> gaps;
  for (std::size_t i = 1; i < keyed.size(); ++i) {
    if (keyed[i].first != keyed[i - 1].first) continue;
    const float gap = keyed[i].second - keyed[i - 1].second;
    if (gap >= 1.F && gap <= max_gap_px) gaps.push_back(gap);
  }
  if (gaps.empty()) return 0.F;
  auto mid = gaps.begin() + static_cast<std::ptrdiff_t>(gaps.size() / 2);
  std::nth_element(gaps.begin(), mid, gaps.end());
  return *mid;
}
}  // namespace

PixelSpacing estimate_pixel_spacing(std::span<const Eigen::Vector2f> uv_px, float max_gap_px) {
  return {median_band_gap(uv_px, 0, 1, max_gap_px), median_band_gap(uv_px, 1, 0, max_gap_px)};
}

}  // namespace snow
