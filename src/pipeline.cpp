// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <deque>
#include <map>
#include <numeric>
#include <optional>
#include <unordered_map>
#include <utility>

#include "detail/object_cap.hpp"
#include "detail/zeroed_mask.hpp"
#include "snow/error.hpp"
#include "snow/log.hpp"

#ifndef SNOW_VERSION
#define SNOW_VERSION "0.0.0"
#endif

namespace snow {
namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

/// Per-frame context shared by the proposal rounds of the refinement loop.
struct FrameContext {
  const Frame* frame = nullptr;
  Eigen::Isometry3d T_world_lidar = Eigen::Isometry3d::Identity();
  std::vector<PinholeCamera> cameras;  // cameras with an image in this frame
  std::vector<cv::Mat3b> images;       // their images
  /// Per point of the frame's cloud: 1 when it lies in the image of some camera above (filled
  /// when U^0 is the visible points or for lidar_only).
  std::vector<std::uint8_t> in_some_image;
  /// Clusters no camera sees become objects without views (effective lidar_only_objects).
  bool lidar_only = false;
  /// Masks of every proposed object keyed by the smallest index of its points (keep_masks only);
  /// a later proposal with the same key replaces an earlier (released) one.
  std::map<std::uint32_t, std::vector<FrameMask>> kept_masks;
  FrameResult* result = nullptr;
  int round = 0;  // proposal round: 0 = all candidates, then the re-clustering rounds
  /// Every plausible object proposed so far (a candidate owner of later fragments), with the
  /// observation its token was encoded from.
  struct Proposed {
    StepToken token;
    ObjectObservation observation;
  };
  std::vector<Proposed> proposed;
  /// Fragments found in re-clustering rounds: index into `proposed` -> their observations.
  std::map<std::size_t, std::vector<ObjectObservation>> absorbed;
};

/// Cell of the hash grid used to find an owner within `cell_m` of a point.
std::int64_t grid_key(const Eigen::Vector3f& p, double cell_m, int dx = 0, int dy = 0, int dz = 0) {
  constexpr std::int64_t kSpan = 1 << 20;  // cells per axis: ±2^19 cells cover any LiDAR range
  // Cells beyond that are clamped into the border cells: they only add candidates, whose real
  // distance is still checked.
  const auto q = [cell_m](float v, int d) {
    const double c = std::clamp(std::floor(static_cast<double>(v) / cell_m), -static_cast<double>(kSpan / 2 - 2),
                                static_cast<double>(kSpan / 2 - 2));
    return static_cast<std::int64_t>(c) + d;
  };
  return ((q(p.x(), dx) + kSpan / 2) * kSpan + (q(p.y(), dy) + kSpan / 2)) * kSpan + (q(p.z(), dz) + kSpan / 2);
}

/// Index into `proposed` of the object that `points` are a missed part of: the plausible earlier
/// object that has a point within `distance_m` of at least `min_fraction` of them, or nullopt.
std::optional<std::size_t> fragment_owner(const PointCloud& cloud, std::span<const std::uint32_t> points,
                                          const std::vector<std::pair<std::uint32_t, std::size_t>>& owned,
                                          const std::unordered_map<std::int64_t, std::vector<std::size_t>>& grid,
                                          double distance_m, double min_fraction) {
  std::map<std::size_t, std::size_t> adjacent;  // owner -> points of the fragment next to it
  const float d2 = static_cast<float>(distance_m * distance_m);
  for (const std::uint32_t i : points) {
    const Eigen::Vector3f& p = cloud.xyz[i];
    std::optional<std::size_t> nearest_owner;
    float best = d2;
    for (int dx = -1; dx <= 1; ++dx) {
      for (int dy = -1; dy <= 1; ++dy) {
        for (int dz = -1; dz <= 1; ++dz) {
          const auto it = grid.find(grid_key(p, distance_m, dx, dy, dz));
          if (it == grid.end()) continue;
          for (const std::size_t k : it->second) {
            const float e = (cloud.xyz[owned[k].first] - p).squaredNorm();
            // Ties go to the lower owner index, so the result does not depend on hash order.
            if (e < best || (e == best && nearest_owner && owned[k].second < *nearest_owner)) {
              best = e;
              nearest_owner = owned[k].second;
            }
          }
        }
      }
    }
    if (nearest_owner) ++adjacent[*nearest_owner];
  }
  std::optional<std::size_t> owner;
  std::size_t most = 0;
  for (const auto& [k, n] : adjacent) {
    if (n > most) {
      most = n;
      owner = k;
    }
  }
  if (!owner || static_cast<double>(most) < min_fraction * static_cast<double>(points.size())) return std::nullopt;
  return owner;
}

/// The observation of `object` with `fragments` joined in: points united, masks of the same
/// camera united, other views added.
ObjectObservation join_observations(const ObjectObservation& object, const std::vector<ObjectObservation>& fragments) {
  ObjectObservation joined;
  joined.point_indices = object.point_indices;
  for (const ObjectView& v : object.views) {
    ObjectView copy = v;
    copy.mask = detail::copy_mask(v.mask, v.bounds_px);
    joined.views.push_back(std::move(copy));
  }
  for (const ObjectObservation& f : fragments) {
    joined.point_indices.insert(joined.point_indices.end(), f.point_indices.begin(), f.point_indices.end());
    for (const ObjectView& v : f.views) {
      const auto it = std::find_if(joined.views.begin(), joined.views.end(),
                                   [&](const ObjectView& w) { return w.camera == v.camera; });
      if (it == joined.views.end()) {
        ObjectView copy = v;
        copy.mask = detail::copy_mask(v.mask, v.bounds_px);
        joined.views.push_back(std::move(copy));
      } else if (it->mask.size() == v.mask.size()) {
        // Only v's bounds hold pixels to add. The union's bounds are unknown (empty) when either is.
        const cv::Rect add = v.bounds_px.empty() ? cv::Rect(cv::Point(0, 0), v.mask.size())
                                                 : v.bounds_px & cv::Rect(cv::Point(0, 0), v.mask.size());
        cv::Mat1b target = it->mask(add);
        cv::bitwise_or(target, v.mask(add), target);
        it->bounds_px = it->bounds_px.empty() || v.bounds_px.empty() ? cv::Rect() : (it->bounds_px | v.bounds_px);
      }
    }
  }
  std::sort(joined.point_indices.begin(), joined.point_indices.end());
  joined.point_indices.erase(std::unique(joined.point_indices.begin(), joined.point_indices.end()),
                             joined.point_indices.end());
  return joined;
}

}  // namespace

struct Pipeline::Impl {
  SequenceInfo info;
  PipelineConfig config;
  std::unique_ptr<Segmenter> segmenter;
  std::optional<LidarOdometry> odometry;
  std::optional<LidarSlam> slam;
  Tracker tracker;
  std::vector<Eigen::Isometry3d> poses;
  std::vector<std::size_t> frame_indices;  // `Frame::index` of each entry of `poses`
  Eigen::Isometry3d T_lidar_vehicle = Eigen::Isometry3d::Identity();
  /// The points (LiDAR frame, in `StepToken::point_indices` order) of every object of the frames
  /// in the tracker's window, so a revision of their poses can re-place them: pose_source slam
  /// (loop closures), and odometry until its start-up refinement has run.
  struct WindowFrame {
    std::size_t frame_index = 0;
    std::map<ObjectId, std::vector<Eigen::Vector3f>> points_lidar;
  };
  std::deque<WindowFrame> window_points;
  /// With a prior map, until a frame is localised: the first localisation revises the poses of
  /// the lost frames before it (LidarOdometry::register_frame, revised_poses).
  bool awaiting_localisation = false;

  Impl(SequenceInfo i, PipelineConfig c, std::unique_ptr<Segmenter> s)
      : info(std::move(i)), config(std::move(c)), segmenter(std::move(s)), tracker(config.tracker) {
    if (!segmenter) segmenter = make_segmenter(config.segmenter);
    if (config.pose_source == PoseSource::kOdometry) odometry.emplace(config.odometry);
    if (config.pose_source == PoseSource::kSlam) {
      SlamConfig slam_config = config.slam;
      slam_config.odometry = config.odometry;
      slam.emplace(std::move(slam_config));
    }
    T_lidar_vehicle = info.T_vehicle_lidar.inverse();
  }

  Eigen::Isometry3d locate(const Frame& frame, FrameResult& r) {
    if (config.pose_source == PoseSource::kGroundTruth) {
      if (!frame.T_world_lidar_gt) {
        throw Error("pose_source is ground_truth but frame " + std::to_string(frame.index) +
                    " of " + info.name + " has no ground-truth pose");
      }
      return *frame.T_world_lidar_gt;
    }
    if (slam) {
      // Best estimate now; a closure revises the earlier frames' poses (the current one is
      // appended by process()).
      SlamFrameResult s = slam->register_frame(frame);
      r.odometry = s.odometry;
      if (s.poses_revised) {
        std::vector<Eigen::Isometry3d> revised = slam->poses();
        revised.pop_back();
        revise_poses(std::move(revised));
      }
      return s.T_world_lidar;
    }
    r.odometry = odometry->register_frame(frame);
    if (r.odometry.localisation == LocalisationState::kLocalised) awaiting_localisation = false;
    if (r.odometry.revised_poses > 0) {
      // The start-up refinement (or, with a prior map, the first localisation) revised the
      // earlier frames (and returned this one revised): its `poses()` hold one entry per
      // registration, i.e. per frame processed here, as `poses` does (whichever frame a
      // `--frames` range starts at).
      const std::vector<Eigen::Isometry3d>& revised = odometry->poses();
      SNOW_CHECK(revised.size() == poses.size() + 1, "pipeline: odometry poses of other frames");
      revise_poses(std::vector<Eigen::Isometry3d>(revised.begin(), revised.end() - 1));
      window_points.clear();  // the odometry revises only once (refinement or first localisation)
    }
    return r.odometry.T_world_lidar;
  }

  /// Whether a later revision of this frame's pose can re-place its objects: a SLAM closure at
  /// any time, the odometry's start-up refinement until it has run (frames 0..N-1 of N =
  /// startup_refine_frames; `poses` already holds the current frame).
  bool keep_window_points() const {
    if (slam) return true;
    if (odometry && odometry->has_prior_map()) return awaiting_localisation;
    return odometry && poses.size() <= config.odometry.startup_refine_frames;
  }

  /// Position of a processed frame in `poses`.
  std::size_t pose_position(std::size_t frame_index) const {
    const auto it = std::lower_bound(frame_indices.begin(), frame_indices.end(), frame_index);
    SNOW_CHECK(it != frame_indices.end() && *it == frame_index, "pipeline: frame was not processed");
    return static_cast<std::size_t>(it - frame_indices.begin());
  }

  /// Replaces the poses of the processed frames with `revised` (a SLAM closure, `finish`, or the
  /// odometry's start-up refinement) and re-expresses the 4DSG window and the tracker's state in
  /// the revised world frame: each window observation is re-placed from its points with the same
  /// function that placed it.
  void revise_poses(std::vector<Eigen::Isometry3d> revised) {
    SNOW_CHECK(revised.size() == poses.size(), "pipeline: revised poses of other frames");
    const std::vector<Eigen::Isometry3d> old = std::exchange(poses, std::move(revised));
    PoseRevision revision;
    revision.T_new_old = [&](std::size_t f) {
      const std::size_t k = pose_position(f);
      return Eigen::Isometry3d(poses[k] * old[k].inverse());
    };
    revision.T_world_ego = [&](std::size_t f) {
      return Eigen::Isometry3d(poses[pose_position(f)] * T_lidar_vehicle);
    };
    revision.reencode = [&](ObjectId id, StepToken& token) {
      const auto frame = std::find_if(window_points.begin(), window_points.end(),
                                      [&](const WindowFrame& w) { return w.frame_index == token.frame_index; });
      SNOW_CHECK(frame != window_points.end(), "pipeline: no points kept for a window frame");
      const auto points = frame->points_lidar.find(id);
      SNOW_CHECK(points != frame->points_lidar.end(), "pipeline: no points kept for a window object");
      token.shape = shape_token(points->second, poses[pose_position(token.frame_index)]);
      token.centroid_world_m = token.shape.mean_m;
    };
    tracker.revise_poses(revision);
  }

  std::vector<StepToken> propose(FrameContext& ctx, const std::vector<std::uint32_t>& candidates);
  FrameResult process(const Frame& frame);
};

// SNOW stages 1-4 on the point set U (`candidates`, ascending indices into the frame's cloud):
// cluster, prompt every camera that sees a cluster, segment, assign points to masks, match views
// across cameras, encode one STEP token per object. With `ctx.lidar_only`, a cluster that no
// camera sees is an object of its own, without views.
std::vector<StepToken> Pipeline::Impl::propose(FrameContext& ctx,
                                               const std::vector<std::uint32_t>& candidates) {
  const Frame& frame = *ctx.frame;
  FrameResult& r = *ctx.result;
  std::vector<StepToken> tokens;
  if (candidates.empty()) return tokens;

  // Stage 1: HDBSCAN* proposals on U^t (indices below are into the U^t cloud).
  auto t = Clock::now();
  const std::vector<std::size_t> subset(candidates.begin(), candidates.end());
  const PointCloud u_cloud = frame.cloud.select(subset);
  const LidarClusterResult clusters = cluster_lidar(u_cloud, config.cluster);
  r.num_clusters += clusters.num_clusters;
  // Objects-per-frame cap: a crowded frame segments only its largest proposals.
  std::vector<std::size_t> cluster_sizes(clusters.clusters.size());
  for (std::size_t c = 0; c < clusters.clusters.size(); ++c) cluster_sizes[c] = clusters.clusters[c].size();
  const std::vector<std::size_t> segmented =
      detail::keep_largest(cluster_sizes, config.max_objects_per_frame);
  if (segmented.size() < cluster_sizes.size()) {
    const std::size_t dropped = cluster_sizes.size() - segmented.size();
    r.num_capped_proposals += dropped;
  }
  std::vector<std::vector<std::uint32_t>> cluster_points(segmented.size());
  for (std::size_t k = 0; k < segmented.size(); ++k) {
    const auto& members = clusters.clusters[segmented[k]];
    cluster_points[k].assign(members.begin(), members.end());
  }
  r.times.cluster_s += seconds_since(t);

  // Stages 2-3: projection of U^t into every camera, m prompt points per visible cluster,
  // segmentation, occlusion-aware point–mask association, Hungarian cross-view matching.
  t = Clock::now();
  FrameSegmentation seg = segment_frame(u_cloud, ctx.cameras, ctx.images, cluster_points,
                                        *segmenter, config.segmentation);
  r.times.segment_s += seconds_since(t);
  for (const auto& p : seg.prompts) r.num_prompts += p.prompts.size();

  // Stage 4: STEP tokens, one per object, points mapped back to the frame's cloud. In the
  // re-clustering rounds, an object that lies against one proposed earlier is that object's missed
  // part (points its masks did not cover): it is absorbed instead of becoming a new object.
  t = Clock::now();
  const bool absorb = ctx.round > 0 && config.refine.absorb_distance_m > 0 && !ctx.proposed.empty();
  std::vector<std::pair<std::uint32_t, std::size_t>> owned;  // (point, index into ctx.proposed)
  std::unordered_map<std::int64_t, std::vector<std::size_t>> grid;
  if (absorb) {
    for (std::size_t k = 0; k < ctx.proposed.size(); ++k) {
      for (const std::uint32_t i : ctx.proposed[k].token.point_indices) owned.emplace_back(i, k);
    }
    for (std::size_t k = 0; k < owned.size(); ++k) {
      grid[grid_key(frame.cloud.xyz[owned[k].first], config.refine.absorb_distance_m)].push_back(k);
    }
  }
  std::vector<ObjectObservation> observations;
  for (const SegmentedObject& object : seg.association.objects) {
    ObjectObservation obs;
    obs.point_indices.reserve(object.point_indices.size());
    for (std::uint32_t j : object.point_indices) obs.point_indices.push_back(candidates[j]);
    for (const MaskRef& ref : object.views) {
      ViewMask& vm = seg.masks[ref.camera_index][ref.mask_index];
      if (vm.score < config.min_mask_score) continue;
      ObjectView ov;
      ov.camera = ctx.cameras[ref.camera_index].name;
      ov.mask = vm.mask;
      ov.bounds_px = vm.bounds_px;
      ov.bgr = ctx.images[ref.camera_index];
      ov.score = vm.score;
      ov.embedding = vm.embedding;
      obs.views.push_back(std::move(ov));
    }
    if (!obs.views.empty()) observations.push_back(std::move(obs));  // a camera mask confirms it
  }
  // LiDAR-only objects: whole clusters none of whose points lies in any camera image (the H_hop
  // check in `refine` applies to them as to every token).
  if (ctx.lidar_only) {
    for (const auto& members : cluster_points) {
      ObjectObservation obs;
      obs.point_indices.reserve(members.size());
      for (std::uint32_t j : members) obs.point_indices.push_back(candidates[j]);
      const bool seen = std::any_of(obs.point_indices.begin(), obs.point_indices.end(),
                                    [&](std::uint32_t i) { return ctx.in_some_image[i] != 0; });
      if (!seen) observations.push_back(std::move(obs));
    }
  }
  for (ObjectObservation& obs : observations) {
    if (obs.point_indices.size() < config.min_object_points) continue;
    if (absorb) {
      const auto owner = fragment_owner(frame.cloud, obs.point_indices, owned, grid,
                                        config.refine.absorb_distance_m, config.refine.absorb_min_fraction);
      if (owner) {
        ctx.absorbed[*owner].push_back(std::move(obs));
        continue;
      }
    }
    tokens.push_back(encode_step(frame.index, frame.stamp_s, frame.cloud, ctx.T_world_lidar, obs,
                                 config.step));
    if (config.keep_masks) {
      auto& kept = ctx.kept_masks[tokens.back().point_indices.front()];
      kept.clear();
      for (const auto& ov : obs.views) kept.push_back({ov.camera, 0, ov.mask, ov.bounds_px});
    }
    if (config.refine.absorb_distance_m > 0 &&
        check_plausibility(std::span<const StepToken>(&tokens.back(), 1), config.refine.limits).empty()) {
      ctx.proposed.push_back({tokens.back(), std::move(obs)});
    }
  }
  ++ctx.round;
  r.times.step_s += seconds_since(t);
  return tokens;
}

namespace {

// Joins the absorbed fragments into their objects (re-encoded from the joined observation) and
// returns how many points they added. An object the join would make implausible stays as it was.
std::size_t absorb_fragments(FrameContext& ctx, const PipelineConfig& config, std::vector<StepToken>& objects) {
  std::size_t added = 0;
  for (auto& [owner, fragments] : ctx.absorbed) {
    const FrameContext::Proposed& p = ctx.proposed[owner];
    const auto it = std::find_if(objects.begin(), objects.end(), [&](const StepToken& t) {
      return t.point_indices == p.token.point_indices;
    });
    if (it == objects.end()) continue;  // not accepted as proposed (trimmed or released)
    const ObjectObservation joined = join_observations(p.observation, fragments);
    const Frame& frame = *ctx.frame;
    StepToken merged = encode_step(frame.index, frame.stamp_s, frame.cloud, ctx.T_world_lidar, joined, config.step);
    if (!check_plausibility(std::span<const StepToken>(&merged, 1), config.refine.limits).empty()) continue;
    added += merged.point_indices.size() - it->point_indices.size();
    if (config.keep_masks) {
      ctx.kept_masks.erase(it->point_indices.front());
      auto& kept = ctx.kept_masks[merged.point_indices.front()];
      kept.clear();
      for (const auto& ov : joined.views) kept.push_back({ov.camera, 0, ov.mask, ov.bounds_px});
    }
    *it = std::move(merged);
  }
  return added;
}

}  // namespace

FrameResult Pipeline::Impl::process(const Frame& frame) {
  const auto start = Clock::now();
  FrameResult r;
  r.frame_index = frame.index;
  r.stamp_s = frame.stamp_s;
  r.num_points = frame.cloud.size();

  auto t = Clock::now();
  r.T_world_lidar = locate(frame, r);                                      // ego pose (KISS-ICP)
  poses.push_back(r.T_world_lidar);
  frame_indices.push_back(frame.index);
  r.times.odometry_s = seconds_since(t);

  t = Clock::now();
  FrameContext ctx;
  ctx.frame = &frame;
  ctx.T_world_lidar = r.T_world_lidar;
  ctx.result = &r;
  for (std::size_t c : cameras_with_images(info, frame)) {
    ctx.cameras.push_back(info.cameras[c]);
    ctx.images.push_back(frame.find_image(info.cameras[c].name)->bgr);
  }
  // U^0: points that some camera sees (the others can never be assigned through a mask), or all
  // points when clusters no camera sees become objects of their own (lidar_only_objects).
  ctx.lidar_only = config.lidar_only_objects == LidarOnlyObjects::kOn ||
                   (config.lidar_only_objects == LidarOnlyObjects::kAuto && ctx.cameras.empty());
  const bool visible_only = config.cluster_visible_points_only && !ctx.lidar_only;
  if (visible_only || ctx.lidar_only) {  // who sees what: for U^0 or to tell unseen clusters
    ctx.in_some_image.assign(frame.cloud.size(), 0);
    for (const auto& camera : ctx.cameras) {
      const CameraProjection proj = project_cloud(frame.cloud, camera, config.segmentation.projection);
      for (std::size_t i : proj.visible) ctx.in_some_image[i] = 1;
    }
  }
  std::vector<std::uint32_t> candidates;
  if (visible_only) {
    for (std::size_t i = 0; i < ctx.in_some_image.size(); ++i) {
      if (ctx.in_some_image[i]) candidates.push_back(static_cast<std::uint32_t>(i));
    }
  } else {
    candidates.resize(frame.cloud.size());
    std::iota(candidates.begin(), candidates.end(), 0U);
  }
  r.num_candidate_points = candidates.size();
  r.lidar_only_objects = ctx.lidar_only;
  r.times.projection_s = seconds_since(t);

  // Stages 1-4 with N_iter refinement rounds and the H_hop check (SNOW §3.3).
  const ProposeObjects propose_fn = [&](const std::vector<std::uint32_t>& u) {
    std::vector<std::uint32_t> allowed;
    allowed.reserve(u.size());
    std::set_intersection(u.begin(), u.end(), candidates.begin(), candidates.end(),
                          std::back_inserter(allowed));
    return propose(ctx, allowed);
  };
  RefineResult refined = refine(frame.cloud.size(), propose_fn, config.refine);
  t = Clock::now();
  const std::size_t absorbed_points = absorb_fragments(ctx, config, refined.objects);
  r.times.step_s += seconds_since(t);
  r.refine_rounds = refined.rounds;
  r.released = std::move(refined.released);
  r.num_unassigned = refined.unassigned.size() - std::min(absorbed_points, refined.unassigned.size());
  if (refined.objects.size() > config.max_objects_per_frame) {
    std::vector<std::size_t> sizes(refined.objects.size());
    for (std::size_t k = 0; k < sizes.size(); ++k) sizes[k] = refined.objects[k].point_indices.size();
    const std::vector<std::size_t> kept = detail::keep_largest(sizes, config.max_objects_per_frame);
    std::vector<StepToken> objects;
    objects.reserve(kept.size());
    for (std::size_t k : kept) objects.push_back(std::move(refined.objects[k]));
    r.num_capped_objects = sizes.size() - kept.size();
    for (std::size_t k = 0, j = 0; k < sizes.size(); ++k) {  // the dropped objects' points
      if (j < kept.size() && kept[j] == k) {
        ++j;
      } else {
        r.num_unassigned += sizes[k];
      }
    }
    refined.objects = std::move(objects);
  }
  if (r.num_capped_proposals + r.num_capped_objects > 0 && log_enabled()) {
    // One line per crowded frame, at debug level: the caller reports the totals (snow_run warns).
    log(LogLevel::kDebug, "frame " + std::to_string(frame.index) + ": over max_objects_per_frame = " +
                              std::to_string(config.max_objects_per_frame) + ": " +
                              std::to_string(r.num_capped_proposals) + " cluster proposals not segmented, " +
                              std::to_string(r.num_capped_objects) + " objects dropped (smallest first)");
  }

  t = Clock::now();                                                        // graph + association
  const Eigen::Isometry3d T_world_ego = r.T_world_lidar * T_lidar_vehicle;
  std::vector<StepToken> tokens = refined.objects;
  r.tracking = tracker.update(frame.index, frame.stamp_s, T_world_ego, std::move(tokens));
  r.instance_labels = instance_labels(frame.cloud.size(), r.tracking.ids, refined.objects);
  r.num_objects_without_views = static_cast<std::size_t>(std::count_if(
      refined.objects.begin(), refined.objects.end(), [](const StepToken& o) { return o.views.empty(); }));
  r.object_ids = r.tracking.ids;
  std::sort(r.object_ids.begin(), r.object_ids.end());
  if (keep_window_points()) {  // the window's object points, to re-place them after a revision
    WindowFrame w;
    w.frame_index = frame.index;
    for (std::size_t k = 0; k < refined.objects.size(); ++k) {
      auto& points = w.points_lidar[r.tracking.ids[k]];
      points.reserve(refined.objects[k].point_indices.size());
      for (const std::uint32_t i : refined.objects[k].point_indices) points.push_back(frame.cloud.xyz[i]);
    }
    window_points.push_back(std::move(w));
    while (window_points.size() > config.tracker.window_size) window_points.pop_front();
  }
  r.times.track_s = seconds_since(t);

  if (config.keep_masks) {
    for (std::size_t k = 0; k < refined.objects.size(); ++k) {
      if (refined.objects[k].point_indices.empty()) continue;
      const auto it = ctx.kept_masks.find(refined.objects[k].point_indices.front());
      if (it == ctx.kept_masks.end()) continue;
      for (auto& m : it->second) r.masks.push_back({m.camera, r.tracking.ids[k], m.mask, m.bounds_px});
    }
  }
  r.times.total_s = seconds_since(start);
  return r;
}

Pipeline::Pipeline(SequenceInfo info, PipelineConfig config, std::unique_ptr<Segmenter> segmenter) {
  validate(config);
  impl_ = std::make_unique<Impl>(std::move(info), std::move(config), std::move(segmenter));
}
Pipeline::~Pipeline() = default;
Pipeline::Pipeline(Pipeline&&) noexcept = default;
Pipeline& Pipeline::operator=(Pipeline&&) noexcept = default;

void Pipeline::set_prior_map(const std::vector<Eigen::Vector3d>& points_map, const Eigen::Isometry3d& T_map_lidar0) {
  if (!impl_->odometry) {
    throw ConfigError("a prior map needs pose_source odometry (it is " +
                      std::string(impl_->config.pose_source == PoseSource::kSlam ? "slam" : "ground_truth") + ")");
  }
  SNOW_CHECK(impl_->poses.empty(), "Pipeline::set_prior_map: call before the first frame");
  impl_->odometry->set_prior_map(points_map, T_map_lidar0);
  impl_->awaiting_localisation = true;
}

FrameResult Pipeline::process(const Frame& frame) { return impl_->process(frame); }

FourDsg Pipeline::scene_graph() const {
  FourDsgSource source;
  source.sequence = impl_->info.name;
  source.dataloader = impl_->info.dataloader;
  // With a prior map the world frame is the map's, not frame 0's LiDAR frame: say so.
  const bool in_prior_map = impl_->odometry && impl_->odometry->has_prior_map();
  source.poses = impl_->config.pose_source == PoseSource::kGroundTruth ? "ground_truth"
                 : impl_->config.pose_source == PoseSource::kSlam      ? "slam"
                 : in_prior_map                                        ? "prior_map"
                                                                       : "odometry";
  source.segmenter = std::string(impl_->segmenter->name());
  for (const auto& c : impl_->info.cameras) source.cameras.push_back(c.name);
  source.libsnow_version = version();
  return impl_->tracker.window(source, impl_->config.step, impl_->info.frame_period_s);
}

const std::vector<Eigen::Isometry3d>& Pipeline::poses() const { return impl_->poses; }
bool Pipeline::finish() {
  if (!impl_->slam || !impl_->slam->finish()) return false;
  impl_->revise_poses(impl_->slam->poses());
  return true;
}
const PipelineConfig& Pipeline::config() const { return impl_->config; }
const SequenceInfo& Pipeline::info() const { return impl_->info; }

void validate(const PipelineConfig& config) {
  {
    SlamConfig slam = config.slam;
    slam.odometry = config.odometry;
    validate(slam);
  }
  validate(config.cluster);
  validate(config.step);
  validate(config.tracker);
  // Checked here too (not only when the backend is made), so --print-config rejects them.
  validate(config.segmenter.default_backend, "segmenter.default");
  if (config.segmentation.prompts.num_points < 1) {
    throw ConfigError("segmentation.prompts.num_points must be >= 1, got " +
                      std::to_string(config.segmentation.prompts.num_points));
  }
  if (config.min_mask_score < 0.F || config.min_mask_score > 1.F) {
    throw ConfigError("min_mask_score must be in [0, 1], got " + std::to_string(config.min_mask_score));
  }
  if (config.max_objects_per_frame < 1 || config.max_objects_per_frame > 65535) {
    throw ConfigError("max_objects_per_frame must be in [1, 65535] (object ids are 16-bit), got " +
                      std::to_string(config.max_objects_per_frame));
  }
  if (!(config.refine.absorb_distance_m >= 0 && config.refine.absorb_distance_m <= 10)) {
    throw ConfigError("refine.absorb_distance_m must be in [0, 10] m, got " +
                      std::to_string(config.refine.absorb_distance_m));
  }
  if (!(config.refine.absorb_min_fraction > 0 && config.refine.absorb_min_fraction <= 1)) {
    throw ConfigError("refine.absorb_min_fraction must be in (0, 1], got " +
                      std::to_string(config.refine.absorb_min_fraction));
  }
  if (config.refine.max_iterations < 0) {
    throw ConfigError("refine.max_iterations must be >= 0, got " +
                      std::to_string(config.refine.max_iterations));
  }
}

std::string version() { return SNOW_VERSION; }

}  // namespace snow
