// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

// Temporal association over a sliding window (SNOW §3, stage 5) and the 4DSG window itself.
// The paper associates "by semantic and 3D cues" without a cost; libsnow's cost, gating and
// track lifecycle are below and in docs/4dsg.md.

#include <cstddef>
#include <deque>
#include <functional>
#include <vector>

#include <Eigen/Geometry>

#include "snow/fourdsg.hpp"
#include "snow/scene_graph.hpp"
#include "snow/step.hpp"

namespace snow {

/// Association and window parameters.
struct TrackerConfig {
  std::size_t window_size = 10;  ///< T: frames kept in the 4DSG (SNOW: 10)
  /// Gate: an observation can continue a track only when its centroid moved at most
  /// max_speed_mps · Δt + gate_slack_m from the track's last centroid (Δt since the last
  /// observation of the track).
  double max_speed_mps = 30.0;
  double gate_slack_m = 1.0;     ///< segmentation jitter of the centroid
  /// A track not observed for longer than this is terminated (t_end = its last observation);
  /// one that is observed again within it keeps its id and gets a new presence interval.
  double reid_horizon_s = 2.0;
  /// cost = w_distance · r / s(Δt) + w_shape · shape + w_appearance · appearance_distance.
  /// r = min(|c − c_pred|, |c − c_last| + stationary_penalty_m, box gap) with c_pred the
  /// constant-velocity prediction and the box gap (tracks seen in the previous frame only) the
  /// distance between the new box and the track's last box moved by the prediction;
  /// s(Δt) = distance_scale_m + ½ · max_accel_mps2 · Δt² grows with the prediction's uncertainty.
  /// shape = (Σ growth beyond the largest extent seen + ¼ Σ shrinkage) / Σ max extent, in [0, 1]
  /// (a partial view is smaller than the object; a larger blob is another object).
  double distance_scale_m = 2.5;
  double max_accel_mps2 = 4.0;
  double stationary_penalty_m = 0.5;
  double weight_distance = 1.0;
  double weight_shape = 1.0;
  double weight_appearance = 0.5;
  double max_cost = 1.0;         ///< pairs costing more are not made
  /// Velocity = displacement since the oldest observation at most this long ago / elapsed time.
  double velocity_baseline_s = 0.5;
  SceneGraphConfig graph;        ///< per-frame graph rules
};

/// Throws ConfigError naming the field when a value is out of range.
void validate(const TrackerConfig& config);

/// Shape distance of two shape tokens in [0, 1]: Σ|e_a − e_b| / Σ max(e_a, e_b) over the
/// per-axis extents (0 when both are points).
double shape_distance(const ShapeToken& a, const ShapeToken& b);

/// Appearance distance in [0, 1], or -1 when the tokens carry no comparable cue: with
/// embeddings of the same length on both, (1 − cosine) / 2; otherwise with colour histograms
/// on both, the Hellinger distance sqrt(1 − Σ sqrt(p·q)).
double appearance_distance(const StepToken& a, const StepToken& b);

/// What one `Tracker::update` did.
struct TrackerUpdate {
  std::vector<ObjectId> ids;      ///< id of every input token, in input order
  std::size_t continued = 0;      ///< tokens that continued a track seen in the previous frame
  std::size_t reidentified = 0;   ///< tokens that resumed a track after a gap (new interval)
  std::size_t created = 0;        ///< tokens that started a new track
  std::size_t terminated = 0;     ///< tracks terminated by this update
};

/// A revision of the poses of frames the tracker already has (a SLAM loop closure, docs/slam.md):
/// what `Tracker::revise_poses` needs to re-express its world-frame state.
struct PoseRevision {
  /// Correction of the world frame of any frame given to the tracker: dT_f = T_world_new(f) ·
  /// T_world_old(f)⁻¹ (maps a point placed with the old pose of frame f to where the new pose
  /// places it). Identity for a frame whose pose did not change.
  std::function<Eigen::Isometry3d(std::size_t frame_index)> T_new_old;
  /// New ego pose of a frame inside the window.
  std::function<Eigen::Isometry3d(std::size_t frame_index)> T_world_ego;
  /// Recomputes `centroid_world_m` and `shape` of the observation `token` of object `id` (a
  /// frame inside the window) under the new pose of its frame, from the object's points (the
  /// tracker does not keep points).
  std::function<void(ObjectId id, StepToken& token)> reencode;
};

/// Associates per-frame STEP tokens into tracks with stable ids and keeps the 4DSG window
/// (the newest T frame graphs and the observations inside them). Not thread-safe.
class Tracker {
 public:
  explicit Tracker(TrackerConfig config = {});

  /// Adds one frame: `tokens` are the objects observed in it (their `frame_index`/`stamp_s`
  /// are overwritten with the arguments; θ is filled). `T_world_ego` is the ego pose of the
  /// frame. Frame indices must increase from call to call. Builds the frame's scene graph.
  TrackerUpdate update(std::size_t frame_index, double stamp_s, const Eigen::Isometry3d& T_world_ego,
                       std::vector<StepToken> tokens);

  /// The current window as a 4DSG: frames oldest first, objects with at least one observation
  /// in the window (ascending id), presence intervals that reach into the window (whole, they
  /// may start before it). `step` records the STEP grid parameters in the document.
  [[nodiscard]] FourDsg window(const FourDsgSource& source = {}, const StepConfig& step = {},
                               double frame_period_s = 0.1) const;

  /// Re-expresses everything the tracker holds in world coordinates after the poses of frames it
  /// already has changed, keeping every association made so far (ids, presence intervals):
  /// * each observation in the window gets the centroid and shape `revision.reencode` computes,
  ///   each window frame the new ego pose and a scene graph rebuilt from them (its relations
  ///   and k-nearest edges depend on world-axis boxes, not only on distances);
  /// * each track's association state as if its frames had been placed with the new poses: its
  ///   newest observation, the velocity (both of its end points re-expressed; the older one with
  ///   `revision.T_new_old` when it has left the window), the largest extent seen.
  /// Exact except for what the tracker keeps from observations that have left the window without
  /// their points: the shape box of a newest observation older than the window (moved with its
  /// centroid, not rotated; used only when that observation is from the previous frame, i.e.
  /// window_size 1) and the contribution of such observations to the largest extent seen (kept
  /// as measured). docs/slam.md.
  void revise_poses(const PoseRevision& revision);

  /// Forgets everything (ids restart at 1).
  void reset();

  [[nodiscard]] const TrackerConfig& config() const { return config_; }

 private:
  struct Track {
    ObjectTrack track;         // id, presence, observations inside the window, active flag
    StepToken last;            // newest observation (kept after it leaves the window)
    Eigen::Vector3d velocity_mps = Eigen::Vector3d::Zero();
    Eigen::Vector3d extent_max_m = Eigen::Vector3d::Zero();  // largest extent per axis seen
    bool has_velocity = false;
    // Older end point of the velocity (the newer one is `last`): frame, stamp and centroid, so
    // `revise_poses` can re-express the velocity.
    std::size_t velocity_from_frame = 0;
    double velocity_from_stamp_s = 0;
    Eigen::Vector3d velocity_from_m = Eigen::Vector3d::Zero();
    // Largest extent per axis of the observations that have left the window (`revise_poses`).
    Eigen::Vector3d extent_left_m = Eigen::Vector3d::Zero();
  };
  ObjectId next_id();

  TrackerConfig config_;
  std::vector<Track> tracks_;       // ascending id
  std::deque<FrameGraph> frames_;   // newest T frames
  ObjectId last_id_ = 0;
  bool have_frame_ = false;
  std::size_t last_frame_index_ = 0;
};

}  // namespace snow
