// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/odometry.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <optional>

#include "detail/bev_correlation.hpp"
#include "detail/icp_internal.hpp"
#include "detail/odometry_parallel.hpp"
#include "detail/voxel_internal.hpp"
#include "snow/error.hpp"
#include "snow/log.hpp"

namespace snow {

namespace detail {
struct OdometryArena {
  explicit OdometryArena(int threads) : runner(threads) {}
  ChunkRunner runner;
  /// The prior map's structure grid for global relocalisation, built at the first attempt.
  BevMap prior_bev;
  bool prior_bev_built = false;
};
}  // namespace detail

namespace {

using Clock = std::chrono::steady_clock;
double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

const OdometryConfig& checked(const OdometryConfig& c) {
  validate(c);
  return c;
}

VoxelMapConfig map_config(const OdometryConfig& c) {
  VoxelMapConfig m;
  m.voxel_size_m = c.voxel_size_m;
  m.max_points_per_voxel = c.max_points_per_voxel;
  return m;
}

// The ICP settings of one registration with the adaptive threshold's sigma.
IcpConfig icp_config(const OdometryConfig& c, double sigma_m) {
  IcpConfig icp;
  icp.max_correspondence_distance_m = 3.0 * sigma_m;
  icp.kernel_scale_m = sigma_m;
  icp.max_num_iterations = c.max_num_iterations;
  icp.convergence_criterion = c.convergence_criterion;
  icp.max_search_rings = c.max_search_rings;
  icp.residual = c.residual;
  icp.degeneracy_threshold = c.degeneracy_threshold;
  icp.degeneracy_soft_threshold = c.degeneracy_soft_threshold;
  icp.damp_oscillation = c.damp_oscillation;
  return icp;
}

// KISS-ICP §III-C: the model error a pose correction would cause at max range.
double model_error_m(const Eigen::Isometry3d& correction, double max_range_m) {
  const double theta = Eigen::AngleAxisd(correction.rotation()).angle();
  return correction.translation().norm() + 2.0 * max_range_m * std::sin(0.5 * theta);
}

// ICP with the plane normals of the voxels it will match refreshed first (they are estimated
// lazily, for the voxels in use only). When the solution moved far from the guess, the matched
// voxels changed, so their normals are refreshed and the ICP continues from there.
IcpResult register_against(VoxelHashMap& map, const std::vector<Eigen::Vector3d>& source,
                           const Eigen::Isometry3d& guess, const IcpConfig& icp,
                           detail::ChunkRunner& runner,
                           const Eigen::Isometry3d* anchor = nullptr) {
  const bool planes = icp.residual == IcpResidual::kPlaneAware;
  const auto refresh = [&](const Eigen::Isometry3d& T) {
    std::vector<Eigen::Vector3d> queries(source.size());
    for (std::size_t i = 0; i < source.size(); ++i) queries[i] = T * source[i];
    map.refresh_normals_near(queries, icp.max_correspondence_distance_m, icp.max_search_rings, &runner);
  };
  if (planes) refresh(guess);
  IcpResult r = detail::align_points_to_map(source, map, guess, icp, runner, anchor);
  if (!planes || r.iterations == 0) return r;
  const Eigen::Isometry3d moved = guess.inverse() * r.T_map_source;
  const double angle_rad = Eigen::AngleAxisd(moved.rotation()).angle();
  if (moved.translation().norm() < 0.1 * map.config().voxel_size_m && angle_rad < 0.005) return r;
  refresh(r.T_map_source);
  // The soft band keeps pulling towards the first pass's start (anchor), not its result.
  IcpResult again = detail::align_points_to_map(source, map, r.T_map_source, icp, runner,
                                                anchor != nullptr ? anchor : &guess);
  again.iterations += r.iterations;
  again.damped_iterations += r.damped_iterations;
  return again;
}

// Map coverage of a sweep (docs/odometry.md, "Failure detection and fallback"): the fraction of
// `source` points that, placed with `T_map_source`, have a map point within `distance_m`, and the
// RMS distance of those. Serial, so the same for every thread count.
struct Coverage {
  double fraction = 0;
  double rms_m = 0;
  double plane_rms_m = 0;  // point-to-plane, over the covered points whose map voxel is planar
  std::size_t covered = 0;
  std::size_t plane_points = 0;
};
Coverage coverage_of(const VoxelHashMap& map, const std::vector<Eigen::Vector3d>& source,
                     const Eigen::Isometry3d& T_map_source, double distance_m) {
  Coverage c;
  if (source.empty() || map.empty()) return c;
  const int rings = std::max(1, static_cast<int>(std::ceil(distance_m / map.config().voxel_size_m)));
  std::size_t covered = 0;
  double sse = 0;
  double plane_sse = 0;
  for (const auto& p : source) {
    const Eigen::Vector3d q = T_map_source * p;
    const auto n = map.nearest(q, distance_m, rings);
    if (!n) continue;
    ++covered;
    sse += n->distance_m * n->distance_m;
    if (n->normal) {
      const double d = n->normal->dot(q - n->point);
      plane_sse += d * d;
      ++c.plane_points;
    }
  }
  c.covered = covered;
  c.fraction = static_cast<double>(covered) / static_cast<double>(source.size());
  c.rms_m = covered > 0 ? std::sqrt(sse / static_cast<double>(covered)) : 0.0;
  c.plane_rms_m = c.plane_points > 0 ? std::sqrt(plane_sse / static_cast<double>(c.plane_points)) : 0.0;
  return c;
}

// ICP iterations of a relocalisation candidate's verification, at most.
constexpr int kRelocaliseMaxIterations = 60;

bool same_place(const Eigen::Isometry3d& a, const Eigen::Isometry3d& b, double m, double deg) {
  const Eigen::Isometry3d d = a.inverse() * b;
  return d.translation().norm() <= m &&
         Eigen::AngleAxisd(d.rotation()).angle() <= deg * 3.14159265358979323846 / 180.0;
}

std::string fixed(double v, int digits) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

}  // namespace

std::string to_string(LocalisationState state) {
  switch (state) {
    case LocalisationState::kOff: return "off";
    case LocalisationState::kLocalised: return "localised";
    case LocalisationState::kOutsideMap: return "outside_map";
    case LocalisationState::kLost: return "lost";
  }
  return "off";
}

OdometryConfig OdometryConfig::kiss_icp() {
  OdometryConfig c;
  c.deskew_time_source = DeskewTimeSource::kPoints;
  c.residual = IcpResidual::kPointToPoint;
  c.max_search_rings = 1;
  c.threshold_seed_frames = 0;
  c.startup_refine_frames = 0;
  c.degeneracy_threshold = 0.0;
  c.degeneracy_soft_threshold = 0.0;
  c.fallback_velocity_frames = 1;
  c.damp_oscillation = false;
  c.vertical_correction_deg = 0.0;
  return c;
}

std::string OdometryFrameResult::brief_report() const {
  char buf[400];
  std::snprintf(buf, sizeof(buf),
                "iters %d%s (damped %d), corr %zu/%zu (planes %zu), min eig %.3g (degenerate %d, "
                "weak %d), "
                "3sigma %.3f m, map %zu pts, %.1f ms (pre %.1f, down %.1f, deskew %.1f, icp %.1f, "
                "map %.1f)",
                icp_iterations, icp_converged ? "" : " (not converged)", icp_damped_iterations,
                num_correspondences, num_source_points, num_plane_residuals, icp_min_eigenvalue,
                icp_degenerate_directions, icp_weak_directions, max_correspondence_distance_m,
                map_points,
                timings.total_ms, timings.preprocess_ms, timings.downsample_ms, timings.deskew_ms,
                timings.icp_ms, timings.map_update_ms);
  std::string line = buf;
  if (localisation != LocalisationState::kOff) {
    std::snprintf(buf, sizeof(buf),
                  ", %s (coverage %.3f, inlier rms %.3f m, plane rms %.3f m, correction %.3f m %.2f deg)",
                  to_string(localisation).c_str(), map_coverage, inlier_rms_m, inlier_plane_rms_m,
                  prior_correction_m, prior_correction_deg);
    line += buf;
  }
  return line;
}

LidarOdometry::LidarOdometry(const OdometryConfig& config)
    : config_(checked(config)), map_(map_config(config)), prior_(map_config(config)) {
  arena_ = std::make_unique<detail::OdometryArena>(config_.num_threads);
}

LidarOdometry::~LidarOdometry() = default;
LidarOdometry::LidarOdometry(LidarOdometry&&) noexcept = default;
LidarOdometry& LidarOdometry::operator=(LidarOdometry&&) noexcept = default;

double LidarOdometry::sigma_m() const {
  // KISS-ICP seeds the running mean with initial_threshold^2 as one sample; libsnow can drop
  // that seed once enough real samples exist (threshold_seed_frames).
  const double seed2 = config_.initial_threshold_m * config_.initial_threshold_m;
  if (config_.threshold_seed_frames > 0 && model_count_ >= config_.threshold_seed_frames) {
    return std::sqrt(model_sse_ / static_cast<double>(model_count_));
  }
  return std::sqrt((seed2 + model_sse_) / static_cast<double>(model_count_ + 1));
}

void LidarOdometry::reset() {
  map_.clear();
  last_points_.clear();
  revised_points_.clear();
  prior_.clear();
  localising_ = false;
  on_live_map_ = false;
  lost_ = false;
  localised_once_ = false;
  search_pose_ = Eigen::Isometry3d::Identity();
  relocalise_wait_ = 0;
  arena_->prior_bev = {};
  arena_->prior_bev_built = false;
  last_state_ = LocalisationState::kLocalised;
  T_map_lidar0_ = Eigen::Isometry3d::Identity();
  startup_.clear();
  poses_.clear();
  stamps_s_.clear();
  last_delta_ = Eigen::Isometry3d::Identity();
  last_dt_s_ = 0;
  last_weak_ = false;
  steps_.clear();
  model_sse_ = 0;
  model_count_ = 0;
}

OdometryFrameResult LidarOdometry::register_frame(
    const Frame& frame, const std::optional<Eigen::Isometry3d>& T_prev_curr_prior) {
  // Log lines name the sequence's frame index (a run may start later, snow_run --frames).
  struct Label {
    std::optional<std::size_t>& index;
    ~Label() { index.reset(); }
  } label{log_frame_index_};
  log_frame_index_ = frame.index;
  return register_frame(frame.cloud, frame.stamp_s, T_prev_curr_prior);
}

OdometryFrameResult LidarOdometry::register_frame(
    const PointCloud& cloud, double stamp_s,
    const std::optional<Eigen::Isometry3d>& T_prev_curr_prior) {
  SNOW_CHECK(cloud.valid(), "LidarOdometry::register_frame: cloud channels differ in size");
  SNOW_CHECK(!T_prev_curr_prior || T_prev_curr_prior->matrix().allFinite(),
             "LidarOdometry::register_frame: the motion prior T_prev_curr is not finite");
  const auto t_start = Clock::now();
  revised_points_.clear();
  OdometryFrameResult out;
  out.stamp_s = stamp_s;
  out.num_input_points = cloud.size();

  // 1-2. Range filter (strict, as KISS-ICP) fused with the first downsampling (0.5 v, first
  // point per voxel): the map input. The KITTI correction and deskewing then run on the kept
  // points only (they move points by centimetres, so which point a voxel keeps hardly matters,
  // and there are ~3x fewer).
  auto t0 = Clock::now();
  const bool have_times = cloud.has_time();
  const auto map_idx = detail::range_filtered_voxel_indices(
      cloud.xyz, 0.5 * config_.voxel_size_m, config_.min_range_m * config_.min_range_m,
      config_.max_range_m * config_.max_range_m);
  std::vector<Eigen::Vector3d> frame_points;
  frame_points.reserve(map_idx.size());
  for (std::size_t i : map_idx) frame_points.push_back(cloud.xyz[i].cast<double>());
  out.timings.downsample_ms = ms_since(t0);
  t0 = Clock::now();
  frame_points = apply_vertical_angle_correction(frame_points, config_.vertical_correction_deg);
  out.timings.preprocess_ms += ms_since(t0);

  // 3. Motion since the previous frame: external prior, else constant velocity (scaled to dt).
  const bool first = poses_.empty();
  double dt_s = first ? config_.sweep_period_s : stamp_s - stamps_s_.back();
  if (!(dt_s > 0)) dt_s = config_.sweep_period_s;
  Eigen::Isometry3d T_prev_curr_pred = Eigen::Isometry3d::Identity();
  if (T_prev_curr_prior) {
    T_prev_curr_pred = *T_prev_curr_prior;
    out.used_motion_prior = true;
  } else if (poses_.size() >= 2 && last_dt_s_ > 0) {
    const std::size_t n_mean = std::min(static_cast<std::size_t>(config_.fallback_velocity_frames),
                                        poses_.size() - 1);
    if (last_weak_ && n_mean > 1) {
      // Fallback after a weakly constrained frame: the steps' twists weighted by how well their
      // weakest direction was constrained (eigenvalue above the threshold) and forgotten by
      // gamma = 1 - 1/N per frame, so degenerate steps (copies of their prediction) add nothing.
      const double gamma = 1.0 - 1.0 / static_cast<double>(config_.fallback_velocity_frames);
      Eigen::Matrix<double, 6, 1> twist = Eigen::Matrix<double, 6, 1>::Zero();
      double weight_sum = 0;
      double decay = 1;
      const std::size_t lookback = std::min<std::size_t>(steps_.size() - 1, 8 * n_mean);
      for (std::size_t j = steps_.size() - 1; j + lookback >= steps_.size(); --j) {
        const double w = decay * steps_[j].weight;
        decay *= gamma;
        if (w <= 0) continue;
        twist += w * steps_[j].twist_per_s;
        weight_sum += w;
      }
      T_prev_curr_pred = weight_sum > 0 ? se3_exp(twist * (dt_s / weight_sum))
                                        : se3_exp(se3_log(last_delta_) * (dt_s / last_dt_s_));
    } else {
      T_prev_curr_pred = se3_exp(se3_log(last_delta_) * (dt_s / last_dt_s_));
    }
  }

  // 4. Deskew under constant velocity within the sweep.
  t0 = Clock::now();
  std::vector<double> frame_times;
  if (config_.deskew) {
    const bool use_points = config_.deskew_time_source != DeskewTimeSource::kAzimuth && have_times;
    if (use_points) {
      frame_times.reserve(map_idx.size());
      for (std::size_t i : map_idx) frame_times.push_back(static_cast<double>(cloud.time_s[i]));
    } else if (config_.deskew_time_source != DeskewTimeSource::kPoints) {
      frame_times = azimuth_point_times(frame_points, config_.sweep_period_s, config_.spin_direction,
                                        config_.azimuth_zero_time_s);
    }
  }
  const bool keep_for_startup = !localising_ && poses_.size() <= config_.startup_refine_frames;
  if (keep_for_startup) startup_.push_back({frame_points, frame_times});
  const bool velocity_known = out.used_motion_prior || poses_.size() >= 2;
  const bool redeskew = config_.redeskew_rounds > 0 && !first && !frame_times.empty();
  std::vector<Eigen::Vector3d> raw_points;
  if (redeskew) raw_points = frame_points;
  if (velocity_known && !frame_times.empty()) {
    const Eigen::Matrix<double, 6, 1> twist = se3_log(T_prev_curr_pred) / dt_s;
    frame_points = deskew_points(frame_points, frame_times, twist, config_.deskew_reference_s);
    out.deskewed = true;
  }
  out.timings.deskew_ms = ms_since(t0);

  // 5. Second downsampling (source_voxel_factor v, 1.5 as KISS-ICP): the ICP source.
  t0 = Clock::now();
  const std::vector<Eigen::Vector3d> source = voxel_downsample(frame_points, config_.source_voxel_factor * config_.voxel_size_m);
  out.timings.downsample_ms += ms_since(t0);
  out.num_map_input_points = frame_points.size();
  out.num_source_points = source.size();

  // 6. Adaptive threshold and ICP from the prediction.
  t0 = Clock::now();
  const double sigma = sigma_m();
  out.sigma_m = sigma;
  out.max_correspondence_distance_m = 3.0 * sigma;
  const Eigen::Isometry3d T_world_last = first ? T_map_lidar0_ : poses_.back();
  const Eigen::Isometry3d guess = T_world_last * T_prev_curr_pred;
  Eigen::Isometry3d T_world_lidar = guess;
  // The pose the motion model continues from (velocity, model error): the registration result,
  // except at a re-entry into the prior map, whose drift correction is not motion.
  Eigen::Isometry3d T_world_motion = guess;
  IcpConfig icp = icp_config(config_, sigma);
  // The soft band pulls towards the prediction, so only where there is one: not from the
  // identity guess of frame 1 (or an initial pose in a prior map) with no motion known yet.
  if (!velocity_known) icp.degeneracy_soft_threshold = 0.0;
  // One registration against `map` from `from`, with the deskew refinement; the re-deskewed
  // points and source replace the frame's when this registration is the one kept.
  struct Registration {
    IcpResult icp;
    std::vector<Eigen::Vector3d> points;  // re-deskewed frame points (redeskew only)
    std::vector<Eigen::Vector3d> source;  // re-deskewed source (redeskew only)
  };
  const auto register_on = [&](VoxelHashMap& map, const Eigen::Isometry3d& from,
                               const IcpConfig& settings) {
    Registration reg;
    reg.icp = register_against(map, source, from, settings, arena_->runner);
    // Deskew refinement: the sweep's own estimated motion replaces the prediction.
    for (int round = 0; redeskew && round < config_.redeskew_rounds; ++round) {
      const Eigen::Matrix<double, 6, 1> twist =
          se3_log(T_world_last.inverse() * reg.icp.T_map_source) / dt_s;
      reg.points = deskew_points(raw_points, frame_times, twist, config_.deskew_reference_s);
      reg.source = voxel_downsample(reg.points, config_.source_voxel_factor * config_.voxel_size_m);
      const int iterations = reg.icp.iterations;
      const int damped = reg.icp.damped_iterations;
      reg.icp = register_against(map, reg.source, reg.icp.T_map_source, settings, arena_->runner,
                                 &from);  // the soft band still pulls towards the prediction
      reg.icp.iterations += iterations;
      reg.icp.damped_iterations += damped;
    }
    return reg;
  };
  const auto keep = [&](Registration& reg, int earlier_iterations) {
    T_world_lidar = reg.icp.T_map_source;
    out.icp_iterations = reg.icp.iterations + earlier_iterations;
    out.icp_converged = reg.icp.converged;
    out.num_correspondences = reg.icp.num_correspondences;
    out.num_plane_residuals = reg.icp.num_plane_residuals;
    out.icp_min_eigenvalue = reg.icp.min_eigenvalue;
    out.icp_degenerate_directions = reg.icp.num_degenerate_directions;
    out.icp_weak_directions = reg.icp.num_weak_directions;
    out.icp_damped_iterations = reg.icp.damped_iterations;
    if (!reg.points.empty()) {
      frame_points = std::move(reg.points);
      out.deskewed = true;
    }
  };
  if (!localising_ && !first) {
    Registration reg = register_on(map_, guess, icp);
    keep(reg, 0);
    T_world_motion = T_world_lidar;
  } else if (localising_) {
    // Prior-map localisation with failure detection and the live-map fallback (docs/odometry.md,
    // "Failure detection and fallback").
    const double min_cov = config_.localisation_min_coverage;
    const double reentry_cov = config_.localisation_reentry_coverage;
    const double d_cov = config_.localisation_coverage_distance_m;
    const bool fallback = config_.localisation_live_fallback;
    struct PriorAttempt {
      Registration reg;
      Coverage cov;
      double correction_m = 0;
      double correction_deg = 0;
    };
    const auto report = [&](const PriorAttempt& a) {
      out.map_coverage = a.cov.fraction;
      out.inlier_rms_m = a.cov.rms_m;
      out.inlier_plane_rms_m = a.cov.plane_rms_m;
      out.prior_correction_m = a.correction_m;
      out.prior_correction_deg = a.correction_deg;
    };
    // Frame 0's wide gate (3 initial_threshold_m): the search and the global relocalisation.
    IcpConfig search = icp;
    search.max_correspondence_distance_m = 3.0 * config_.initial_threshold_m;
    search.kernel_scale_m = config_.initial_threshold_m;
    const auto try_prior = [&](const Eigen::Isometry3d& from, const IcpConfig& settings) {
      PriorAttempt a;
      a.reg = register_on(prior_, from, settings);
      const auto& src = a.reg.source.empty() ? source : a.reg.source;
      a.cov = coverage_of(prior_, src, a.reg.icp.T_map_source, d_cov);
      const Eigen::Isometry3d moved = from.inverse() * a.reg.icp.T_map_source;
      a.correction_m = moved.translation().norm();
      a.correction_deg = Eigen::AngleAxisd(moved.rotation()).angle() * 180.0 / 3.14159265358979323846;
      report(a);
      return a;
    };
    // Frame 1 has no velocity yet (its prediction is the identity), so no jump to judge.
    const auto plausible = [&](const PriorAttempt& a) {
      if (!velocity_known) return true;
      return a.correction_m <= config_.localisation_max_correction_m &&
             a.correction_deg <= config_.localisation_max_correction_deg;
    };
    // Point-to-plane RMS where the map is planar near enough points (it does not depend on the
    // map's point spacing, so it separates right from wrong poses 2-5x better), and the coarse
    // point RMS always.
    const auto fits = [&](const PriorAttempt& a) {
      const bool planes = a.cov.plane_points * 10 >= a.cov.covered && a.cov.plane_points > 0;
      return a.cov.rms_m <= config_.localisation_max_rms_m &&
             (!planes || a.cov.plane_rms_m <= config_.localisation_max_plane_rms_m);
    };
    // Global relocalisation (docs/odometry.md, "Global relocalisation"): when due (the first
    // lost frame, then every localisation_relocalise_interval_frames), the sweep's structure grid
    // is correlated with the prior map's over all yaws and the best places are registered with
    // the wide gate; accepted as a start is, and only when exactly one place passes.
    std::string reloc_why;
    const auto relocalise = [&]() -> std::optional<PriorAttempt> {
      if (config_.localisation_relocalise_interval_frames <= 0 || relocalise_wait_ > 0 ||
          out.relocalisation_tried) {
        return std::nullopt;
      }
      out.relocalisation_tried = true;
      const auto t_reloc = Clock::now();
      struct Timer {  // relocalise_ms on every return path
        OdometryStageTimes& times;
        Clock::time_point t0;
        ~Timer() { times.relocalise_ms = ms_since(t0); }
      } timer{out.timings, t_reloc};
      // The frame's figures stay those of its own registration unless a candidate is accepted.
      const OdometryFrameResult before_attempt = out;
      const auto restore = [&] {
        out.map_coverage = before_attempt.map_coverage;
        out.inlier_rms_m = before_attempt.inlier_rms_m;
        out.inlier_plane_rms_m = before_attempt.inlier_plane_rms_m;
        out.prior_correction_m = before_attempt.prior_correction_m;
        out.prior_correction_deg = before_attempt.prior_correction_deg;
      };
      const double radius = config_.localisation_relocalise_radius_m;
      const detail::BevSearchParams bev;
      if (!arena_->prior_bev_built) {
        arena_->prior_bev = detail::make_bev_map(prior_.points(), radius, bev);
        arena_->prior_bev_built = true;
        if (arena_->prior_bev.fine.grid.empty()) {
          log(LogLevel::kWarning, "localisation: the prior map's structure spans more than the global "
                                  "relocalisation's grid limit (" + std::to_string(detail::kMaxGridCells >> 20) +
                                  " M cells of 1 m) or has none: relocalisation cannot place frames in it");
        }
      }
      if (arena_->prior_bev.fine.grid.empty()) {
        reloc_why = "no place-search grid for this prior map";
        restore();
        return std::nullopt;
      }
      const auto peaks = detail::search_bev(arena_->prior_bev, frame_points, radius,
                                            static_cast<std::size_t>(config_.localisation_relocalise_candidates), bev);
      out.timings.relocalise_search_ms = ms_since(t_reloc);
      if (peaks.empty()) {
        reloc_why = "no structure to match";
        restore();
        return std::nullopt;
      }
      // Lifted to 3-D with the ground-height offset at the place and no roll or pitch (the map
      // frame and the LiDAR frame of a ground vehicle are both near level); the ICP refines.
      std::vector<Eigen::Isometry3d> candidates;
      for (const auto& pk : peaks) {
        Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
        T.linear() = Eigen::AngleAxisd(pk.yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
        T.translation() = Eigen::Vector3d(pk.x_m, pk.y_m,
                                          detail::ground_offset_m(arena_->prior_bev, frame_points, radius, pk, bev));
        candidates.push_back(T);
      }
      // A right place converges quickly from its hypothesis (within about 1 m and 1 deg:
      // 11-28 iterations measured); a wrong one runs long and fails anyway, so the ICP is capped.
      IcpConfig verify = search;
      verify.max_num_iterations = std::min(search.max_num_iterations, kRelocaliseMaxIterations);
      std::vector<PriorAttempt> passed;
      std::string tried;  // per candidate, for the debug log
      const auto place = [&](std::size_t k) {
        return "; (" + fixed(peaks[k].x_m, 1) + ", " + fixed(peaks[k].y_m, 1) + ", " +
               fixed(peaks[k].yaw_rad * 180.0 / 3.14159265358979323846, 0) + " deg) score " +
               fixed(peaks[k].score, 2) + " -> ";
      };
      for (std::size_t k = 0; k < candidates.size(); ++k) {
        // A hypothesis next to a place that already fits is that place (the search's peak
        // separation): nothing to disambiguate, no ICP spent.
        const bool at_passed = std::any_of(passed.begin(), passed.end(), [&](const PriorAttempt& o) {
          return same_place(o.reg.icp.T_map_source, candidates[k], bev.peak_separation_m, 10.0);
        });
        if (at_passed) {
          tried += place(k) + "next to the fitting place";
          continue;
        }
        // The hypothesis is within about a grid cell of its place: most of the sweep must then
        // lie within twice the coverage distance of the map (measured: right places 1.0, wrong
        // ones 0.2-0.87), or it is not worth an ICP (localisation_reentry_coverage).
        const Coverage near_map = coverage_of(prior_, source, candidates[k], 2.0 * d_cov);
        if (near_map.fraction < reentry_cov) {
          tried += place(k) + "coverage " + fixed(near_map.fraction, 2) + " within " + fixed(2.0 * d_cov, 1) +
                   " m, not verified";
          continue;
        }
        PriorAttempt a = try_prior(candidates[k], verify);
        tried += place(k) + "coverage " + fixed(a.cov.fraction, 2) + " plane rms " +
                 fixed(a.cov.plane_rms_m, 3) + ", " + std::to_string(a.reg.icp.iterations) + " iterations" +
                 (a.reg.icp.converged ? "" : " (not converged)");
        const bool planes = a.cov.plane_points * 10 >= a.cov.covered && a.cov.plane_points > 0;
        if (a.cov.fraction < config_.localisation_initial_coverage || !fits(a) || !a.reg.icp.converged ||
            (planes && a.cov.plane_rms_m > config_.localisation_relocalise_max_plane_rms_m)) {
          continue;
        }
        const bool seen = std::any_of(passed.begin(), passed.end(), [&](const PriorAttempt& o) {
          return same_place(o.reg.icp.T_map_source, a.reg.icp.T_map_source, 1.0, 3.0);
        });
        if (!seen) passed.push_back(std::move(a));
      }
      if (passed.size() != 1) {
        reloc_why = passed.empty() ? std::to_string(candidates.size()) + " candidate places, none fits"
                                   : std::to_string(passed.size()) + " places fit (ambiguous)";
        reloc_why += tried;
        restore();
        return std::nullopt;
      }
      reloc_why = "accepted" + tried;
      report(passed.front());
      out.relocalised = true;
      return std::move(passed.front());
    };
    // Carries the live map along with a correction of the pose (re-entry, first localisation),
    // so that it stays consistent with the prior map and a later exit continues from it.
    const auto move_live_map = [&](const Eigen::Isometry3d& correction) {
      if (map_.empty()) return;
      std::vector<Eigen::Vector3d> live_points = map_.points();
      for (auto& q : live_points) q = correction * q;
      map_.clear();
      map_.add_points(live_points, &arena_->runner, /*defer_normals=*/true);
    };
    const LocalisationState before = last_state_;
    std::string why;  // for the log: what rejected the prior map
    LocalisationState state = LocalisationState::kLocalised;
    if (!localised_once_) {
      // Not localised yet (frame 0, or a start outside the ICP basin): a search. Every frame is
      // registered against the prior map from the previous search result moved by the
      // odometry's motion, with frame 0's wide gate (3 initial_threshold_m), and accepted once
      // the map covers the sweep and it fits. Meanwhile the odometry runs on the live map from
      // the initial pose, and the frames are lost.
      Registration live;
      Eigen::Isometry3d T_live = guess;
      if (!first && fallback) {
        live = register_on(map_, guess, icp);
        T_live = live.icp.T_map_source;
      }
      const Eigen::Isometry3d from =
          first || !fallback ? guess : search_pose_ * (T_world_last.inverse() * T_live);
      // A guess that explains less than localisation_min_coverage of the sweep gives the local
      // search little to go on: with the global relocalisation on, that is tried instead
      // (when due; cheaper than a wide-gate ICP that runs to its cap from far off), and the
      // frames between its attempts skip the local search.
      std::optional<PriorAttempt> found;
      bool skipped = false;  // no prior-map registration this frame
      const bool relocalising = config_.localisation_relocalise_interval_frames > 0;
      const Coverage at_from = coverage_of(prior_, source, from, d_cov);
      if (relocalising && at_from.fraction < min_cov) {
        found = relocalise();
        if (!found) {
          skipped = true;
          why = "not localised yet: the guess covers " + fixed(at_from.fraction, 3) +
                " of the sweep, below localisation_min_coverage; waiting for the global relocalisation";
          out.map_coverage = at_from.fraction;
          out.inlier_rms_m = at_from.rms_m;
          out.inlier_plane_rms_m = at_from.plane_rms_m;
        }
      }
      PriorAttempt a;
      if (found) {
        a = std::move(*found);
      } else if (!skipped) {
        a = try_prior(from, first ? icp : search);
        if (a.cov.fraction < config_.localisation_initial_coverage) {
          why = "not localised yet: coverage below localisation_initial_coverage";
        } else if (!fits(a)) {
          why = "not localised yet: inlier RMS above localisation_max_rms_m or _plane_rms_m";
        } else if (!a.reg.icp.converged) {
          why = "not localised yet: the ICP did not converge";
        }
        if (!why.empty()) {
          if (auto r = relocalise()) {
            a = std::move(*r);
            why.clear();
          }
        }
      }
      search_pose_ = skipped ? from : a.reg.icp.T_map_source;
      state = why.empty() ? LocalisationState::kLocalised : LocalisationState::kLost;
      if (skipped && !fallback) {
        T_world_lidar = from;  // no registration: the search pose moved on by the prediction
      } else if (state == LocalisationState::kLocalised || !fallback) {
        keep(a.reg, live.icp.iterations);
      } else if (!first) {
        keep(live, a.reg.icp.iterations);
      } else {
        out.icp_iterations = a.reg.icp.iterations;  // frame 0 stays at the initial pose
      }
      T_world_motion = fallback ? T_live : T_world_lidar;
      if (state == LocalisationState::kLocalised) {
        if (fallback) {
          // The frames before were dead-reckoned on the live map from the initial guess: the
          // correction that moves the live map onto the prior map moves their poses too.
          const Eigen::Isometry3d correction = T_world_lidar * T_live.inverse();
          move_live_map(correction);
          for (auto& P : poses_) P = correction * P;
          out.revised_poses = poses_.size();
        }
        localised_once_ = true;
        lost_ = false;
        on_live_map_ = false;
      } else {
        lost_ = true;
        on_live_map_ = fallback;
      }
    } else if (!on_live_map_) {
      PriorAttempt a = try_prior(guess, icp);
      if (a.cov.fraction < min_cov) {
        // Too little of the sweep is in the map: outside its coverage, unless the prediction
        // was covered and the registration slid away from it (a collapse).
        const Coverage at_guess = coverage_of(prior_, source, guess, d_cov);
        if (at_guess.fraction >= reentry_cov) {
          why = "coverage collapsed from " + fixed(at_guess.fraction, 3) + " at the prediction";
          state = LocalisationState::kLost;
        } else {
          state = LocalisationState::kOutsideMap;
        }
      } else if (!plausible(a)) {
        why = "correction from the prediction above localisation_max_correction_m/_deg";
        state = LocalisationState::kLost;
      } else if (!fits(a)) {
        why = "inlier RMS above localisation_max_rms_m or _plane_rms_m";
        state = LocalisationState::kLost;
      }
      // Rejected (a kidnapped sensor, a wrong prediction): relocalise at once. The live map
      // stays as it is: it was built from localised poses and remains consistent.
      bool jumped = false;
      if (state == LocalisationState::kLost) {
        if (auto r = relocalise()) {
          a = std::move(*r);
          state = LocalisationState::kLocalised;
          jumped = true;
        }
      }
      if (state == LocalisationState::kLocalised) {
        keep(a.reg, 0);
      } else if (fallback) {
        Registration live = register_on(map_, guess, icp);
        keep(live, a.reg.icp.iterations);
        on_live_map_ = true;
      } else if (state == LocalisationState::kOutsideMap) {  // no fallback: the prior result, flagged
        keep(a.reg, 0);
      } else {  // rejected, no fallback: the prediction
        out.icp_iterations = a.reg.icp.iterations;
      }
      // A relocalisation's jump is not motion: the velocity stays the prediction's.
      T_world_motion = jumped ? guess : T_world_lidar;
      lost_ = state == LocalisationState::kLost || (lost_ && state != LocalisationState::kLocalised);
      if (state == LocalisationState::kOutsideMap && lost_) state = LocalisationState::kLost;
    } else {
      // On the live map: odometry first; back to the prior map once it covers the sweep again,
      // from the odometry's pose, if that registration is accepted.
      Registration live = register_on(map_, guess, icp);
      const Eigen::Isometry3d T_live = live.icp.T_map_source;
      const auto& live_src = live.source.empty() ? source : live.source;
      const Coverage cov = coverage_of(prior_, live_src, T_live, d_cov);
      out.map_coverage = cov.fraction;
      out.inlier_rms_m = cov.rms_m;
      out.inlier_plane_rms_m = cov.plane_rms_m;
      bool reentered = false;
      bool reentry_rejected = false;
      if (cov.fraction >= reentry_cov) {
        PriorAttempt a = try_prior(T_live, icp);
        if (a.cov.fraction >= reentry_cov && fits(a) && plausible(a)) {
          keep(a.reg, live.icp.iterations);
          move_live_map(T_world_lidar * T_live.inverse());
          on_live_map_ = false;
          lost_ = false;
          reentered = true;
        } else {
          reentry_rejected = true;
        }
      }
      if (!reentered && (lost_ || reentry_rejected)) {
        if (auto r = relocalise()) {
          keep(r->reg, live.icp.iterations);
          // The live map was dead-reckoned while lost, possibly from a wrong registration (a
          // kidnapped sensor): it restarts from this frame instead of being moved.
          map_.clear();
          on_live_map_ = false;
          lost_ = false;
          reentered = true;
        }
      }
      if (!reentered) {
        keep(live, 0);
        state = lost_ ? LocalisationState::kLost : LocalisationState::kOutsideMap;
      }
      T_world_motion = T_live;
    }
    out.localisation = state;
    last_state_ = state;
    // Relocalisation cadence: after an attempt, the next one interval frames later; after a
    // localised frame, at the next loss at once.
    if (state == LocalisationState::kLocalised) {
      relocalise_wait_ = 0;
    } else if (out.relocalisation_tried) {
      relocalise_wait_ = config_.localisation_relocalise_interval_frames - 1;
    } else if (relocalise_wait_ > 0) {
      --relocalise_wait_;
    }
    if (out.relocalisation_tried && log_enabled()) {
      log(LogLevel::kDebug, "localisation: frame " + std::to_string(log_frame_index_.value_or(poses_.size())) + " global relocalisation " +
                                (out.relocalised ? "" : "failed ") + "(" + reloc_why + "; " +
                                fixed(out.timings.relocalise_ms, 0) + " ms)");
    }
    if ((state != before || out.relocalised) && log_enabled()) {
      const std::string frame_name = "localisation: frame " + std::to_string(log_frame_index_.value_or(poses_.size()));
      const std::string figures = "coverage " + fixed(out.map_coverage, 3) + ", inlier RMS " +
                                  fixed(out.inlier_rms_m, 3) + " m, correction " +
                                  fixed(out.prior_correction_m, 2) + " m / " +
                                  fixed(out.prior_correction_deg, 1) + " deg";
      if (state == LocalisationState::kLost) {
        log(LogLevel::kWarning, frame_name + " lost in the prior map (" + why + "; " + figures +
                                    "): " + (fallback ? "continuing on the live map" : "keeping the prediction"));
      } else if (state == LocalisationState::kOutsideMap) {
        log(LogLevel::kInfo, frame_name + " outside the prior map (" + figures + ")" +
                                 (fallback ? ": registering against the live map" : ""));
      } else {
        const std::string reloc = out.relocalised ? "; place search " + fixed(out.timings.relocalise_search_ms, 0) +
                                                        " ms, relocalisation " + fixed(out.timings.relocalise_ms, 0) + " ms"
                                                  : "";
        log(LogLevel::kInfo, frame_name + (out.relocalised ? " relocalised globally in the prior map ("
                                                           : " localised in the prior map again (") +
                                 figures + reloc + ")");
      }
    }
  }
  out.timings.icp_ms = ms_since(t0);

  // 7. Adaptive threshold update (KISS-ICP eq. 4-5) and map update.
  t0 = Clock::now();
  if (!first) {
    const double err = model_error_m(guess.inverse() * T_world_motion, config_.max_range_m);
    if (err > config_.min_motion_m) {
      model_sse_ += err * err;
      ++model_count_;
    }
  }
  if (!localising_ || config_.localisation_live_fallback) {  // a prior map stays as it is
    std::vector<Eigen::Vector3d> frame_world(frame_points.size());
    for (std::size_t i = 0; i < frame_points.size(); ++i) frame_world[i] = T_world_lidar * frame_points[i];
    map_.add_points(frame_world, &arena_->runner, /*defer_normals=*/true);
    map_.remove_far(T_world_lidar.translation(), config_.max_range_m);
  }
  out.map_points = map_.num_points();
  out.timings.map_update_ms = ms_since(t0);
  last_points_ = std::move(frame_points);

  // The motion, not the pose change: at a re-entry, a relocalisation or the first localisation
  // the pose also jumps by a correction (T_world_motion vs T_world_lidar).
  out.T_prev_curr = first ? Eigen::Isometry3d::Identity() : T_world_last.inverse() * T_world_motion;
  out.T_world_lidar = T_world_lidar;
  if (!first) {
    last_delta_ = T_world_last.inverse() * T_world_motion;
    last_dt_s_ = dt_s;
  }
  last_weak_ = out.icp_degenerate_directions > 0 || out.icp_weak_directions > 0;
  MotionStep step;  // frame 0: no step, weight 0
  if (!first) {
    step.twist_per_s = se3_log(last_delta_) / dt_s;
    step.weight = std::max(out.icp_min_eigenvalue - config_.degeneracy_threshold, 0.0);
  }
  steps_.push_back(step);
  poses_.push_back(T_world_lidar);
  stamps_s_.push_back(stamp_s);
  if (!localising_ && config_.startup_refine_frames > 0 &&
      poses_.size() == config_.startup_refine_frames + 1) {
    refine_startup();
    out.revised_poses = poses_.size() - 1;
    out.T_world_lidar = poses_.back();
    out.T_prev_curr = last_delta_;
    out.map_points = map_.num_points();
  }
  out.timings.total_ms = ms_since(t_start);
  return out;
}

void LidarOdometry::refine_startup() {
  const std::size_t n = startup_.size();
  if (n < 2 || n != poses_.size()) return;
  const double v = config_.voxel_size_m;
  const double sigma = sigma_m();
  const IcpConfig icp = icp_config(config_, sigma);
  const auto dt_of = [&](std::size_t k) {
    const double dt = stamps_s_[k] - stamps_s_[k - 1];
    return dt > 0 ? dt : config_.sweep_period_s;
  };
  std::vector<std::vector<Eigen::Vector3d>> frames(n);
  constexpr int kRounds = 2;
  for (int round = 0; round < kRounds; ++round) {
    // Re-deskew every start-up frame with the velocity of the current estimates (frame 0 takes
    // the velocity of step 0->1).
    for (std::size_t k = 0; k < n; ++k) {
      frames[k] = startup_[k].points;
      if (startup_[k].times_s.empty()) continue;
      const std::size_t s = std::max<std::size_t>(k, 1);
      const Eigen::Matrix<double, 6, 1> twist = se3_log(poses_[s - 1].inverse() * poses_[s]) / dt_of(s);
      frames[k] = deskew_points(frames[k], startup_[k].times_s, twist, config_.deskew_reference_s);
    }
    // Leave-one-out: register each frame against a map of all the others (Gauss-Seidel order).
    for (std::size_t k = 0; k < n; ++k) {
      VoxelHashMap others(map_.config());
      for (std::size_t j = 0; j < n; ++j) {
        if (j == k) continue;
        std::vector<Eigen::Vector3d> world(frames[j].size());
        for (std::size_t i = 0; i < frames[j].size(); ++i) world[i] = poses_[j] * frames[j][i];
        others.add_points(world, &arena_->runner, /*defer_normals=*/true);
      }
      const auto source = voxel_downsample(frames[k], config_.source_voxel_factor * v);
      poses_[k] = register_against(others, source, poses_[k], icp, arena_->runner).T_map_source;
    }
  }
  // Re-anchor at frame 0, rebuild the map and the velocity from the refined poses.
  const Eigen::Isometry3d T_anchor = poses_.front().inverse();
  for (auto& P : poses_) P = T_anchor * P;
  map_.clear();
  for (std::size_t k = 0; k < n; ++k) {
    std::vector<Eigen::Vector3d> world(frames[k].size());
    for (std::size_t i = 0; i < frames[k].size(); ++i) world[i] = poses_[k] * frames[k][i];
    map_.add_points(world, &arena_->runner, /*defer_normals=*/true);
  }
  map_.remove_far(poses_.back().translation(), config_.max_range_m);
  for (std::size_t k = 1; k < n && k < steps_.size(); ++k) {  // the motion of the refined poses
    steps_[k].twist_per_s = se3_log(poses_[k - 1].inverse() * poses_[k]) / dt_of(k);
  }
  last_delta_ = poses_[n - 2].inverse() * poses_[n - 1];
  last_dt_s_ = dt_of(n - 1);
  startup_.clear();
  startup_.shrink_to_fit();
  revised_points_ = std::move(frames);
}

void LidarOdometry::set_prior_map(const std::vector<Eigen::Vector3d>& points_map,
                                  const Eigen::Isometry3d& T_map_lidar0) {
  SNOW_CHECK(poses_.empty(), "LidarOdometry::set_prior_map: call before the first frame");
  SNOW_CHECK(!points_map.empty(), "LidarOdometry::set_prior_map: the prior map has no points");
  SNOW_CHECK(T_map_lidar0.matrix().allFinite(), "LidarOdometry::set_prior_map: T_map_lidar0 is not finite");
  map_.clear();
  prior_.clear();
  prior_.add_points(points_map, &arena_->runner, /*defer_normals=*/true);
  SNOW_CHECK(!prior_.empty(), "LidarOdometry::set_prior_map: the prior map has no finite points");
  T_map_lidar0_ = T_map_lidar0;
  localising_ = true;
  on_live_map_ = false;
  lost_ = false;
  localised_once_ = false;
  relocalise_wait_ = 0;
  arena_->prior_bev = {};
  arena_->prior_bev_built = false;
  last_state_ = LocalisationState::kLocalised;
}

}  // namespace snow
