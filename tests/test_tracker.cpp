// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/tracker.hpp"

#include <algorithm>
#include <array>
#include <map>
#include <numeric>
#include <random>

#include <gtest/gtest.h>

#include "detail/min_cost_assignment.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/step.hpp"

namespace snow {
namespace {

// Brute force over all partial injections rows -> columns (small sizes only).
double brute_force(const Eigen::MatrixXd& c, double max_cost, std::size_t row, std::vector<bool>& used) {
  const double half = 0.5 * max_cost;
  if (row == static_cast<std::size_t>(c.rows())) {
    double unused = 0;
    for (bool u : used) unused += u ? 0.0 : half;
    return unused;
  }
  double best = half + brute_force(c, max_cost, row + 1, used);
  for (Eigen::Index j = 0; j < c.cols(); ++j) {
    const auto uj = static_cast<std::size_t>(j);
    if (used[uj] || c(static_cast<Eigen::Index>(row), j) > max_cost) continue;
    used[uj] = true;
    best = std::min(best, c(static_cast<Eigen::Index>(row), j) + brute_force(c, max_cost, row + 1, used));
    used[uj] = false;
  }
  return best;
}

TEST(MinCostAssignment, MatchesBruteForceOnRandomGatedMatrices) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> u(0.0, 2.0);
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 1 + trial % 5;
    const int m = 1 + (trial / 5) % 5;
    Eigen::MatrixXd c(n, m);
    for (int i = 0; i < n; ++i) {
      for (int j = 0; j < m; ++j) c(i, j) = u(rng) > 1.8 ? std::numeric_limits<double>::infinity() : u(rng);
    }
    const double max_cost = 1.0;
    const auto col = detail::min_cost_assignment(c, max_cost);
    double total = 0;
    std::vector<bool> used(static_cast<std::size_t>(m), false);
    for (int i = 0; i < n; ++i) {
      const int j = col[static_cast<std::size_t>(i)];
      if (j < 0) {
        total += 0.5 * max_cost;
        continue;
      }
      ASSERT_FALSE(used[static_cast<std::size_t>(j)]);
      used[static_cast<std::size_t>(j)] = true;
      ASSERT_LE(c(i, j), max_cost);
      total += c(i, j);
    }
    for (bool x : used) total += x ? 0.0 : 0.5 * max_cost;
    std::vector<bool> scratch(static_cast<std::size_t>(m), false);
    EXPECT_NEAR(total, brute_force(c, max_cost, 0, scratch), 1e-9) << "trial " << trial;
  }
  EXPECT_TRUE(detail::min_cost_assignment(Eigen::MatrixXd(0, 3), 1.0).empty());
  EXPECT_EQ(detail::min_cost_assignment(Eigen::MatrixXd(2, 0), 1.0), (std::vector<int>{-1, -1}));
}

// A box-shaped object observation centred at `c` with size `size`.
StepToken obs(const Eigen::Vector3d& c, const Eigen::Vector3d& size = {4.0, 1.8, 1.5},
              std::vector<float> hist = {}) {
  StepToken t;
  t.centroid_world_m = c;
  t.shape.mean_m = c;
  t.shape.min_m = c - 0.5 * size;
  t.shape.max_m = c + 0.5 * size;
  t.shape.std_m = size / std::sqrt(12.0);
  t.num_points = 100;
  t.colour_histogram = std::move(hist);
  return t;
}

TEST(ShapeAndAppearance, DistancesAreBoundedAndZeroForIdentical) {
  const StepToken a = obs({0, 0, 0}, {4, 2, 1.5}, {0.5F, 0.5F, 0.F});
  const StepToken b = obs({0, 0, 0}, {0.5, 0.5, 1.7}, {0.F, 0.F, 1.F});
  EXPECT_DOUBLE_EQ(shape_distance(a.shape, a.shape), 0.0);
  EXPECT_GT(shape_distance(a.shape, b.shape), 0.5);
  EXPECT_LE(shape_distance(a.shape, b.shape), 1.0);
  EXPECT_NEAR(appearance_distance(a, a), 0.0, 1e-6);
  EXPECT_NEAR(appearance_distance(a, b), 1.0, 1e-6);
  EXPECT_EQ(appearance_distance(obs({0, 0, 0}), obs({0, 0, 0})), -1.0);
  StepToken e1 = a, e2 = a;
  e1.embedding = {1, 0};
  e2.embedding = {-1, 0};
  EXPECT_NEAR(appearance_distance(e1, e2), 1.0, 1e-9);
}

TEST(Tracker, TemporalTokensSpanTheTrack) {
  Tracker tracker;
  for (std::size_t f = 0; f < 5; ++f) {
    const double t = 0.1 * static_cast<double>(f);
    const auto up = tracker.update(f, t, Eigen::Isometry3d::Identity(), {obs({10.0 + t * 5.0, 0, 0})});
    ASSERT_EQ(up.ids.size(), 1U);
    EXPECT_EQ(up.ids[0], 1U);
  }
  const FourDsg g = tracker.window();
  ASSERT_EQ(g.objects.size(), 1U);
  const ObjectTrack& o = g.objects[0];
  ASSERT_EQ(o.observations.size(), 5U);
  for (std::size_t f = 0; f < 5; ++f) {
    EXPECT_DOUBLE_EQ(o.observations[f].t_start_s, 0.0);
    EXPECT_DOUBLE_EQ(o.observations[f].t_end_s, 0.1 * static_cast<double>(f));
    EXPECT_EQ(o.observations[f].frame_index, f);
  }
  ASSERT_EQ(o.presence.size(), 1U);
  EXPECT_EQ(o.presence[0].first_frame, 0U);
  EXPECT_EQ(o.presence[0].last_frame, 4U);
  EXPECT_DOUBLE_EQ(o.presence[0].t_end_s, 0.4);
  EXPECT_TRUE(o.active);
}

TEST(Tracker, ParallelAndCrossingObjectsKeepTheirIds) {
  // Car A drives +x at 10 m/s on y = 0, car B -x at 10 m/s on y = 1.2: they pass each other.
  // A parked car C sits at (20, -4).
  Tracker tracker;
  for (std::size_t f = 0; f < 30; ++f) {
    const double t = 0.1 * static_cast<double>(f);
    const auto up = tracker.update(f, t, Eigen::Isometry3d::Identity(),
                                   {obs({5 + 10 * t, 0, 0}), obs({35 - 10 * t, 1.2, 0}),
                                    obs({20, -4, 0}, {4.5, 1.9, 1.6})});
    EXPECT_EQ(up.ids, (std::vector<ObjectId>{1, 2, 3})) << "frame " << f;
  }
  const FourDsg g = tracker.window();
  EXPECT_EQ(g.frames.size(), 10U);  // window T = 10
  EXPECT_EQ(g.frames.front().frame_index, 20U);
  ASSERT_EQ(g.objects.size(), 3U);
  EXPECT_EQ(g.objects[0].observations.size(), 10U);
  EXPECT_EQ(g.objects[0].observations.front().frame_index, 20U);
  // Presence intervals keep their true start (before the window).
  EXPECT_EQ(g.objects[0].presence.front().first_frame, 0U);
  EXPECT_EQ(g.objects[0].observations.back().t_start_s, 0.0);
  // Each frame graph has the three nodes; at t = 2.9 s A (x 34) and B (x 6) are 28 m apart,
  // beyond the 20 m edge radius, so only the four edges to and from C remain.
  EXPECT_EQ(g.frames.back().nodes, (std::vector<ObjectId>{1, 2, 3}));
  ASSERT_EQ(g.frames.back().edges.size(), 4U);
  for (const auto& e : g.frames.back().edges) EXPECT_TRUE(e.source == 3 || e.target == 3);
}

TEST(Tracker, OccludedAndReturningObjectKeepsItsIdWithASecondInterval) {
  TrackerConfig cfg;  // horizon 2 s
  cfg.window_size = 20;  // keep the first interval inside the window
  Tracker tracker(cfg);
  std::vector<ObjectId> ids_of_b;
  for (std::size_t f = 0; f < 20; ++f) {
    const double t = 0.1 * static_cast<double>(f);
    std::vector<StepToken> toks{obs({5 + 8 * t, 0, 0})};
    const bool occluded = f >= 6 && f < 11;  // 0.5 s behind a truck
    if (!occluded) toks.push_back(obs({8 + 8 * t, 6, 0}, {4.2, 1.8, 1.5}));
    const auto up = tracker.update(f, t, Eigen::Isometry3d::Identity(), toks);
    if (!occluded) ids_of_b.push_back(up.ids[1]);
    if (f == 11) {
      EXPECT_EQ(up.reidentified, 1U);
    }
  }
  for (ObjectId id : ids_of_b) EXPECT_EQ(id, 2U);
  const FourDsg g = tracker.window();
  const ObjectTrack* b = g.find_object(2);
  ASSERT_NE(b, nullptr);
  ASSERT_EQ(b->presence.size(), 2U);
  EXPECT_EQ(b->presence[0].first_frame, 0U);
  EXPECT_EQ(b->presence[0].last_frame, 5U);
  EXPECT_EQ(b->presence[1].first_frame, 11U);
  EXPECT_EQ(b->presence[1].last_frame, 19U);
  // θ of each observation starts at its own interval.
  EXPECT_DOUBLE_EQ(b->observations.front().t_start_s, 0.0);
  EXPECT_DOUBLE_EQ(b->observations.back().t_start_s, 0.1 * 11);
  EXPECT_EQ(g.find_object(3), nullptr);
}

TEST(Tracker, LongAbsenceTerminatesAndFarJumpsStartNewTracks) {
  TrackerConfig cfg;
  cfg.reid_horizon_s = 0.3;
  cfg.window_size = 4;
  Tracker tracker(cfg);
  (void)tracker.update(0, 0.0, Eigen::Isometry3d::Identity(), {obs({10, 0, 0})});
  (void)tracker.update(1, 0.1, Eigen::Isometry3d::Identity(), {obs({10.2, 0, 0})});
  // A jump of 30 m in 0.1 s is beyond max_speed_mps · dt + slack: a new object.
  auto up = tracker.update(2, 0.2, Eigen::Isometry3d::Identity(), {obs({40, 0, 0})});
  EXPECT_EQ(up.ids, std::vector<ObjectId>{2});
  EXPECT_EQ(up.created, 1U);
  (void)tracker.update(3, 0.3, Eigen::Isometry3d::Identity(), {obs({40, 0, 0})});
  up = tracker.update(4, 0.5, Eigen::Isometry3d::Identity(), {obs({40, 0, 0})});
  EXPECT_EQ(up.terminated, 1U);  // object 1 unseen for 0.4 s > 0.3 s
  FourDsg g = tracker.window();
  ASSERT_NE(g.find_object(1), nullptr);
  EXPECT_FALSE(g.find_object(1)->active);
  EXPECT_EQ(g.find_object(1)->presence.back().last_frame, 1U);
  // Returning after termination gives a new id.
  up = tracker.update(5, 0.6, Eigen::Isometry3d::Identity(), {obs({40, 0, 0}), obs({10.2, 0, 0})});
  EXPECT_EQ(up.ids, (std::vector<ObjectId>{2, 3}));
  // Frames only move forward.
  EXPECT_THROW((void)tracker.update(5, 0.7, Eigen::Isometry3d::Identity(), {}), std::invalid_argument);
  // Object 1 left the window (frames 2..5) and is forgotten.
  g = tracker.window();
  EXPECT_EQ(g.find_object(1), nullptr);
  EXPECT_EQ(g.frames.size(), 4U);
  TrackerConfig bad;
  bad.max_cost = 0;
  EXPECT_THROW(Tracker{bad}, ConfigError);
}

TEST(Tracker, AppearanceSeparatesTwoNearbyObjects) {
  // Two pedestrians 0.6 m apart that swap sides between frames: geometry alone is ambiguous,
  // colour decides.
  const std::vector<float> red{1.F, 0.F}, blue{0.F, 1.F};
  Tracker tracker;
  const Eigen::Vector3d size{0.6, 0.6, 1.7};
  auto up = tracker.update(0, 0.0, Eigen::Isometry3d::Identity(),
                           {obs({10, 0, 0}, size, red), obs({10, 0.6, 0}, size, blue)});
  EXPECT_EQ(up.ids, (std::vector<ObjectId>{1, 2}));
  up = tracker.update(1, 0.1, Eigen::Isometry3d::Identity(),
                      {obs({10, 0.55, 0}, size, red), obs({10, 0.05, 0}, size, blue)});
  EXPECT_EQ(up.ids, (std::vector<ObjectId>{1, 2}));
}


// --- Tracker::revise_poses: a known rigid correction of placed frames -------------------------

Eigen::Isometry3d pose_at(const Eigen::Vector3d& t, double yaw_rad) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = t;
  return T;
}

/// Four objects (two cars driving, a parked car, a pole) seen by a sensor that drives along x:
/// per frame, each object's points in the LiDAR frame (80 random points in its yawed box).
struct RevisionScene {
  static constexpr std::size_t kObjects = 4;
  std::vector<Eigen::Isometry3d> T_world_lidar_gt;
  std::vector<std::array<std::vector<Eigen::Vector3f>, kObjects>> points_lidar;

  explicit RevisionScene(std::size_t frames) {
    std::mt19937 rng(11);
    std::uniform_real_distribution<double> u(-0.5, 0.5);
    for (std::size_t f = 0; f < frames; ++f) {
      const double t = 0.1 * static_cast<double>(f);
      const Eigen::Isometry3d T_gt = pose_at({5.0 * t, 0.2 * t, 0.0}, 0.02 * t);
      T_world_lidar_gt.push_back(T_gt);
      const std::array<Eigen::Vector3d, kObjects> centre = {
          Eigen::Vector3d(12.0 + 8.0 * t, 4.0, 0.8), Eigen::Vector3d(25.0 - 6.0 * t, -4.0, 0.8),
          Eigen::Vector3d(18.0, 7.0, 0.8), Eigen::Vector3d(9.0, -6.0, 2.0)};
      const std::array<Eigen::Vector3d, kObjects> size = {Eigen::Vector3d(4.2, 1.8, 1.5), Eigen::Vector3d(4.5, 1.9, 1.6),
                                                          Eigen::Vector3d(4.0, 1.8, 1.4), Eigen::Vector3d(0.3, 0.3, 4.0)};
      const std::array<double, kObjects> yaw = {0.3, -0.2, 0.6, 0.0};
      std::array<std::vector<Eigen::Vector3f>, kObjects> frame_points;
      for (std::size_t j = 0; j < kObjects; ++j) {
        const Eigen::Isometry3d T_world_object = pose_at(centre[j], yaw[j]);
        for (int k = 0; k < 80; ++k) {
          const Eigen::Vector3d p_object(u(rng) * size[j].x(), u(rng) * size[j].y(), u(rng) * size[j].z());
          frame_points[j].push_back((T_gt.inverse() * (T_world_object * p_object)).cast<float>());
        }
      }
      points_lidar.push_back(std::move(frame_points));
    }
  }

  /// The tokens of frame f placed with `T_world_lidar` (as `encode_step` places points).
  std::vector<StepToken> tokens(std::size_t f, const Eigen::Isometry3d& T_world_lidar) const {
    std::vector<StepToken> out;
    for (const auto& points : points_lidar[f]) {
      StepToken t;
      t.shape = shape_token(points, T_world_lidar);
      t.centroid_world_m = t.shape.mean_m;
      t.num_points = static_cast<std::int64_t>(points.size());
      out.push_back(std::move(t));
    }
    return out;
  }
};

TEST(TrackerRevisePoses, ReexpressedWindowEqualsPlacingWithTheRevisedPoses) {
  // Frames 0..11 are placed with drifting poses (up to 3.3 m and 6.6 deg off); then the poses are
  // revised to the truth (a loop closure). The revised tracker's window must equal that of a
  // tracker that had the true poses from the start, token for token, and so must everything
  // after the revision (same ids, same tokens): the association state was re-expressed too.
  constexpr std::size_t kRevisedAt = 12;
  constexpr std::size_t kFrames = 20;
  const RevisionScene scene(kFrames);
  const auto T_drifted = [&](std::size_t f) {
    const double k = static_cast<double>(f);
    return Eigen::Isometry3d(pose_at({0.25 * k, -0.12 * k, 0.03 * k}, 0.0105 * k) * scene.T_world_lidar_gt[f]);
  };
  TrackerConfig config;  // window of 10 frames: frames 0 and 1 have left it at the revision
  Tracker revised(config);
  Tracker truth(config);
  Tracker stale(config);  // never revised: associates new frames against drifted positions
  std::map<std::pair<std::size_t, ObjectId>, std::vector<Eigen::Vector3f>> kept;  // (frame, id) -> points
  std::vector<Eigen::Isometry3d> placed;  // pose each frame was placed with in `revised`
  std::size_t created_stale = 0;
  for (std::size_t f = 0; f < kFrames; ++f) {
    const double stamp = 0.1 * static_cast<double>(f);
    if (f == kRevisedAt) {
      PoseRevision revision;
      revision.T_new_old = [&](std::size_t g) {
        return Eigen::Isometry3d(scene.T_world_lidar_gt[g] * placed[g].inverse());
      };
      revision.T_world_ego = [&](std::size_t g) { return scene.T_world_lidar_gt[g]; };
      revision.reencode = [&](ObjectId id, StepToken& token) {
        const auto& points = kept.at({token.frame_index, id});
        token.shape = shape_token(points, scene.T_world_lidar_gt[token.frame_index]);
        token.centroid_world_m = token.shape.mean_m;
      };
      revised.revise_poses(revision);
      EXPECT_EQ(to_json(revised.window()), to_json(truth.window()));
    }
    const Eigen::Isometry3d T_place = f < kRevisedAt ? T_drifted(f) : scene.T_world_lidar_gt[f];
    placed.push_back(T_place);
    const TrackerUpdate up = revised.update(f, stamp, T_place, scene.tokens(f, T_place));
    const TrackerUpdate up_truth = truth.update(f, stamp, scene.T_world_lidar_gt[f], scene.tokens(f, scene.T_world_lidar_gt[f]));
    const TrackerUpdate up_stale = stale.update(f, stamp, T_place, scene.tokens(f, T_place));
    for (std::size_t j = 0; j < up.ids.size(); ++j) kept[{f, up.ids[j]}] = scene.points_lidar[f][j];
    EXPECT_EQ(up_truth.ids, (std::vector<ObjectId>{1, 2, 3, 4})) << "frame " << f;
    if (f < kRevisedAt) {
      EXPECT_EQ(up_stale.ids, up_truth.ids) << "frame " << f;
    }
    created_stale += up_stale.created;
    if (f >= kRevisedAt) {
      EXPECT_EQ(up.ids, up_truth.ids) << "frame " << f;
      EXPECT_EQ(to_json(revised.window()), to_json(truth.window())) << "frame " << f;
    }
  }
  // Without the revision, the step of 3.3 m / 6.6 deg at frame 12 splits a track (the pole) and
  // the window keeps the drifted positions.
  EXPECT_GT(created_stale, RevisionScene::kObjects);
  EXPECT_NE(to_json(stale.window()), to_json(truth.window()));
}

TEST(TrackerRevisePoses, JumpAfterAClosureSplitsTracksUnlessTheWindowIsRevised) {
  // The failure the revision prevents: frames placed before a closure with drifted poses, frames
  // after it with corrected ones. Without the revision, every object jumps by the corrected drift
  // (cars still match through their overlapping boxes, the pole does not); with it, every object
  // keeps its id.
  constexpr std::size_t kRevisedAt = 8;
  constexpr std::size_t kFrames = 14;
  const RevisionScene scene(kFrames);
  const Eigen::Isometry3d drift = pose_at({2.5, -1.5, 0.3}, 0.08);  // constant offset, 4.6 deg
  Tracker revised;
  Tracker stale;
  std::map<std::pair<std::size_t, ObjectId>, std::vector<Eigen::Vector3f>> kept;
  std::size_t created_revised = 0;
  std::size_t created_stale = 0;
  for (std::size_t f = 0; f < kFrames; ++f) {
    if (f == kRevisedAt) {
      PoseRevision revision;
      revision.T_new_old = [&](std::size_t) { return Eigen::Isometry3d(drift.inverse()); };
      revision.T_world_ego = [&](std::size_t g) { return scene.T_world_lidar_gt[g]; };
      revision.reencode = [&](ObjectId id, StepToken& token) {
        token.shape = shape_token(kept.at({token.frame_index, id}), scene.T_world_lidar_gt[token.frame_index]);
        token.centroid_world_m = token.shape.mean_m;
      };
      revised.revise_poses(revision);
    }
    const Eigen::Isometry3d T_place =
        f < kRevisedAt ? Eigen::Isometry3d(drift * scene.T_world_lidar_gt[f]) : scene.T_world_lidar_gt[f];
    const double stamp = 0.1 * static_cast<double>(f);
    const TrackerUpdate up = revised.update(f, stamp, T_place, scene.tokens(f, T_place));
    created_revised += up.created;
    created_stale += stale.update(f, stamp, T_place, scene.tokens(f, T_place)).created;
    for (std::size_t j = 0; j < up.ids.size(); ++j) kept[{f, up.ids[j]}] = scene.points_lidar[f][j];
  }
  EXPECT_EQ(created_revised, RevisionScene::kObjects);
  EXPECT_GT(created_stale, created_revised);
  // Revised window: every observation sits where the true pose puts it.
  const FourDsg g = revised.window();
  for (const ObjectTrack& o : g.objects) {
    for (const StepToken& t : o.observations) {
      const ShapeToken s = shape_token(kept.at({t.frame_index, o.id}), scene.T_world_lidar_gt[t.frame_index]);
      EXPECT_EQ(t.centroid_world_m, s.mean_m);
    }
  }
  for (const FrameGraph& fg : g.frames) {
    EXPECT_TRUE(fg.T_world_ego.isApprox(scene.T_world_lidar_gt[fg.frame_index], 0.0));
  }
}

TEST(TrackerRevisePoses, RejectsAnIncompleteRevision) {
  Tracker tracker;
  EXPECT_THROW(tracker.revise_poses(PoseRevision{}), std::invalid_argument);
}

}  // namespace
}  // namespace snow
