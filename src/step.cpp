// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/step.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include <opencv2/imgproc.hpp>

#include "detail/mask_util.hpp"
#include "snow/error.hpp"

namespace snow {

void validate(const StepConfig& config) {
  if (config.grid_rows < 1) {
    throw ConfigError("step.grid_rows must be >= 1, got " + std::to_string(config.grid_rows));
  }
  if (config.grid_cols < 1) {
    throw ConfigError("step.grid_cols must be >= 1, got " + std::to_string(config.grid_cols));
  }
  if (!(config.threshold >= 0.0 && config.threshold < 1.0)) {
    throw ConfigError("step.threshold must be in [0, 1), got " + std::to_string(config.threshold));
  }
}

cv::Rect grid_cell_rect(int image_width_px, int image_height_px, int grid_rows, int grid_cols,
                        int row, int col) {
  SNOW_CHECK(grid_rows > 0 && grid_cols > 0, "grid must have at least one cell");
  SNOW_CHECK(row >= 0 && row < grid_rows && col >= 0 && col < grid_cols, "cell outside the grid");
  // 64-bit products: a large image times a large grid must not overflow.
  const auto edge = [](int size, int cells, int i) {
    return static_cast<int>(static_cast<std::int64_t>(i) * size / cells);
  };
  const int x0 = edge(image_width_px, grid_cols, col);
  const int x1 = edge(image_width_px, grid_cols, col + 1);
  const int y0 = edge(image_height_px, grid_rows, row);
  const int y1 = edge(image_height_px, grid_rows, row + 1);
  return {x0, y0, x1 - x0, y1 - y0};
}

StepView encode_view(const cv::Mat1b& mask, const std::string& camera, float mask_score,
                     const StepConfig& config, const cv::Rect& bounds_px) {
  SNOW_CHECK(!mask.empty(), "encode_view needs a non-empty mask");
  validate(config);
  StepView view;
  view.camera = camera;
  view.image_width_px = mask.cols;
  view.image_height_px = mask.rows;
  view.grid_rows = config.grid_rows;
  view.grid_cols = config.grid_cols;
  view.mask_score = mask_score;

  // Per-cell pixel counts in one pass over the mask's bounding box (found first, vectorized: an
  // object covers a small part of the image).
  const auto n_cells = static_cast<std::size_t>(config.grid_rows) *
                       static_cast<std::size_t>(config.grid_cols);
  std::vector<std::int64_t> count(n_cells, 0);
  std::vector<int> col_of_x(static_cast<std::size_t>(mask.cols));
  for (int c = 0, x = 0; c < config.grid_cols; ++c) {
    const cv::Rect r = grid_cell_rect(mask.cols, mask.rows, config.grid_rows, config.grid_cols, 0, c);
    for (; x < r.x + r.width; ++x) col_of_x[static_cast<std::size_t>(x)] = c;
  }
  std::vector<int> row_of_y(static_cast<std::size_t>(mask.rows));
  for (int r = 0, y = 0; r < config.grid_rows; ++r) {
    const cv::Rect rr = grid_cell_rect(mask.cols, mask.rows, config.grid_rows, config.grid_cols, r, 0);
    for (; y < rr.y + rr.height; ++y) row_of_y[static_cast<std::size_t>(y)] = r;
  }
  const cv::Rect bbox = detail::nonzero_bounding_rect(mask, bounds_px);
  for (int y = bbox.y; y < bbox.y + bbox.height; ++y) {
    const unsigned char* row = mask.ptr<unsigned char>(y);
    std::int64_t* row_count = count.data() + static_cast<std::ptrdiff_t>(row_of_y[static_cast<std::size_t>(y)]) *
                                                 config.grid_cols;
    for (int x = bbox.x; x < bbox.x + bbox.width; ++x) {
      if (row[x] != 0) ++row_count[col_of_x[static_cast<std::size_t>(x)]];
    }
  }
  std::int64_t area = 0;
  for (auto c : count) area += c;
  view.mask_area_px = area;
  if (area > 0) view.mask_bbox_px = bbox;

  for (int r = 0; r < config.grid_rows; ++r) {
    for (int c = 0; c < config.grid_cols; ++c) {
      const int cell = r * config.grid_cols + c;
      const std::int64_t inside = count[static_cast<std::size_t>(cell)];
      if (inside == 0) continue;
      const cv::Rect rect = grid_cell_rect(mask.cols, mask.rows, config.grid_rows, config.grid_cols, r, c);
      const auto cell_area = static_cast<std::int64_t>(rect.width) * rect.height;
      const double denom = config.rule == PatchOverlapRule::kContainment
                               ? static_cast<double>(cell_area)
                               : static_cast<double>(cell_area + area - inside);
      const double overlap = static_cast<double>(inside) / denom;
      if (overlap > config.threshold) {
        view.patches.push_back({cell, r, c, static_cast<float>(overlap), rect});
      }
    }
  }
  return view;
}

ShapeToken shape_token(std::span<const Eigen::Vector3d> points) {
  ShapeToken s;
  if (points.empty()) return s;
  const auto n = static_cast<double>(points.size());
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  s.min_m = points.front();
  s.max_m = points.front();
  for (const auto& p : points) {
    sum += p;
    s.min_m = s.min_m.cwiseMin(p);
    s.max_m = s.max_m.cwiseMax(p);
  }
  s.mean_m = sum / n;
  // Two-pass variance (numerically stable), population: divide by N as numpy's default ddof=0.
  Eigen::Vector3d sq = Eigen::Vector3d::Zero();
  for (const auto& p : points) sq += (p - s.mean_m).cwiseAbs2();
  s.std_m = (sq / n).cwiseSqrt();
  return s;
}

ShapeToken shape_token(std::span<const Eigen::Vector3f> points_lidar, const Eigen::Isometry3d& T_world_lidar) {
  std::vector<Eigen::Vector3d> p_world;
  p_world.reserve(points_lidar.size());
  for (const Eigen::Vector3f& p : points_lidar) p_world.push_back(T_world_lidar * p.cast<double>());
  return shape_token(p_world);
}

void accumulate_colour_histogram(const cv::Mat3b& bgr, const cv::Mat1b& mask,
                                 std::vector<double>& histogram, const cv::Rect& bounds_px) {
  SNOW_CHECK(bgr.size() == mask.size(), "colour histogram: image and mask sizes differ");
  histogram.resize(kColourHistogramBins, 0.0);
  const cv::Rect bbox = detail::nonzero_bounding_rect(mask, bounds_px);
  for (int y = bbox.y; y < bbox.y + bbox.height; ++y) {
    const unsigned char* m = mask.ptr<unsigned char>(y);
    const cv::Vec3b* px = bgr.ptr<cv::Vec3b>(y);
    for (int x = bbox.x; x < bbox.x + bbox.width; ++x) {
      if (m[x] == 0) continue;
      const int bin = (px[x][0] >> 6) * 16 + (px[x][1] >> 6) * 4 + (px[x][2] >> 6);
      histogram[static_cast<std::size_t>(bin)] += 1.0;
    }
  }
}

StepToken encode_step(std::size_t frame_index, double stamp_s, const PointCloud& cloud_lidar,
                      const Eigen::Isometry3d& T_world_lidar, const ObjectObservation& observation,
                      const StepConfig& config) {
  StepToken t;
  t.frame_index = frame_index;
  t.stamp_s = stamp_s;
  t.t_start_s = stamp_s;
  t.t_end_s = stamp_s;
  t.point_indices = observation.point_indices;
  std::sort(t.point_indices.begin(), t.point_indices.end());
  t.point_indices.erase(std::unique(t.point_indices.begin(), t.point_indices.end()),
                        t.point_indices.end());
  std::vector<Eigen::Vector3f> p_lidar;
  p_lidar.reserve(t.point_indices.size());
  for (const std::uint32_t i : t.point_indices) {
    SNOW_CHECK(i < cloud_lidar.size(), "encode_step: point index outside the cloud");
    p_lidar.push_back(cloud_lidar.xyz[i]);
  }
  t.num_points = static_cast<std::int64_t>(p_lidar.size());
  t.shape = shape_token(p_lidar, T_world_lidar);
  t.centroid_world_m = t.shape.mean_m;

  std::vector<double> hist;
  std::size_t embedding_dim = 0;
  bool embeddings_agree = true;
  std::vector<double> embedding_sum;
  std::size_t n_embeddings = 0;
  for (const auto& v : observation.views) {
    if (v.mask.empty()) continue;
    t.views.push_back(encode_view(v.mask, v.camera, v.score, config, v.bounds_px));
    // The view's exact box bounds the histogram's pixels too.
    if (!v.bgr.empty()) accumulate_colour_histogram(v.bgr, v.mask, hist, t.views.back().mask_bbox_px);
    if (!v.embedding.empty()) {
      if (embedding_dim == 0) {
        embedding_dim = v.embedding.size();
        embedding_sum.assign(embedding_dim, 0.0);
      }
      if (v.embedding.size() != embedding_dim) {
        embeddings_agree = false;
        continue;
      }
      for (std::size_t k = 0; k < embedding_dim; ++k) embedding_sum[k] += v.embedding[k];
      ++n_embeddings;
    }
  }
  std::stable_sort(t.views.begin(), t.views.end(),
                   [](const StepView& a, const StepView& b) { return a.camera < b.camera; });
  double total = 0;
  for (double h : hist) total += h;
  if (total > 0) {
    t.colour_histogram.resize(hist.size());
    for (std::size_t k = 0; k < hist.size(); ++k) t.colour_histogram[k] = static_cast<float>(hist[k] / total);
  }
  if (embeddings_agree && n_embeddings > 0) {
    t.embedding.resize(embedding_dim);
    for (std::size_t k = 0; k < embedding_dim; ++k) {
      t.embedding[k] = static_cast<float>(embedding_sum[k] / static_cast<double>(n_embeddings));
    }
  }
  return t;
}

namespace {

std::string fmt1(double v) {
  std::ostringstream s;
  s.setf(std::ios::fixed);
  s.precision(1);
  s << v;
  return s.str();
}

}  // namespace

std::vector<Release> check_plausibility(std::span<const StepToken> tokens,
                                        const PlausibilityLimits& limits) {
  std::vector<Release> out;
  for (std::size_t i = 0; i < tokens.size(); ++i) {
    const StepToken& t = tokens[i];
    const Eigen::Vector3d e = t.shape.extent_m();
    const double horiz_long = std::max(e.x(), e.y());
    const double horiz_short = std::max(std::min(e.x(), e.y()), 0.1);
    std::string reason;
    if (limits.min_points > 0 && t.num_points < limits.min_points) {
      reason = std::to_string(t.num_points) + " points < " + std::to_string(limits.min_points);
    } else if (limits.max_extent_m > 0 && horiz_long > limits.max_extent_m) {
      reason = "horizontal extent " + fmt1(horiz_long) + " m > " + fmt1(limits.max_extent_m) + " m";
    } else if (limits.max_height_m > 0 && e.z() > limits.max_height_m) {
      reason = "height " + fmt1(e.z()) + " m > " + fmt1(limits.max_height_m) + " m";
    } else if (limits.max_std_m > 0 && t.shape.std_m.maxCoeff() > limits.max_std_m) {
      reason = "standard deviation " + fmt1(t.shape.std_m.maxCoeff()) + " m > " +
               fmt1(limits.max_std_m) + " m";
    } else if (limits.max_aspect > 0 && horiz_long / horiz_short > limits.max_aspect) {
      reason = "aspect " + fmt1(horiz_long / horiz_short) + " > " + fmt1(limits.max_aspect);
    } else if (limits.min_density_per_m3 > 0) {
      const double volume = std::max(e.x() * e.y() * e.z(), 1e-3);
      const double density = static_cast<double>(t.num_points) / volume;
      if (density < limits.min_density_per_m3) {
        reason = "density " + fmt1(density) + " points/m3 < " + fmt1(limits.min_density_per_m3);
      }
    }
    if (!reason.empty()) out.push_back({i, std::move(reason)});
  }
  return out;
}

RefineResult refine(std::size_t num_points, const ProposeObjects& propose,
                    const RefineConfig& config) {
  SNOW_CHECK(static_cast<bool>(propose), "refine needs a proposal function");
  SNOW_CHECK(config.max_iterations >= 0 && config.max_hops >= 0,
             "refine: max_iterations and max_hops must be >= 0");
  RefineResult result;
  std::vector<bool> assigned(num_points, false);
  std::vector<int> hops(num_points, 0);

  // Accepts the plausible tokens of one proposal round; releases the others (their points go
  // back to U^t with one more hop).
  const auto admit = [&](std::vector<StepToken> proposals, const std::vector<bool>& allowed) {
    // Keep only the indices this round was allowed to use and that nobody claimed yet.
    std::vector<bool> claimed_now(num_points, false);
    for (auto& t : proposals) {
      std::vector<std::uint32_t> kept;
      kept.reserve(t.point_indices.size());
      for (const std::uint32_t i : t.point_indices) {
        if (i < num_points && allowed[i] && !claimed_now[i]) {
          kept.push_back(i);
          claimed_now[i] = true;
        }
      }
      t.point_indices = std::move(kept);
    }
    std::erase_if(proposals, [](const StepToken& t) { return t.point_indices.empty(); });
    const auto releases = check_plausibility(proposals, config.limits);
    std::vector<bool> released(proposals.size(), false);
    for (const auto& r : releases) {
      released[r.index] = true;
      result.released.push_back(r.reason);
      for (const std::uint32_t i : proposals[r.index].point_indices) ++hops[i];
    }
    for (std::size_t k = 0; k < proposals.size(); ++k) {
      if (released[k]) continue;
      for (const std::uint32_t i : proposals[k].point_indices) assigned[i] = true;
      result.objects.push_back(std::move(proposals[k]));
    }
  };
  const auto residual = [&] {
    std::vector<std::uint32_t> u;
    std::vector<bool> allowed(num_points, false);
    for (std::size_t i = 0; i < num_points; ++i) {
      if (!assigned[i] && hops[i] <= config.max_hops) {
        u.push_back(static_cast<std::uint32_t>(i));
        allowed[i] = true;
      }
    }
    return std::pair{u, allowed};
  };

  {
    auto [all, allowed] = residual();
    admit(propose(all), allowed);
  }
  for (int round = 0; round < config.max_iterations; ++round) {
    auto [u, allowed] = residual();
    if (u.empty()) break;
    std::vector<StepToken> proposals = propose(u);
    ++result.rounds;
    if (proposals.empty()) break;  // U^t yields no new clusters
    admit(std::move(proposals), allowed);
  }
  for (std::size_t i = 0; i < num_points; ++i) {
    if (!assigned[i]) result.unassigned.push_back(static_cast<std::uint32_t>(i));
  }
  return result;
}

std::vector<std::uint32_t> instance_labels(std::size_t num_points, std::span<const ObjectId> ids,
                                           std::span<const StepToken> tokens) {
  SNOW_CHECK(ids.size() == tokens.size(), "instance_labels: one id per token");
  std::vector<std::uint32_t> labels(num_points, 0U);
  for (std::size_t k = 0; k < tokens.size(); ++k) {
    SNOW_CHECK(ids[k] < 65536U, "instance_labels: object id does not fit in 16 bits");
    for (const std::uint32_t i : tokens[k].point_indices) {
      SNOW_CHECK(i < num_points, "instance_labels: point index outside the cloud");
      labels[i] = ids[k] << 16U;
    }
  }
  return labels;
}

}  // namespace snow
