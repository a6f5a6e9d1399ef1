// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "snow/association.hpp"
#include "snow/cluster.hpp"
#include "snow/fourdsg.hpp"
#include "snow/odometry.hpp"
#include "snow/projection.hpp"
#include "snow/segmenter.hpp"
#include "snow/segmenter_factory.hpp"
#include "snow/slam.hpp"
#include "snow/step.hpp"
#include "snow/tracker.hpp"
#include "snow/types.hpp"

namespace snow {

/// Where the world frame of the 4DSG comes from.
enum class PoseSource {
  /// LidarOdometry (KISS-style ICP), first frame = origin. Its start-up refinement revises
  /// frames 0..N once frame N (odometry.startup_refine_frames) is registered: `Pipeline::poses()`
  /// and the 4DSG window are then re-expressed with the revised poses, as after a SLAM closure.
  kOdometry,
  kGroundTruth,  ///< the dataset's ground-truth poses (error when a frame has none)
  /// LidarSlam (odometry + submaps + loop closure + pose graph; docs/slam.md). Causal: a frame is
  /// placed with the best estimate when it is processed; `Pipeline::poses()` holds the latest
  /// corrected poses of all frames (revised whenever a loop closes, and by `Pipeline::finish`),
  /// and every revision re-expresses the 4DSG window and the tracker's state with them.
  kSlam,
};

/// Whether LiDAR clusters that no camera sees become objects of their own (objects without views;
/// docs/config.md). A cluster no camera sees is one none of whose points lies in the image of any
/// camera that has an image in the frame (`PointVisibility::kInImage` under
/// `segmentation.projection`; occlusion is not considered). Clusters that a camera sees always
/// need a mask, as in SNOW.
enum class LidarOnlyObjects {
  kOff,   ///< SNOW as published: every object is confirmed by a camera mask
  /// Also every cluster no camera sees becomes an object without views (centroid, shape and
  /// temporal tokens; no patch tokens), subject to `min_object_points` and the H_hop check; the
  /// clustering then covers all points (`cluster_visible_points_only` does not apply).
  kOn,
  kAuto,  ///< kOn for a frame without any camera image, kOff for a frame with one
};

/// The pipeline's stage-1 defaults (written out in configs/default.json): points 2.5–80 m from
/// the sensor, grid ground removal, HDBSCAN* with min_cluster_size 10, min_samples 10 and
/// cluster_selection_epsilon 1 m. The ε merges the parts HDBSCAN* splits one car or pedestrian
/// into (measured on the synthetic sequence with `snow_eval tracking`: IDF1 0.77 at 0.5 m, 0.89
/// at 1 m; docs/benchmarks.md). `cluster_hdbscan` itself keeps the library's defaults (ε = 0).
inline LidarClusterConfig pipeline_cluster_defaults() {
  LidarClusterConfig c;
  c.min_range_m = 2.5;
  c.max_range_m = 80.0;
  c.hdbscan.min_cluster_size = 10;
  c.hdbscan.min_samples = 10;
  c.hdbscan.cluster_selection_epsilon_m = 1.0;
  return c;
}

/// Configuration of the whole SNOW pipeline; every field has a documented default
/// (docs/config.md). JSON I/O in config_io.hpp.
struct PipelineConfig {
  PoseSource pose_source = PoseSource::kOdometry;
  OdometryConfig odometry;
  /// SLAM backend settings (pose_source slam). Its `odometry` member is ignored: `odometry`
  /// above configures the SLAM's odometry.
  SlamConfig slam;
  /// Stage 1: clustering of U^t (range limits, ground removal, HDBSCAN*).
  LidarClusterConfig cluster = pipeline_cluster_defaults();
  /// Only points that project into at least one camera image take part in clustering: points no
  /// camera sees can never be assigned to a mask (SNOW assigns points through masks).
  bool cluster_visible_points_only = true;
  /// Objects from LiDAR clusters no camera sees (see LidarOnlyObjects). The default kAuto keeps
  /// SNOW unchanged on frames with camera images and gives camera-less sequences (KITTI odometry)
  /// LiDAR objects instead of none.
  LidarOnlyObjects lidar_only_objects = LidarOnlyObjects::kAuto;
  /// Stages 2-3: projection, prompts (m = `prompts.num_points` per cluster and camera),
  /// point–mask association and cross-view matching.
  SegmentationConfig segmentation;
  SegmenterConfig segmenter;
  float min_mask_score = 0.0F;           ///< masks scored below this are discarded
  std::size_t min_object_points = 5;     ///< objects with fewer assigned points are dropped
  /// Cap on the objects of one frame, in [1, 65535] (docs/robustness.md). A crowded frame is not
  /// an error: when HDBSCAN proposes more clusters than this, only the largest (most points;
  /// ties: first proposed) are segmented, and when refinement still ends with more objects, only
  /// the largest are kept. Dropped proposals are counted in `FrameResult::num_capped_proposals`
  /// / `num_capped_objects` (snow_run's run report and its closing warning).
  std::size_t max_objects_per_frame = 1000;
  StepConfig step;
  RefineConfig refine;                   ///< N_iter, H_hop, plausibility limits
  TrackerConfig tracker;                 ///< window T, association cost, scene-graph rules
  bool keep_masks = false;               ///< keep each frame's masks in FrameResult (pictures)
};

/// Throws ConfigError naming the first out-of-range field.
void validate(const PipelineConfig& config);

/// Wall-clock time per stage of one frame, seconds.
struct StageTimes {
  double odometry_s = 0;
  double projection_s = 0;
  double cluster_s = 0;
  double segment_s = 0;     ///< projection of U^t, prompts, segmenter, association, view matching
  double step_s = 0;        ///< STEP encoding and plausibility checks
  double track_s = 0;       ///< scene graph + temporal association
  double total_s = 0;

  /// Adds another frame's times, stage by stage (for sums over a run).
  StageTimes& operator+=(const StageTimes& o) {
    odometry_s += o.odometry_s;
    projection_s += o.projection_s;
    cluster_s += o.cluster_s;
    segment_s += o.segment_s;
    step_s += o.step_s;
    track_s += o.track_s;
    total_s += o.total_s;
    return *this;
  }
};

/// One object's mask in one camera of a frame (kept when `PipelineConfig::keep_masks`).
struct FrameMask {
  std::string camera;
  ObjectId id = 0;
  cv::Mat1b mask;
  cv::Rect bounds_px{};  ///< holds every non-zero pixel of `mask` (MaskResult::bounds_px); empty = unknown
};

/// What `Pipeline::process` produced for one frame.
struct FrameResult {
  std::size_t frame_index = 0;
  double stamp_s = 0;
  Eigen::Isometry3d T_world_lidar = Eigen::Isometry3d::Identity();
  OdometryFrameResult odometry;              ///< diagnostics (when pose_source is odometry)
  std::vector<std::uint32_t> instance_labels;  ///< per input point, SemanticKITTI layout (id << 16)
  std::vector<ObjectId> object_ids;          ///< objects of this frame, ascending
  std::size_t num_points = 0;
  std::size_t num_candidate_points = 0;      ///< points clustered (U^0): visible in some camera, or all
  std::size_t num_clusters = 0;              ///< over all refinement rounds
  std::size_t num_prompts = 0;               ///< (cluster, camera) prompts sent to the segmenter
  std::size_t num_unassigned = 0;            ///< |U^t| after refinement
  /// The effective `lidar_only_objects` of this frame: clusters no camera sees became objects.
  bool lidar_only_objects = false;
  std::size_t num_objects_without_views = 0;  ///< objects of this frame that no camera confirmed
  int refine_rounds = 0;
  /// Cluster proposals over `max_objects_per_frame` that were not segmented (summed over the
  /// refinement rounds: a point set re-proposed in a later round counts again).
  std::size_t num_capped_proposals = 0;
  /// Objects over `max_objects_per_frame` dropped after refinement (their points stay unassigned).
  std::size_t num_capped_objects = 0;
  std::vector<std::string> released;         ///< H_hop releases with reasons
  TrackerUpdate tracking;
  StageTimes times;
  std::vector<FrameMask> masks;              ///< only with keep_masks
};

/// The SNOW pipeline over one sequence: `process` runs every stage on one frame, in order
/// (docs/architecture.md); `scene_graph` returns the current 4DSG window.
/// Not thread-safe; independent instances may run concurrently.
class Pipeline {
 public:
  /// `segmenter` overrides the backend named in the config (tests, custom backends).
  Pipeline(SequenceInfo info, PipelineConfig config, std::unique_ptr<Segmenter> segmenter = nullptr);
  ~Pipeline();
  Pipeline(Pipeline&&) noexcept;
  Pipeline& operator=(Pipeline&&) noexcept;

  /// Localises in a prior map instead of running plain odometry (pose_source odometry only;
  /// `LidarOdometry::set_prior_map`): the world frame of `poses()` and of the 4DSG is then the
  /// map's. `T_map_lidar0` is the guess for the first processed frame; a start anywhere in the
  /// map is found by the global relocalisation. When the first frames are lost and a later one
  /// is localised, the poses of the earlier frames are revised into the map frame and the 4DSG
  /// window is re-expressed with them. Call before the first `process`. Throws ConfigError for
  /// another pose source.
  void set_prior_map(const std::vector<Eigen::Vector3d>& points_map,
                     const Eigen::Isometry3d& T_map_lidar0 = Eigen::Isometry3d::Identity());

  /// Runs all stages on the next frame (frames must come in increasing index order). Points with
  /// NaN or infinite coordinates keep their index but take part in nothing: the odometry and the
  /// clustering ignore them and no mask can claim them (label 0), as the readers that drop them.
  FrameResult process(const Frame& frame);

  /// The 4DSG of the newest `tracker.window_size` frames.
  [[nodiscard]] FourDsg scene_graph() const;

  /// T_world_lidar of every processed frame, in processing order: the latest estimate of every
  /// frame, equal to the pose source's own (`LidarOdometry::poses()`, `LidarSlam::poses()`).
  /// Earlier entries change when the odometry's start-up refinement revises frames 0..N (once,
  /// at frame N = odometry.startup_refine_frames) or a SLAM loop closes; the 4DSG window is then
  /// re-expressed with the revised poses.
  [[nodiscard]] const std::vector<Eigen::Isometry3d>& poses() const;

  /// Ends the sequence: with pose_source slam, closes the open submap, searches it for loops,
  /// revises `poses()` and re-expresses the window (`scene_graph()`) with the final poses; a
  /// no-op otherwise. Returns true when poses changed.
  bool finish();

  [[nodiscard]] const PipelineConfig& config() const;
  [[nodiscard]] const SequenceInfo& info() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// The libsnow version string ("0.1.0").
std::string version();

}  // namespace snow
