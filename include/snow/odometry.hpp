// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <memory>
#include <optional>
#include <set>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "snow/deskew.hpp"
#include "snow/icp.hpp"
#include "snow/types.hpp"
#include "snow/voxel_map.hpp"

namespace snow {

namespace detail {
struct OdometryArena;
}  // namespace detail

/// Where per-point times for deskewing come from.
enum class DeskewTimeSource {
  kAuto,     ///< the cloud's time_s when present, else the azimuth (spinning sensor)
  kPoints,   ///< the cloud's time_s only; clouds without it are not deskewed (KISS-ICP)
  kAzimuth,  ///< always the azimuth, ignoring time_s
};

/// Settings of `LidarOdometry`. Defaults are libsnow's measured best (docs/odometry.md);
/// `OdometryConfig::kiss_icp()` gives KISS-ICP's KITTI defaults (commit 4bd9a10).
struct OdometryConfig {
  double max_range_m = 100.0;     ///< points at or beyond are dropped; also the map radius
  double min_range_m = 0.0;       ///< points at or below are dropped
  double voxel_size_m = 1.0;      ///< map voxel; map input at 0.5x, ICP source at 1.5x
  std::size_t max_points_per_voxel = 20;  ///< map cap per voxel
  double initial_threshold_m = 2.0;       ///< sigma before any motion is seen
  double min_motion_m = 0.1;      ///< model errors of smaller motions are not accumulated
  int max_num_iterations = 500;   ///< ICP Gauss-Newton iterations at most
  double convergence_criterion = 1e-4;  ///< on |dx|
  int num_threads = 0;            ///< 0 = all hardware threads; poses do not depend on it
  bool deskew = true;             ///< motion-compensate each sweep (constant velocity)
  DeskewTimeSource deskew_time_source = DeskewTimeSource::kAuto;
  SpinDirection spin_direction = SpinDirection::kClockwise;  ///< for azimuth times
  double sweep_period_s = 0.1;    ///< sweep duration for azimuth times
  /// Time, relative to the frame stamp, at which the laser points along the sensor's +x axis:
  /// the phase of azimuth times (SequenceInfo::azimuth_zero_time_s; nuScenes -0.025).
  double azimuth_zero_time_s = 0.0;
  /// Time, relative to the frame stamp, at which each deskewed sweep (and so the output pose)
  /// is expressed. 0 = the stamp (mid-sweep in libsnow's convention).
  double deskew_reference_s = 0.0;
  double vertical_correction_deg = 0.0;  ///< KITTI intrinsic correction (0.205 for KITTI HDL-64)
  IcpResidual residual = IcpResidual::kPlaneAware;  ///< KISS-ICP: point_to_point
  int max_search_rings = 2;       ///< voxel shells searched per correspondence (KISS-ICP: 1)
  /// Drop the initial_threshold seed from the adaptive threshold once this many real model
  /// errors were collected (0 = never, as KISS-ICP, whose running mean keeps the 2 m seed).
  std::size_t threshold_seed_frames = 0;
  /// Start-up refinement: once frame N (this value) is registered, every frame 0..N is
  /// re-deskewed with the now known velocity and re-registered against a map of the other
  /// frames (2 rounds), then re-anchored at frame 0 and the map rebuilt. Removes the bias of
  /// registering frame 1 against a single sweep from an identity guess. 0 = off (KISS-ICP).
  std::size_t startup_refine_frames = 10;
  /// ICP source voxel as a multiple of voxel_size_m (KISS-ICP: 1.5; the map input is 0.5).
  double source_voxel_factor = 1.5;
  /// Deskew refinement: after the ICP, re-deskew the sweep with the velocity of its own
  /// estimated motion (instead of the constant-velocity prediction), re-run the ICP from that
  /// result, and insert the re-deskewed sweep into the map; this many times (0 = off, as
  /// KISS-ICP). Needs deskew times (deskew on); applies from the second frame on.
  int redeskew_rounds = 0;
  /// Degeneracy-aware ICP: directions whose scaled Gauss-Newton eigenvalue per correspondence
  /// is below this (dimensionless, a fraction of the correspondences; IcpConfig) keep the
  /// prediction (constant velocity or the external prior). 0 = off (KISS-ICP).
  double degeneracy_threshold = 0.005;
  /// Soft band above it (IcpConfig::degeneracy_soft_threshold, same units): a direction with
  /// eigenvalue in [degeneracy_threshold, this) is weakly constrained; the ICP step along it is
  /// pulled towards the prediction, the more the closer it is to the threshold, continuously.
  /// 0.008: below the weakest direction of KITTI 00 (0.0095), so real streets are untouched.
  /// <= degeneracy_threshold = off (the hard threshold only); degeneracy_threshold 0 = all off.
  double degeneracy_soft_threshold = 0.008;
  /// Fallback velocity, frames: after a frame with a weak or degenerate direction, the
  /// constant-velocity prediction is the mean twist of the previous steps, each weighted by its
  /// smallest eigenvalue above degeneracy_threshold (0 for degenerate steps, which only copied
  /// their prediction) and forgotten by 1 - 1/N per frame, instead of the last step alone, so a
  /// biased step of a weakly constrained frame is not frozen into the prediction. After a
  /// well-conditioned frame the prediction is the last step, as always. 1 = off.
  int fallback_velocity_frames = 10;
  /// Marquardt damping when ICP updates oscillate (IcpConfig::damp_oscillation; KISS-ICP: off).
  bool damp_oscillation = true;

  /// Localisation in a prior map (`LidarOdometry::set_prior_map`; docs/odometry.md, "Failure
  /// detection and fallback"). These fields have no effect without a prior map.
  /// A source point is covered by the prior map when a map point lies within this distance of
  /// it at the registered pose; the map coverage of a sweep is its covered fraction.
  double localisation_coverage_distance_m = 0.5;
  /// Coverage (fraction, 0..1) below which a sweep registered against the prior map is
  /// outside the map: it is registered against the live map instead.
  double localisation_min_coverage = 0.3;
  /// Coverage (fraction, >= localisation_min_coverage: the hysteresis) at which a sweep
  /// registered against the live map is registered against the prior map again (re-entry).
  double localisation_reentry_coverage = 0.6;
  /// Coverage (fraction, >= localisation_reentry_coverage) frame 0, or a later frame of the
  /// search that follows a rejected start, needs to count as localised (with the RMS tests).
  /// A wrong pose still finds the ground and long walls (KITTI 00 30-45 deg off: 0.27-0.44; a
  /// synthetic street canyon: up to 0.83), a right one most of the sweep (0.83-1.0, less where
  /// the map ends within sensor range): the plane RMS test does most of the work.
  double localisation_initial_coverage = 0.7;
  /// A prior-map registration whose covered points have a larger RMS distance to their nearest
  /// map point is rejected (lost). Dominated by the map's point spacing: right poses 0.03-0.2 m,
  /// wrong ones 0.21-0.34 m; a coarse safety net.
  double localisation_max_rms_m = 0.3;
  /// Same for the point-to-plane RMS of the covered points whose map voxel is planar (used when
  /// at least a tenth of them are, i.e. with plane-aware residuals): right poses 0.005-0.08 m,
  /// wrong ones 0.13-0.27 m (KITTI 00 and synthetic; docs/odometry.md).
  double localisation_max_plane_rms_m = 0.12;
  /// A prior-map registration that moves the pose more than this from its guess (the
  /// prediction; at re-entry the live-map pose) is rejected (lost). Not checked on frame 0,
  /// whose guess is the user's initial pose.
  double localisation_max_correction_m = 2.0;
  double localisation_max_correction_deg = 10.0;  ///< same, rotation angle
  /// Maintain a live local map from the localised poses and register against it outside the
  /// prior map's coverage or when the prior-map registration is rejected. false = the prior map
  /// only (poses of outside and lost frames are then the prior-map result and the prediction).
  bool localisation_live_fallback = true;
  /// Global relocalisation in the prior map (docs/odometry.md, "Global relocalisation"): when
  /// a frame is lost (not localised yet, a rejected registration, a rejected re-entry), every
  /// this many frames starting with the first, the sweep is placed in the prior map without a
  /// pose prior: correlation of bird's-eye-view structure grids over all yaws, then the
  /// wide-gate prior-map ICP from the best hypotheses. Accepted as a start is
  /// (localisation_initial_coverage, the RMS tests with the plane RMS below
  /// localisation_relocalise_max_plane_rms_m, a converged ICP), and only when exactly one place
  /// passes. 0 = off (only the local search from the guess and re-entry).
  int localisation_relocalise_interval_frames = 5;
  /// Radius around the sensor of the sweep's points that are matched, metres.
  double localisation_relocalise_radius_m = 50.0;
  /// Best place hypotheses verified with the ICP per attempt.
  int localisation_relocalise_candidates = 3;
  /// Plane inlier RMS a relocalised pose must stay below, metres: tighter than
  /// localisation_max_plane_rms_m because a global hypothesis has no prediction to agree with
  /// (measured: right places 0.005-0.04 m, wrong ones from 0.13 m, docs/odometry.md).
  double localisation_relocalise_max_plane_rms_m = 0.08;

  /// KISS-ICP's C++ defaults with voxel 1 m (its KITTI configuration minus the loader's
  /// vertical correction, which is a separate field here).
  static OdometryConfig kiss_icp();
};

/// Checks ranges; throws ConfigError naming the field ("odometry.voxel_size_m must be > 0, got 0").
void validate(const OdometryConfig& config);

/// Takes over what the sequence knows about its sensor, for every field not in `named_keys` (the
/// keys the user set, e.g. those of a config file): `deskew` off when the sweeps are already
/// motion-compensated (KITTI odometry), `sweep_period_s` (when > 0), `azimuth_zero_time_s` and
/// `vertical_correction_deg` (the KITTI HDL-64's 0.205 deg). snow_run and snow_odometry
/// configure the odometry this way; library users should too:
///     apply_sequence_defaults(config.odometry, loader->info());
void apply_sequence_defaults(OdometryConfig& config, const SequenceInfo& info,
                             const std::set<std::string>& named_keys = {});

/// Parses a JSON object of OdometryConfig fields (names as in the struct, enums as strings:
/// deskew_time_source auto|points|azimuth, spin_direction clockwise|counter_clockwise, residual
/// point_to_point|plane_aware). Missing keys keep the values of `base`; unknown keys and
/// wrongly typed values throw ConfigError naming `source` and the key. The result is validated.
OdometryConfig odometry_config_from_json(std::string_view json_text, const std::string& source,
                                         const OdometryConfig& base = {});
/// The config as a JSON object (every field), parseable by `odometry_config_from_json`.
std::string to_json(const OdometryConfig& config);
/// True when the JSON object text has a top-level key `key` (throws ConfigError when not JSON).
bool json_has_key(std::string_view json_text, const std::string& source, const std::string& key);
/// The top-level keys of a JSON object text, e.g. the fields a config file names (throws
/// ConfigError when not a JSON object).
std::set<std::string> json_keys(std::string_view json_text, const std::string& source);

/// Wall time spent per stage of one `register_frame`, milliseconds.
struct OdometryStageTimes {
  double preprocess_ms = 0;   ///< range filter, vertical correction, conversion to double
  double downsample_ms = 0;   ///< both voxel downsamplings
  double deskew_ms = 0;       ///< per-point times and motion compensation
  double icp_ms = 0;          ///< registration (including a global relocalisation)
  /// Of icp_ms: a global relocalisation attempt, its place search (first attempt: with the
  /// prior map's grid) and its candidates' registrations.
  double relocalise_ms = 0;
  double relocalise_search_ms = 0;  ///< of relocalise_ms: the place search alone
  double map_update_ms = 0;   ///< insertion, far-voxel removal, normals
  double total_ms = 0;
};

/// Localisation state of one frame (docs/odometry.md, "Failure detection and fallback").
enum class LocalisationState {
  kOff,         ///< no prior map: plain odometry
  kLocalised,   ///< registered against the prior map, accepted: pose at the map's accuracy
  /// The prior map covers too little of the sweep (localisation_min_coverage; re-entry at
  /// localisation_reentry_coverage): registered against the live map, drifting as odometry
  /// does since the last localised frame.
  kOutsideMap,
  /// The prior-map registration was rejected: not localised yet (frame 0, and later frames of
  /// a start outside the ICP basin: coverage below localisation_initial_coverage, inlier RMS
  /// too high or the ICP not converged), or, once localised, coverage collapsed from the
  /// prediction's, inlier RMS too high or correction implausible vs the prediction. The pose is
  /// the live map's (dead-reckoned; with the fallback off, the prior result or the prediction)
  /// and not trusted in the map frame. Sticky until a prior-map registration is accepted.
  kLost,
};
/// "off", "localised", "outside_map", "lost".
std::string to_string(LocalisationState state);

/// Result of registering one frame.
struct OdometryFrameResult {
  Eigen::Isometry3d T_world_lidar = Eigen::Isometry3d::Identity();  ///< at stamp + reference
  /// Motion since the last frame. With a prior map, at a re-entry, a global relocalisation or the
  /// first localisation the pose also jumps by a correction that is not motion, so there
  /// T_world_lidar differs from the previous pose times T_prev_curr.
  Eigen::Isometry3d T_prev_curr = Eigen::Isometry3d::Identity();
  double stamp_s = 0;                  ///< frame stamp as given
  int icp_iterations = 0;              ///< 0 for the first frame
  bool icp_converged = false;
  std::size_t num_input_points = 0;    ///< before any filtering
  std::size_t num_map_input_points = 0;  ///< after range filter + 0.5 v downsampling
  std::size_t num_source_points = 0;   ///< ICP source (1.5 v)
  std::size_t num_correspondences = 0; ///< in the last ICP iteration
  std::size_t num_plane_residuals = 0; ///< of those, point-to-plane
  /// Smallest scaled Gauss-Newton eigenvalue per correspondence of the (last) ICP solve
  /// (IcpResult::min_eigenvalue); 0 for the first frame.
  double icp_min_eigenvalue = 0;
  int icp_degenerate_directions = 0;   ///< directions that kept the prediction
  int icp_weak_directions = 0;  ///< directions in the soft band, pulled towards the prediction
  int icp_damped_iterations = 0;       ///< ICP iterations damped against oscillation
  double sigma_m = 0;                  ///< adaptive threshold sigma used
  double max_correspondence_distance_m = 0;  ///< 3 sigma
  bool deskewed = false;               ///< motion compensation was applied
  bool used_motion_prior = false;      ///< the guess came from the external prior
  /// Earlier poses revised in this call (then `poses()` differs from the values returned for
  /// them): by the start-up refinement (frames 0..N), or with a prior map by the first
  /// localisation after lost frames (frames 0..k-1, dead-reckoned on the live map, moved with
  /// its correction into the map frame; localisation_live_fallback only); 0 otherwise.
  std::size_t revised_poses = 0;
  std::size_t map_points = 0;          ///< local map size after the update
  /// With a prior map: the frame's state; kOff without one.
  LocalisationState localisation = LocalisationState::kOff;
  /// With a prior map: fraction of the ICP source points with a prior-map point within
  /// localisation_coverage_distance_m, at the last prior-map registration of this frame (at
  /// the live-map pose when none was tried); 0 without a prior map.
  double map_coverage = 0;
  /// RMS distance of those covered points to their nearest prior-map point, metres.
  double inlier_rms_m = 0;
  /// Point-to-plane RMS distance of the covered points whose nearest prior-map voxel is
  /// planar (independent of the map's point spacing), metres.
  double inlier_plane_rms_m = 0;
  /// Pose change of the last prior-map registration from its guess (0 when none was tried).
  double prior_correction_m = 0;
  double prior_correction_deg = 0;  ///< same, rotation angle
  /// A global relocalisation was tried at this frame (localisation_relocalise_interval_frames).
  bool relocalisation_tried = false;
  /// The frame's pose comes from an accepted global relocalisation (state localised).
  bool relocalised = false;
  OdometryStageTimes timings;

  /// One line: iterations, correspondences, threshold and timings.
  [[nodiscard]] std::string brief_report() const;
};

/// KISS-style LiDAR odometry (Vizzo et al., RA-L 2023): deskew, double voxel downsampling,
/// adaptive threshold, robust ICP against a voxel-hash local map, constant-velocity prediction,
/// with libsnow's improvements (plane-aware residuals, wider exact correspondence search,
/// start-up threshold seed removal, optional external motion prior).
/// Not thread-safe; owns a tbb::task_arena of `config.num_threads` (no global thread state).
/// Deterministic: identical poses for identical input, whatever the thread count.
class LidarOdometry {
 public:
  /// Throws ConfigError on an invalid config.
  explicit LidarOdometry(const OdometryConfig& config = {});
  ~LidarOdometry();
  LidarOdometry(LidarOdometry&&) noexcept;
  LidarOdometry& operator=(LidarOdometry&&) noexcept;
  LidarOdometry(const LidarOdometry&) = delete;
  LidarOdometry& operator=(const LidarOdometry&) = delete;

  /// Registers the next sweep, taken at `stamp_s` (seconds; strictly increasing).
  /// `T_prev_curr_prior`: optional external motion since the previous frame (IMU, wheel
  /// odometry) replacing constant velocity as ICP guess and deskew motion. Non-finite points
  /// (NaN returns of organised clouds) are ignored, like points outside the range limits.
  OdometryFrameResult register_frame(const PointCloud& cloud, double stamp_s,
                                     const std::optional<Eigen::Isometry3d>& T_prev_curr_prior = {});
  /// Convenience: registers a Frame (its cloud and stamp).
  OdometryFrameResult register_frame(const Frame& frame,
                                     const std::optional<Eigen::Isometry3d>& T_prev_curr_prior = {});

  /// Localisation in a prior map (docs/odometry.md, "Localisation in a prior map"): from the
  /// first frame on, every frame is registered against a fixed map made of `points_map` (map
  /// frame; voxelised into a voxel-hash map with this config's voxel_size_m and
  /// max_points_per_voxel), with constant-velocity prediction as usual. The prior map is never
  /// updated nor cropped; the start-up refinement is off; the first frame is registered too,
  /// from `T_map_lidar0` (its pose guess); poses are then T_map_lidar. Each frame's
  /// `localisation` state says whether it was localised; outside the map's coverage (and when
  /// a registration is rejected) frames are registered against a live local map kept from the
  /// poses (localisation_live_fallback), and against the prior map again once it covers the
  /// sweep. Call before the first frame (or after `reset()`, which forgets the prior map).
  /// `points_map` must not be empty.
  void set_prior_map(const std::vector<Eigen::Vector3d>& points_map,
                     const Eigen::Isometry3d& T_map_lidar0);
  /// True after `set_prior_map` (until `reset()`).
  [[nodiscard]] bool has_prior_map() const { return localising_; }

  /// Poses of all frames so far, T_world_lidar, first one identity (with a prior map:
  /// T_map_lidar, first one registered from the given guess).
  [[nodiscard]] const std::vector<Eigen::Isometry3d>& poses() const { return poses_; }
  /// The local map (world frame) for export or a SLAM backend; with a prior map, the live map
  /// kept from the localised poses (empty with localisation_live_fallback off).
  [[nodiscard]] const VoxelHashMap& local_map() const { return map_; }
  /// The prior map (empty without one).
  [[nodiscard]] const VoxelHashMap& prior_map() const { return prior_; }
  /// All local map points, world frame.
  [[nodiscard]] std::vector<Eigen::Vector3d> local_map_points() const { return map_.points(); }
  /// The last registered sweep as inserted into the map: range-filtered, downsampled at
  /// 0.5 voxel_size_m, corrected and deskewed, in its own LiDAR frame (T_world_lidar of that
  /// frame maps it into the world). For a SLAM backend's submaps.
  [[nodiscard]] const std::vector<Eigen::Vector3d>& last_frame_points() const { return last_points_; }
  /// After a `register_frame` whose result has `revised_poses` > 0: the points of frames 0..N as
  /// the start-up refinement re-deskewed them and rebuilt the map with (same convention as
  /// `last_frame_points()`, each in its own LiDAR frame); empty after any other call.
  [[nodiscard]] const std::vector<std::vector<Eigen::Vector3d>>& revised_frame_points() const {
    return revised_points_;
  }
  [[nodiscard]] const OdometryConfig& config() const { return config_; }
  /// Current adaptive threshold sigma, metres.
  [[nodiscard]] double sigma_m() const;
  /// Forgets poses, map and prior map (keeps the config).
  void reset();

 private:
  OdometryConfig config_;
  std::unique_ptr<detail::OdometryArena> arena_;
  VoxelHashMap map_;
  VoxelHashMap prior_;  // the fixed prior map (localising_)
  std::vector<Eigen::Vector3d> last_points_;
  std::vector<std::vector<Eigen::Vector3d>> revised_points_;
  bool localising_ = false;  // registering against a fixed prior map
  bool on_live_map_ = false;  // localising, but registering against the live map (outside, lost)
  bool lost_ = false;         // the last decisive state was kLost (sticky)
  bool localised_once_ = false;  // some frame was localised (until then: a search)
  Eigen::Isometry3d search_pose_ = Eigen::Isometry3d::Identity();  // last search result
  int relocalise_wait_ = 0;  // lost frames until the next global relocalisation attempt
  std::optional<std::size_t> log_frame_index_;  // Frame::index inside register_frame(Frame), for log lines
  LocalisationState last_state_ = LocalisationState::kLocalised;  // for the log's transitions
  Eigen::Isometry3d T_map_lidar0_ = Eigen::Isometry3d::Identity();
  std::vector<Eigen::Isometry3d> poses_;
  std::vector<double> stamps_s_;
  /// Start-up frames kept for the refinement: 0.5 v points (corrected, not deskewed), times.
  struct StartupFrame {
    std::vector<Eigen::Vector3d> points;
    std::vector<double> times_s;
  };
  std::vector<StartupFrame> startup_;
  void refine_startup();
  Eigen::Isometry3d last_delta_ = Eigen::Isometry3d::Identity();
  double last_dt_s_ = 0;
  bool last_weak_ = false;  // the previous frame had a weak or degenerate ICP direction
  /// Per frame: the motion model's step into it, for the fallback velocity.
  struct MotionStep {
    Eigen::Matrix<double, 6, 1> twist_per_s = Eigen::Matrix<double, 6, 1>::Zero();
    double weight = 0;  ///< its smallest ICP eigenvalue above degeneracy_threshold
  };
  std::vector<MotionStep> steps_;
  double model_sse_ = 0;
  std::size_t model_count_ = 0;
};

}  // namespace snow
