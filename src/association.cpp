// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// SNOW §3.2: prompts from projected clusters, and the point–mask association with occlusion
// handling. Cross-view matching lives in association_views.cpp.
#include "snow/association.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include <opencv2/imgproc.hpp>

#include "detail/mask_util.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

// Quantile of a copy of `v` (nearest rank). `v` must not be empty.
float quantile(std::vector<float> v, double q) {
  const auto k = static_cast<std::size_t>(std::clamp(q, 0.0, 1.0) * static_cast<double>(v.size() - 1) + 0.5);
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// Deterministic prompt points: farthest-point sampling over the central part of the support.
std::vector<std::uint32_t> sample_prompt_points(const CameraProjection& proj,
                                                const std::vector<std::uint32_t>& seeds, int m) {
  std::vector<float> us;
  std::vector<float> vs;
  for (std::uint32_t i : seeds) {
    us.push_back(proj.uv_px[i].x());
    vs.push_back(proj.uv_px[i].y());
  }
  const float mu = quantile(us, 0.5);
  const float mv = quantile(vs, 0.5);
  std::vector<std::pair<float, std::uint32_t>> by_centrality;
  for (std::uint32_t i : seeds) {
    const Eigen::Vector2f d = proj.uv_px[i] - Eigen::Vector2f(mu, mv);
    by_centrality.emplace_back(d.squaredNorm(), i);
  }
  std::sort(by_centrality.begin(), by_centrality.end());
  const auto count = static_cast<std::size_t>(m);
  const std::size_t keep = std::min(by_centrality.size(),
                                    std::max(count, (by_centrality.size() * 6 + 9) / 10));
  std::vector<std::uint32_t> picked{by_centrality[0].second};
  std::vector<float> dist(keep, std::numeric_limits<float>::infinity());
  while (picked.size() < std::min(count, keep)) {
    const Eigen::Vector2f last = proj.uv_px[picked.back()];
    std::size_t best = 0;
    float best_d = -1;
    for (std::size_t k = 0; k < keep; ++k) {
      dist[k] = std::min(dist[k], (proj.uv_px[by_centrality[k].second] - last).squaredNorm());
      if (dist[k] > best_d) {
        best_d = dist[k];
        best = k;
      }
    }
    if (best_d <= 0) break;  // all remaining candidates coincide with picked points
    picked.push_back(by_centrality[best].second);
  }
  return picked;
}

// Median seed depth of a mask in a camera, or NaN without seeds visible there.
float seed_median_depth(const CameraProjection& proj, std::span<const std::uint32_t> seeds) {
  std::vector<float> d;
  for (std::uint32_t s : seeds) {
    if (s < proj.size() && proj.in_image(s)) d.push_back(proj.depth_m[s]);
  }
  return d.empty() ? std::numeric_limits<float>::quiet_NaN() : quantile(d, 0.5);
}

// How well a point's depth fits a mask: relative distance to the seeds' median depth; masks
// without seeds get a neutral 0.5.
double depth_cost(float depth_m, float median_m) {
  if (std::isnan(median_m) || median_m <= 0) return 0.5;
  return std::abs(static_cast<double>(depth_m) - median_m) / median_m;
}

}  // namespace

std::vector<CameraPrompts> build_prompts(std::span<const CameraProjection> projections,
                                         std::span<const std::vector<std::uint32_t>> clusters,
                                         const PromptSamplingConfig& config) {
  SNOW_CHECK(config.num_points >= 1, "PromptSamplingConfig::num_points must be >= 1");
  std::vector<CameraPrompts> out(projections.size());
  for (std::size_t c = 0; c < projections.size(); ++c) {
    const CameraProjection& proj = projections[c];
    const std::vector<std::uint8_t> unoccluded = unoccluded_points(proj, config.occlusion);
    for (std::size_t k = 0; k < clusters.size(); ++k) {
      std::vector<std::uint32_t> seeds;
      for (std::uint32_t i : clusters[k]) {
        SNOW_CHECK(i < proj.size(), "build_prompts: cluster point index out of range");
        if (unoccluded[i] != 0) seeds.push_back(i);
      }
      std::sort(seeds.begin(), seeds.end());
      seeds.erase(std::unique(seeds.begin(), seeds.end()), seeds.end());
      if (seeds.empty() || seeds.size() < config.min_visible_points) continue;
      ObjectPrompt prompt;
      for (std::uint32_t i : sample_prompt_points(proj, seeds, config.num_points)) {
        prompt.points_px.push_back(proj.uv_px[i]);
        prompt.labels.push_back(1);
      }
      if (config.include_support || config.include_box) {
        Eigen::AlignedBox2f box;
        for (std::uint32_t i : seeds) {
          box.extend(proj.uv_px[i]);
          if (config.include_support) {
            prompt.support_px.push_back(proj.uv_px[i]);
            prompt.support_depth_m.push_back(proj.depth_m[i]);
          }
        }
        if (config.include_box) prompt.box_px = box;
      }
      prompt.focal_px = static_cast<float>(proj.focal_px);
      out[c].prompts.push_back(std::move(prompt));
      out[c].cluster_of_prompt.push_back(k);
      out[c].seeds.push_back(std::move(seeds));
    }
  }
  return out;
}

std::vector<std::uint32_t> points_in_mask(const CameraProjection& proj, const cv::Mat1b& mask,
                                          std::span<const std::uint32_t> seeds,
                                          const AssociationConfig& config, const cv::Rect& bounds_px) {
  SNOW_CHECK(mask.rows == proj.height_px && mask.cols == proj.width_px,
             "points_in_mask: mask size must equal the camera image size");
  std::vector<std::uint32_t> candidates;
  std::vector<Eigen::Vector2f> uv;
  int u0 = proj.width_px, v0 = proj.height_px, u1 = -1, v1 = -1;
  // Cheap reject before the random mask access.
  const cv::Rect bbox = detail::nonzero_bounding_rect(mask, bounds_px);
  for (std::size_t i : proj.visible) {
    const cv::Point p = proj.pixel(i);
    if (!bbox.contains(p) || mask(p) == 0) continue;
    candidates.push_back(static_cast<std::uint32_t>(i));
    uv.push_back(proj.uv_px[i]);
    u0 = std::min(u0, p.x);
    v0 = std::min(v0, p.y);
    u1 = std::max(u1, p.x);
    v1 = std::max(v1, p.y);
  }
  if (candidates.empty()) return {};

  // Seed depth gate: the object's depth range in this camera.
  float lo = -std::numeric_limits<float>::infinity();
  float hi = std::numeric_limits<float>::infinity();
  std::vector<float> seed_depths;
  for (std::uint32_t s : seeds) {
    if (s < proj.size() && proj.in_image(s)) seed_depths.push_back(proj.depth_m[s]);
  }
  if (!seed_depths.empty()) {
    const double q05 = quantile(seed_depths, 0.05);
    const double q95 = quantile(seed_depths, 0.95);
    lo = static_cast<float>(q05 * (1.0 - config.seed_depth_margin_rel) - config.seed_depth_margin_m);
    hi = static_cast<float>(q95 * (1.0 + config.seed_depth_margin_rel) + config.seed_depth_margin_m);
  }

  // Mask-local nearest-depth buffer: only points inside this mask can occlude each other here,
  // so a foreground object next to the mask does not shadow the mask's own edge.
  DepthTestConfig test = config.depth_test;
  if (config.adaptive_window) {
    // Spacing of one surface: the seeds (the object's own points), else the nearest depth layer of
    // the candidates. Mixing surfaces would halve the gap where parallax interleaves their rings.
    std::vector<Eigen::Vector2f> layer;
    for (std::uint32_t s : seeds) {
      if (s < proj.size() && proj.in_image(s)) layer.push_back(proj.uv_px[s]);
    }
    if (layer.size() < 10) {
      layer.clear();
      std::vector<float> d;
      for (std::uint32_t i : candidates) d.push_back(proj.depth_m[i]);
      const double near = quantile(d, 0.05);
      for (std::uint32_t i : candidates) {
        if (passes_depth_test(proj.depth_m[i], static_cast<float>(near), test)) layer.push_back(proj.uv_px[i]);
      }
    }
    const PixelSpacing spacing = estimate_pixel_spacing(layer.size() >= 10 ? layer : uv);
    test.half_width_px = std::max(test.half_width_px, static_cast<int>(std::ceil(0.6 * spacing.du_px)) + 1);
    test.half_height_px = std::max(test.half_height_px, static_cast<int>(std::ceil(0.6 * spacing.dv_px)) + 1);
  }
  test.half_width_px = std::clamp(test.half_width_px, 0, config.max_window_half_px);
  test.half_height_px = std::clamp(test.half_height_px, 0, config.max_window_half_px);
  const cv::Rect roi(u0, v0, u1 - u0 + 1, v1 - v0 + 1);
  constexpr float kInf = std::numeric_limits<float>::infinity();
  cv::Mat1f depth(roi.size(), kInf);
  for (std::uint32_t i : candidates) {
    float& d = depth(proj.pixel(i) - roi.tl());
    d = std::min(d, proj.depth_m[i]);
  }
  cv::Mat1f nearest;
  cv::erode(depth, nearest,
            cv::getStructuringElement(cv::MORPH_RECT,
                                      cv::Size(2 * test.half_width_px + 1, 2 * test.half_height_px + 1)),
            cv::Point(-1, -1), 1, cv::BORDER_CONSTANT, cv::Scalar(kInf));
  std::vector<std::uint32_t> out;
  for (std::uint32_t i : candidates) {
    const float d = proj.depth_m[i];
    if (d < lo || d > hi) continue;
    if (!passes_depth_test(d, nearest(proj.pixel(i) - roi.tl()), test)) continue;
    out.push_back(i);
  }
  return out;
}

AssociationResult associate_points(std::span<const CameraProjection> projections,
                                   std::span<const std::vector<ViewMask>> masks,
                                   const AssociationConfig& config) {
  SNOW_CHECK(masks.size() == projections.size(),
             "associate_points: one mask list per camera projection is required");
  AssociationResult result;
  const std::size_t n = projections.empty() ? 0 : projections[0].size();
  for (const CameraProjection& p : projections) {
    SNOW_CHECK(p.size() == n, "associate_points: projections of different clouds");
  }
  const std::size_t num_cameras = projections.size();
  result.view_points.resize(num_cameras);
  std::vector<std::vector<float>> median_depth(num_cameras);
  for (std::size_t c = 0; c < num_cameras; ++c) {
    for (const ViewMask& vm : masks[c]) {
      result.view_points[c].push_back(points_in_mask(projections[c], vm.mask, vm.seeds, config, vm.bounds_px));
      median_depth[c].push_back(seed_median_depth(projections[c], vm.seeds));
    }
  }
  const auto cost_of = [&](std::size_t c, std::size_t m, std::uint32_t i) {
    return depth_cost(projections[c].depth_m[i], median_depth[c][m]);
  };

  // A point in several masks of one camera: best depth fit, then higher score, then lower index.
  std::vector<std::vector<std::vector<std::uint32_t>>> owned(num_cameras);
  std::vector<int> owner(n);
  for (std::size_t c = 0; c < num_cameras; ++c) {
    std::fill(owner.begin(), owner.end(), -1);
    for (std::size_t m = 0; m < masks[c].size(); ++m) {
      for (std::uint32_t i : result.view_points[c][m]) {
        const int o = owner[i];
        if (o < 0) {
          owner[i] = static_cast<int>(m);
          continue;
        }
        const auto om = static_cast<std::size_t>(o);
        const double a = cost_of(c, m, i);
        const double b = cost_of(c, om, i);
        if (a < b || (a == b && masks[c][m].score > masks[c][om].score)) owner[i] = static_cast<int>(m);
      }
    }
    owned[c].resize(masks[c].size());
    for (std::size_t i = 0; i < n; ++i) {
      if (owner[i] >= 0) owned[c][static_cast<std::size_t>(owner[i])].push_back(static_cast<std::uint32_t>(i));
    }
  }

  const std::vector<std::vector<MaskRef>> groups = match_views(owned, config);

  // A point claimed by several objects (through different cameras): best depth fit, then the
  // first object.
  std::vector<int> object_of(n, -1);
  std::vector<double> best(n, std::numeric_limits<double>::infinity());
  for (std::size_t g = 0; g < groups.size(); ++g) {
    for (const MaskRef& ref : groups[g]) {
      for (std::uint32_t i : owned[ref.camera_index][ref.mask_index]) {
        const double cst = cost_of(ref.camera_index, ref.mask_index, i);
        if (object_of[i] < 0 || cst < best[i]) {
          object_of[i] = static_cast<int>(g);
          best[i] = cst;
        }
      }
    }
  }
  std::vector<std::vector<std::uint32_t>> points(groups.size());
  for (std::size_t i = 0; i < n; ++i) {
    if (object_of[i] >= 0) points[static_cast<std::size_t>(object_of[i])].push_back(static_cast<std::uint32_t>(i));
  }
  std::vector<char> mapped(n, 0);
  for (std::size_t g = 0; g < groups.size(); ++g) {
    if (points[g].size() < config.min_object_points) continue;
    for (std::uint32_t i : points[g]) mapped[i] = 1;
    result.objects.push_back({std::move(points[g]), groups[g]});
  }
  for (std::size_t i = 0; i < n; ++i) {
    if (mapped[i] == 0) result.unmapped.push_back(static_cast<std::uint32_t>(i));
  }
  return result;
}

FrameSegmentation segment_frame(const PointCloud& cloud, std::span<const PinholeCamera> cameras,
                                std::span<const cv::Mat3b> images,
                                std::span<const std::vector<std::uint32_t>> clusters,
                                Segmenter& segmenter, const SegmentationConfig& config) {
  SNOW_CHECK(images.size() == cameras.size(), "segment_frame: one image (or an empty one) per camera");
  FrameSegmentation out;
  out.projections = project_cloud(cloud, cameras, config.projection);
  out.prompts = build_prompts(out.projections, clusters, config.prompts);
  out.masks.resize(cameras.size());
  for (std::size_t c = 0; c < cameras.size(); ++c) {
    CameraPrompts& prompts = out.prompts[c];
    if (images[c].empty()) {
      prompts = {};
      continue;
    }
    SNOW_CHECK(images[c].cols == cameras[c].width_px && images[c].rows == cameras[c].height_px,
               "segment_frame: image size differs from the camera's calibration (" + cameras[c].name + ")");
    if (prompts.prompts.empty()) continue;
    std::vector<MaskResult> results = segmenter.segment(images[c], prompts.prompts);
    SNOW_CHECK(results.size() == prompts.prompts.size(), "segmenter returned a wrong number of masks");
    for (std::size_t k = 0; k < results.size(); ++k) {
      ViewMask vm;
      vm.mask = std::move(results[k].mask);
      vm.bounds_px = results[k].bounds_px;
      vm.score = results[k].score;
      vm.embedding = std::move(results[k].embedding);
      vm.seeds = prompts.seeds[k];
      vm.cluster = static_cast<std::ptrdiff_t>(prompts.cluster_of_prompt[k]);
      out.masks[c].push_back(std::move(vm));
    }
  }
  out.association = associate_points(out.projections, out.masks, config.association);
  return out;
}

}  // namespace snow
