// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Weight-free default segmenter: densify the projected LiDAR support (depth-aware disks, closing
// at the measured scan-line spacing, hole filling), then let a marker watershed (or GrabCut) move
// the boundary to image edges inside a margin around it. Objects of one image run in parallel on
// the backend's own task arena. The method and its limits are described in docs/segmentation.md.
#include "snow/default_segmenter.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "detail/disk_morphology.hpp"
#include "detail/grabcut.hpp"
#include "detail/mask_util.hpp"
#include "detail/odometry_parallel.hpp"
#include "detail/zeroed_mask.hpp"
#include "snow/error.hpp"
#include "snow/projection.hpp"

namespace snow {
namespace {

constexpr std::uint8_t kOn = 255;

int to_int(double x) { return static_cast<int>(std::lround(x)); }

cv::Mat ellipse_kernel(int rx, int ry) {
  return cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(2 * std::max(rx, 0) + 1,
                                                               2 * std::max(ry, 0) + 1));
}

// Dilation by a disk of radius r, computed only where it can be non-zero: the non-zero pixels'
// box `box` grown by r. Equals detail::dilate_disk on the whole mask.
cv::Mat1b dilate_disk(const cv::Mat1b& mask, const cv::Rect& box, int r) {
  cv::Mat1b out(mask.size(), std::uint8_t{0});
  if (box.area() == 0) return out;
  const cv::Rect reach = (box + cv::Size(2 * r, 2 * r) - cv::Point(r, r)) & cv::Rect(cv::Point(0, 0), mask.size());
  detail::dilate_disk(mask(reach), r).copyTo(out(reach));
  return out;
}

// Erosion by a disk of radius r (outside the mask's frame counts as background), computed on the
// non-zero pixels' box `box` only: beyond it everything is background anyway.
cv::Mat1b erode_disk(const cv::Mat1b& mask, const cv::Rect& box, int r) {
  cv::Mat1b out(mask.size(), std::uint8_t{0});
  if (box.area() == 0) return out;
  detail::erode_disk(mask(box), r).copyTo(out(box));
  return out;
}

// Pixels not reachable from the border through background are holes; set them. Holes lie inside
// the non-zero pixels' box, so the flood runs on that box with a one-pixel frame.
cv::Mat1b fill_holes(const cv::Mat1b& mask) {
  const cv::Rect box = detail::nonzero_bounding_rect(mask);
  cv::Mat1b out = mask.clone();
  if (box.area() == 0) return out;
  cv::Mat1b padded;
  cv::copyMakeBorder(mask(box), padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::floodFill(padded, cv::Point(0, 0), cv::Scalar(kOn));
  out(box).setTo(kOn, padded(cv::Rect(1, 1, box.width, box.height)) == 0);
  return out;
}

double iou(const cv::Mat1b& a, const cv::Mat1b& b) {
  const double inter = cv::countNonZero(a & b);
  const double uni = cv::countNonZero(a | b);
  return uni > 0 ? inter / uni : 0.0;
}

struct PixelPrompt {
  std::vector<cv::Point> positive;
  std::vector<cv::Point> negative;
};

// Prompt points of the image as integer pixels (those outside the image are ignored).
PixelPrompt pixel_points(const ObjectPrompt& prompt, const cv::Size& size) {
  PixelPrompt out;
  for (std::size_t i = 0; i < prompt.points_px.size(); ++i) {
    const Eigen::Vector2f& p = prompt.points_px[i];
    if (!p.allFinite()) continue;
    const cv::Point q(to_int(p.x()), to_int(p.y()));
    if (q.x < 0 || q.y < 0 || q.x >= size.width || q.y >= size.height) continue;
    (prompt.labels[i] == 1 ? out.positive : out.negative).push_back(q);
  }
  return out;
}

// Image-sized mask from a mask of the work rectangle (lazily zeroed memory: only the rows of the
// rectangle are written).
cv::Mat1b full_size(const cv::Mat1b& local, const cv::Rect& rect, const cv::Size& size) {
  cv::Mat1b full = detail::zeroed_mask(size);
  if (!local.empty()) local.copyTo(full(rect));
  return full;
}

class DefaultSegmenter final : public Segmenter {
 public:
  explicit DefaultSegmenter(const DefaultSegmenterConfig& config)
      : config_(config), runner_(config.num_threads) {}

  [[nodiscard]] std::string_view name() const override { return "default"; }

  std::vector<MaskResult> segment(const cv::Mat3b& bgr, std::span<const ObjectPrompt> prompts) override {
    SNOW_CHECK(!bgr.empty() || prompts.empty(), "DefaultSegmenter::segment: empty image");
    // Objects are independent: each task writes only its own slot, so the masks do not depend on
    // the thread count (GrabCut's colour clustering is seed-free; cv::grabCut's RNG is thread-local
    // and re-seeded per object).
    std::vector<MaskResult> out(prompts.size());
    runner_.for_each_chunk(prompts.size(), [&](std::size_t i) { out[i] = segment_one(bgr, prompts[i]); });
    return out;
  }

 private:
  struct Work {
    cv::Rect rect;       // work rectangle in image pixels; masks below are in its coordinates
    cv::Mat1b support;   // densified support
    double median_radius_px = 0;
  };

  MaskResult segment_one(const cv::Mat3b& bgr, const ObjectPrompt& prompt) const {
    SNOW_CHECK(prompt.labels.size() == prompt.points_px.size(),
               "ObjectPrompt: labels and points_px must have the same size");
    SNOW_CHECK(prompt.support_depth_m.empty() || prompt.support_depth_m.size() == prompt.support_px.size(),
               "ObjectPrompt: support_depth_m must be empty or match support_px");
    const cv::Size size = bgr.size();
    const PixelPrompt points = pixel_points(prompt, size);
    MaskResult result;

    std::vector<Eigen::Vector2f> support_uv;
    std::vector<float> support_depth;
    for (std::size_t i = 0; i < prompt.support_px.size(); ++i) {
      const Eigen::Vector2f& p = prompt.support_px[i];
      if (!p.allFinite() || p.x() < -0.5F || p.y() < -0.5F || p.x() > static_cast<float>(size.width) - 0.5F ||
          p.y() > static_cast<float>(size.height) - 0.5F) {
        continue;
      }
      support_uv.push_back(p);
      support_depth.push_back(prompt.support_depth_m.empty() ? 0.F : prompt.support_depth_m[i]);
    }

    if (!support_uv.empty()) {
      const Work work = densify(support_uv, support_depth, prompt.focal_px, points, size);
      cv::Mat1b mask = work.support;
      double agreement = 1.0;
      if (config_.refine_with_image) {
        const cv::Mat1b refined = refine(bgr, work, points);
        if (!refined.empty()) {
          agreement = iou(refined, work.support);
          const double ratio = static_cast<double>(cv::countNonZero(refined)) /
                               std::max(1, cv::countNonZero(work.support));
          if (ratio >= config_.min_area_ratio && ratio <= config_.max_area_ratio) mask = refined;
        }
      }
      result.mask = full_size(mask, work.rect, size);
      const cv::Rect box = detail::nonzero_bounding_rect(mask);
      result.bounds_px = box.empty() ? work.rect : box + work.rect.tl();  // carving only clears pixels
      carve_negatives(result.mask, points);
      result.score = static_cast<float>(agreement * point_agreement(result.mask, points));
      return result;
    }
    if (points.positive.empty() && !prompt.box_px) {  // nothing to segment from
      result.mask = detail::zeroed_mask(size);
      return result;
    }
    cv::Mat1b mask = from_points_or_box(bgr, points, prompt.box_px);
    carve_negatives(mask, points);
    result.mask = mask;
    result.score = static_cast<float>(point_agreement(mask, points) * (cv::countNonZero(mask) > 0 ? 0.5 : 0.0));
    return result;
  }

  // Negative prompt points are definite background: their disks never belong to the mask.
  void carve_negatives(cv::Mat1b& mask, const PixelPrompt& points) const {
    for (const cv::Point& p : points.negative) {
      cv::circle(mask, p, config_.prompt_point_radius_px, cv::Scalar(0), cv::FILLED);
    }
  }

  // Fraction of positive points inside times fraction of negative points outside.
  static double point_agreement(const cv::Mat1b& mask, const PixelPrompt& points) {
    double pos = 1.0;
    double neg = 1.0;
    if (!points.positive.empty()) {
      int in = 0;
      for (const cv::Point& p : points.positive) in += mask(p) != 0 ? 1 : 0;
      pos = static_cast<double>(in) / static_cast<double>(points.positive.size());
    }
    if (!points.negative.empty()) {
      int out = 0;
      for (const cv::Point& p : points.negative) out += mask(p) == 0 ? 1 : 0;
      neg = static_cast<double>(out) / static_cast<double>(points.negative.size());
    }
    return pos * neg;
  }

  // Depth-aware densification of the support (SNOW §3.2 uses the projected cluster points as the
  // prompt; here they also are the geometric evidence of the mask).
  Work densify(const std::vector<Eigen::Vector2f>& uv, const std::vector<float>& depth_m, float focal_px,
               const PixelPrompt& points, const cv::Size& size) const {
    std::vector<double> radius(uv.size());
    for (std::size_t i = 0; i < uv.size(); ++i) {
      const double r = (focal_px > 0 && depth_m[i] > 0)
                           ? static_cast<double>(focal_px) * config_.splat_radius_m / depth_m[i]
                           : config_.fallback_splat_radius_px;
      radius[i] = std::clamp(r, config_.min_splat_radius_px, config_.max_splat_radius_px);
    }
    std::vector<double> sorted = radius;
    std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2),
                     sorted.end());
    const double r_med = sorted[sorted.size() / 2];
    // Bridge the gaps the disks leave between scan lines: closing radius per axis from the
    // measured spacing minus the disks' own reach.
    const PixelSpacing spacing = estimate_pixel_spacing(uv);
    const auto closing = [&](float gap) {
      return to_int(std::clamp(config_.closing_gap_factor * std::max(0.0, gap - 2.0 * r_med) + 1.0, 1.0,
                               config_.max_closing_radius_px));
    };
    const int crx = closing(spacing.du_px);
    const int cry = closing(spacing.dv_px);

    float umin = uv[0].x(), umax = uv[0].x(), vmin = uv[0].y(), vmax = uv[0].y();
    for (const auto& p : uv) {
      umin = std::min(umin, p.x());
      umax = std::max(umax, p.x());
      vmin = std::min(vmin, p.y());
      vmax = std::max(vmax, p.y());
    }
    // The work rectangle holds the support (disks reach at most r_max beyond the points; the
    // closing stays inside their convex hull), the refinement margin (computed from the support's
    // box, bounded here from above) and the closing's own reach, so nothing is clipped by it.
    const double r_max = std::max(*std::max_element(radius.begin(), radius.end()),
                                  static_cast<double>(config_.prompt_point_radius_px));
    const double side_max = std::max(umax - umin, vmax - vmin) + 2.0 * r_max + 1.0;
    const int margin_max = std::clamp(static_cast<int>(std::ceil(config_.margin_fraction * side_max)),
                                      config_.min_margin_px, config_.max_margin_px);
    const int pad = static_cast<int>(std::ceil(r_max)) + std::max(crx, cry) + margin_max + 4;
    Work work;
    work.median_radius_px = r_med;
    work.rect = cv::Rect(cv::Point(to_int(umin) - pad, to_int(vmin) - pad),
                         cv::Point(to_int(umax) + pad + 1, to_int(vmax) + pad + 1)) &
                cv::Rect(cv::Point(0, 0), size);
    cv::Mat1b support(work.rect.size(), std::uint8_t{0});
    const cv::Point origin = work.rect.tl();
    for (std::size_t i = 0; i < uv.size(); ++i) {
      const cv::Point c(to_int(uv[i].x()) - origin.x, to_int(uv[i].y()) - origin.y);
      cv::circle(support, c, to_int(radius[i]), cv::Scalar(kOn), cv::FILLED, cv::LINE_8);
    }
    for (const cv::Point& p : points.positive) {
      const cv::Point q = p - origin;
      if (q.inside(cv::Rect(cv::Point(0, 0), support.size()))) {
        cv::circle(support, q, config_.prompt_point_radius_px, cv::Scalar(kOn), cv::FILLED);
      }
    }
    cv::morphologyEx(support, support, cv::MORPH_CLOSE, ellipse_kernel(crx, cry), cv::Point(-1, -1), 1,
                     cv::BORDER_CONSTANT, cv::Scalar(0));
    if (config_.fill_holes) support = fill_holes(support);
    work.support = support;
    return work;
  }

  // Boundary refinement seeded by the support: the eroded core and positive points are definite
  // foreground, negative points and everything beyond a band around the support definite
  // background; the method (watershed or GrabCut) decides the band. Returns an empty mask when it
  // cannot run (no room for background, no foreground seed, degenerate colour models).
  cv::Mat1b refine(const cv::Mat3b& bgr, const Work& work, const PixelPrompt& points) const {
    const cv::Mat1b& s = work.support;
    const cv::Rect box = detail::nonzero_bounding_rect(s);
    if (box.area() == 0) return {};
    const int margin = std::clamp(to_int(config_.margin_fraction * std::max(box.width, box.height)),
                                  config_.min_margin_px, config_.max_margin_px);
    const bool watershed = config_.refinement == ImageRefinement::kWatershed;
    // GrabCut's colour models use the whole margin as probable background; the watershed may be
    // given a narrower band (its flood fronts meet halfway across regions without edges).
    const int band = watershed ? std::max(1, to_int(config_.watershed_band_fraction * margin)) : margin;
    const cv::Mat1b allowed = dilate_disk(s, box, band);
    // The disks reach r_med beyond the points: eroding by that (plus the closing's slack) leaves the
    // region the LiDAR points themselves cover, which is definite foreground.
    const int core_r = std::min(to_int(work.median_radius_px) + config_.core_erosion_px,
                                to_int(0.25 * std::min(box.width, box.height)));
    const cv::Mat1b core = erode_disk(s, box, core_r);

    const cv::Rect local(cv::Point(0, 0), s.size());
    const cv::Rect roi = (detail::nonzero_bounding_rect(allowed) + cv::Size(4, 4) - cv::Point(2, 2)) & local;
    cv::Mat1b gc(roi.size(), static_cast<std::uint8_t>(cv::GC_BGD));
    gc.setTo(cv::GC_PR_BGD, allowed(roi));
    gc.setTo(cv::GC_PR_FGD, s(roi));
    gc.setTo(cv::GC_FGD, core(roi));
    const cv::Point origin = work.rect.tl() + roi.tl();
    for (const cv::Point& p : points.positive) {
      cv::circle(gc, p - origin, config_.prompt_point_radius_px, cv::Scalar(cv::GC_FGD), cv::FILLED);
    }
    for (const cv::Point& p : points.negative) {
      cv::circle(gc, p - origin, config_.prompt_point_radius_px, cv::Scalar(cv::GC_BGD), cv::FILLED);
    }
    const cv::Mat3b image = bgr(cv::Rect(work.rect.tl() + roi.tl(), roi.size()));
    cv::Mat1b fg;
    if (watershed) {
      if (cv::countNonZero(gc == cv::GC_FGD) == 0 || cv::countNonZero(gc == cv::GC_BGD) == 0) return {};
      fg = run_watershed(image, gc, s(roi));
    } else {
      const int n_bg = cv::countNonZero((gc == cv::GC_BGD) | (gc == cv::GC_PR_BGD));
      const int n_fg = cv::countNonZero((gc == cv::GC_FGD) | (gc == cv::GC_PR_FGD));
      if (n_bg < 16 || n_fg < 16) return {};
      fg = run_grabcut(image, gc);
    }
    if (fg.empty()) return {};
    fg &= allowed(roi);
    cv::Mat1b refined(s.size(), std::uint8_t{0});
    fg.copyTo(refined(roi));
    refined = keep_supported_components(refined, s, core, points, work.rect.tl(), roi);
    if (config_.fill_holes) refined = fill_holes(refined);
    return refined;
  }

  // Marker watershed on the (lightly smoothed) colour region: definite foreground floods as label
  // 1, definite background as label 2, the probable labels are the unknown band. Watershed-line
  // pixels (-1) go to the foreground where they lie on the support. Returns the foreground.
  cv::Mat1b run_watershed(const cv::Mat3b& image, const cv::Mat1b& gc, const cv::Mat1b& support) const {
    cv::Mat3b img;
    if (config_.watershed_smoothing_px > 0) {
      cv::GaussianBlur(image, img, cv::Size(0, 0), config_.watershed_smoothing_px, 0, cv::BORDER_REPLICATE);
    } else {
      img = image.clone();
    }
    cv::Mat1i markers(gc.size(), 0);
    markers.setTo(1, gc == cv::GC_FGD);
    markers.setTo(2, gc == cv::GC_BGD);
    cv::watershed(img, markers);
    cv::Mat1b fg;
    fg = markers == 1;
    fg |= (markers == -1) & (support != 0);
    return fg;
  }

  // Runs GrabCut on an image region with an initial label mask, downscaling large regions.
  // Returns the foreground (definite or probable) at the region's size, or empty on failure.
  cv::Mat1b run_grabcut(const cv::Mat3b& image, cv::Mat1b gc) const {
    // Downscale by area, not by the longer side, so thin objects (poles, people) keep their width.
    const double area = static_cast<double>(image.cols) * static_cast<double>(image.rows);
    const double scale = area > config_.max_grabcut_area_px ? std::sqrt(config_.max_grabcut_area_px / area) : 1.0;
    cv::Mat3b img = image;
    if (scale < 1.0) {
      const cv::Size small(std::max(1, to_int(image.cols * scale)), std::max(1, to_int(image.rows * scale)));
      cv::resize(image, img, small, 0, 0, cv::INTER_AREA);
      cv::Mat1b g;
      cv::resize(gc, g, small, 0, 0, cv::INTER_NEAREST);
      gc = g;
    }
    const int n_bg = cv::countNonZero((gc == cv::GC_BGD) | (gc == cv::GC_PR_BGD));
    const int n_fg = cv::countNonZero((gc == cv::GC_FGD) | (gc == cv::GC_PR_FGD));
    if (n_bg < 8 || n_fg < 8) return {};
    if (config_.refinement != ImageRefinement::kGrabCutOpenCv) {
      detail::GrabCutOptions options;
      options.iterations = config_.grabcut_iterations;
      if (!detail::grab_cut(img, gc, options).ok) return {};
    } else if (!run_opencv_grabcut(img, gc)) {
      return {};
    }
    cv::Mat1b fg;
    fg = (gc == cv::GC_FGD) | (gc == cv::GC_PR_FGD);
    if (scale < 1.0) {
      cv::Mat1b up;
      cv::resize(fg, up, image.size(), 0, 0, cv::INTER_LINEAR);
      fg = up > 127;
    }
    return fg;
  }

  // cv::grabCut on the labels `gc` (updated in place); false when its colour models are degenerate.
  bool run_opencv_grabcut(const cv::Mat3b& img, cv::Mat1b& gc) const {
    cv::Mat bgd_model;
    cv::Mat fgd_model;
    // GrabCut seeds its colour models with k-means on OpenCV's thread-local RNG: fix the seed for
    // deterministic masks and restore the caller's RNG state afterwards.
    cv::RNG& rng = cv::theRNG();
    const std::uint64_t saved_state = rng.state;
    rng.state = 0x5EED5EEDULL;
    try {
      cv::grabCut(img, gc, cv::Rect(), bgd_model, fgd_model, config_.grabcut_iterations,
                  cv::GC_INIT_WITH_MASK);
    } catch (const cv::Exception&) {
      rng.state = saved_state;
      return false;  // degenerate colour models (e.g. a flat region): no image evidence
    }
    rng.state = saved_state;
    return true;
  }

  // Keeps the connected components of `mask` that hold a positive prompt point, touch the core, or
  // lie mostly on the support; drops image-only blobs that GrabCut found in the margin. `area`
  // holds every non-zero pixel of `mask` (the components are found there only).
  static cv::Mat1b keep_supported_components(const cv::Mat1b& mask, const cv::Mat1b& support,
                                             const cv::Mat1b& core, const PixelPrompt& points,
                                             const cv::Point& origin, const cv::Rect& area) {
    const cv::Mat1b m = mask(area);
    cv::Mat1i labels;
    const int n = cv::connectedComponents(m, labels, 8, CV_32S);
    if (n <= 2) return mask;
    std::vector<int> area_px(static_cast<std::size_t>(n), 0);
    std::vector<int> on_support(static_cast<std::size_t>(n), 0);
    std::vector<char> keep(static_cast<std::size_t>(n), 0);
    const cv::Mat1b s = support(area);
    const cv::Mat1b k = core(area);
    for (int r = 0; r < m.rows; ++r) {
      for (int c = 0; c < m.cols; ++c) {
        const auto l = static_cast<std::size_t>(labels(r, c));
        if (l == 0) continue;
        ++area_px[l];
        if (s(r, c) != 0) ++on_support[l];
        if (k(r, c) != 0) keep[l] = 1;
      }
    }
    const cv::Rect local(cv::Point(0, 0), m.size());
    for (const cv::Point& p : points.positive) {
      const cv::Point q = p - origin - area.tl();
      if (q.inside(local) && labels(q) != 0) keep[static_cast<std::size_t>(labels(q))] = 1;
    }
    cv::Mat1b out(mask.size(), std::uint8_t{0});
    for (int r = 0; r < m.rows; ++r) {
      std::uint8_t* o = out.ptr<std::uint8_t>(area.y + r) + area.x;
      for (int c = 0; c < m.cols; ++c) {
        const auto l = static_cast<std::size_t>(labels(r, c));
        if (l != 0 && (keep[l] != 0 || 2 * on_support[l] >= area_px[l])) o[c] = kOn;
      }
    }
    return out;
  }

  // No LiDAR support: GrabCut in a box (given, or grown around the positive points). A documented
  // fallback for isolated backend tests; far weaker than the support-driven path.
  cv::Mat1b from_points_or_box(const cv::Mat3b& bgr, const PixelPrompt& points,
                               const std::optional<Eigen::AlignedBox2f>& box_px) const {
    const cv::Rect image_rect(cv::Point(0, 0), bgr.size());
    cv::Rect inner;
    if (box_px && !box_px->isEmpty()) {
      inner = cv::Rect(cv::Point(to_int(box_px->min().x()), to_int(box_px->min().y())),
                       cv::Point(to_int(box_px->max().x()) + 1, to_int(box_px->max().y()) + 1));
    } else {
      const cv::Rect spread = cv::boundingRect(points.positive);
      const int half = std::max(config_.points_only_half_size_px, std::max(spread.width, spread.height));
      inner = cv::Rect(spread.tl() - cv::Point(half, half), spread.br() + cv::Point(half, half));
    }
    inner &= image_rect;
    const int frame = std::max(4, config_.min_margin_px);
    const cv::Rect roi = (inner + cv::Size(2 * frame, 2 * frame) - cv::Point(frame, frame)) & image_rect;
    if (inner.area() == 0 || roi.area() == 0) return detail::zeroed_mask(bgr.size());
    cv::Mat1b gc(roi.size(), static_cast<std::uint8_t>(cv::GC_BGD));
    const cv::Rect inner_local(inner.tl() - roi.tl(), inner.size());
    if (box_px) {
      gc(inner_local).setTo(cv::GC_PR_FGD);
    } else {
      // Probable foreground near the points, probable background elsewhere in the window.
      gc(inner_local).setTo(cv::GC_PR_BGD);
      const int r = std::max(config_.prompt_point_radius_px, config_.points_only_half_size_px / 2);
      for (const cv::Point& p : points.positive) {
        cv::circle(gc, p - roi.tl(), r, cv::Scalar(cv::GC_PR_FGD), cv::FILLED);
      }
    }
    for (const cv::Point& p : points.positive) {
      cv::circle(gc, p - roi.tl(), config_.prompt_point_radius_px, cv::Scalar(cv::GC_FGD), cv::FILLED);
    }
    for (const cv::Point& p : points.negative) {
      cv::circle(gc, p - roi.tl(), config_.prompt_point_radius_px, cv::Scalar(cv::GC_BGD), cv::FILLED);
    }
    cv::Mat1b fg = run_grabcut(bgr(roi), gc);
    cv::Mat1b local(roi.size(), std::uint8_t{0});
    if (fg.empty()) {
      // No usable colour model: fall back to the probable-foreground seed region.
      local.setTo(kOn, (gc == cv::GC_FGD) | (gc == cv::GC_PR_FGD));
    } else {
      const cv::Mat1b none(roi.size(), std::uint8_t{0});
      local = keep_supported_components(fg, none, none, points, roi.tl(), cv::Rect(cv::Point(0, 0), roi.size()));
      if (!points.positive.empty()) {
        // Only the components holding a positive point survive in this mode.
        cv::Mat1i labels;
        cv::connectedComponents(local, labels, 8, CV_32S);
        cv::Mat1b keep(roi.size(), std::uint8_t{0});
        for (const cv::Point& p : points.positive) {
          const cv::Point q = p - roi.tl();
          if (q.inside(cv::Rect(cv::Point(0, 0), roi.size())) && labels(q) != 0) keep.setTo(kOn, labels == labels(q));
        }
        local = keep;
      }
    }
    if (config_.fill_holes) local = fill_holes(local);
    return full_size(local, roi, bgr.size());
  }

  DefaultSegmenterConfig config_;
  detail::ChunkRunner runner_;
};


}  // namespace

void validate(const DefaultSegmenterConfig& c, std::string_view path) {
  const auto require = [&](bool ok, const char* field, const char* rule, double value) {
    if (!ok) {
      throw ConfigError(std::string(path) + "." + field + " must be " + rule + ", got " + std::to_string(value));
    }
  };
  require(c.splat_radius_m > 0, "splat_radius_m", "> 0", c.splat_radius_m);
  require(c.min_splat_radius_px >= 0, "min_splat_radius_px", ">= 0", c.min_splat_radius_px);
  require(c.max_splat_radius_px >= c.min_splat_radius_px, "max_splat_radius_px", ">= min_splat_radius_px",
          c.max_splat_radius_px);
  require(c.max_splat_radius_px <= 200, "max_splat_radius_px", "<= 200", c.max_splat_radius_px);
  require(c.fallback_splat_radius_px >= 0, "fallback_splat_radius_px", ">= 0", c.fallback_splat_radius_px);
  require(c.closing_gap_factor >= 0, "closing_gap_factor", ">= 0", c.closing_gap_factor);
  require(c.max_closing_radius_px >= 1 && c.max_closing_radius_px <= 200, "max_closing_radius_px",
          "in [1, 200]", c.max_closing_radius_px);
  require(c.grabcut_iterations >= 1 && c.grabcut_iterations <= 50, "grabcut_iterations", "in [1, 50]",
          c.grabcut_iterations);
  require(c.margin_fraction >= 0, "margin_fraction", ">= 0", c.margin_fraction);
  require(c.min_margin_px >= 1, "min_margin_px", ">= 1", c.min_margin_px);
  require(c.max_margin_px >= c.min_margin_px && c.max_margin_px <= 500, "max_margin_px",
          "in [min_margin_px, 500]", c.max_margin_px);
  require(c.core_erosion_px >= 0 && c.core_erosion_px <= 100, "core_erosion_px", "in [0, 100]",
          c.core_erosion_px);
  require(c.prompt_point_radius_px >= 0 && c.prompt_point_radius_px <= 100, "prompt_point_radius_px",
          "in [0, 100]", c.prompt_point_radius_px);
  require(c.max_grabcut_area_px >= 256, "max_grabcut_area_px", ">= 256", c.max_grabcut_area_px);
  require(c.min_area_ratio >= 0 && c.min_area_ratio <= 1, "min_area_ratio", "in [0, 1]", c.min_area_ratio);
  require(c.max_area_ratio >= 1, "max_area_ratio", ">= 1", c.max_area_ratio);
  require(c.watershed_band_fraction > 0 && c.watershed_band_fraction <= 1, "watershed_band_fraction",
          "in (0, 1]", c.watershed_band_fraction);
  require(c.watershed_smoothing_px >= 0 && c.watershed_smoothing_px <= 20, "watershed_smoothing_px",
          "in [0, 20]", c.watershed_smoothing_px);
  require(c.num_threads >= 0 && c.num_threads <= 1024, "num_threads", "in [0, 1024]", c.num_threads);
  require(c.points_only_half_size_px >= 4, "points_only_half_size_px", ">= 4", c.points_only_half_size_px);
}

std::unique_ptr<Segmenter> make_default_segmenter(const DefaultSegmenterConfig& config) {
  validate(config);
  return std::make_unique<DefaultSegmenter>(config);
}

}  // namespace snow
