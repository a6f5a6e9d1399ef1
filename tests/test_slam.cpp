// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <map>
#include <memory>
#include <random>
#include <span>
#include <string_view>
#include <vector>

#include <gtest/gtest.h>

#include "snow/error.hpp"
#include "snow/global_map.hpp"
#include "snow/pipeline.hpp"
#include "snow/slam.hpp"
#include "snow/synth.hpp"
#include "snow/trajectory_eval.hpp"

namespace snow {
namespace {

Eigen::Isometry3d pose_xy_yaw(double x, double y, double yaw) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  T.translation() = Eigen::Vector3d(x, y, 0);
  return T;
}

TEST(PoseGraph, SquareLoopWithInjectedDriftIsCorrected) {
  // Ground truth: 4 sides of 50 m, 5 nodes per side, back to the start.
  std::vector<Eigen::Isometry3d> truth;
  for (int side = 0; side < 4; ++side) {
    for (int k = 0; k < 5; ++k) {
      const double yaw = side * M_PI / 2;
      const Eigen::Vector2d corner[4] = {{0, 0}, {50, 0}, {50, 50}, {0, 50}};
      const Eigen::Vector2d dir(std::cos(yaw), std::sin(yaw));
      const Eigen::Vector2d p = corner[side] + dir * (10.0 * k);
      truth.push_back(pose_xy_yaw(p.x(), p.y(), yaw));
    }
  }
  // Odometry with a yaw bias of 0.5 deg per step: chain the perturbed relative motions.
  const Eigen::Isometry3d bias = pose_xy_yaw(0.05, 0.0, 0.5 * M_PI / 180);
  std::vector<Eigen::Isometry3d> drifted = {truth[0]};
  std::vector<PoseGraphEdge> edges;
  for (std::size_t i = 1; i < truth.size(); ++i) {
    const Eigen::Isometry3d rel = truth[i - 1].inverse() * truth[i] * bias;
    drifted.push_back(drifted.back() * rel);
    edges.push_back({i - 1, i, rel, false, 1.0});
  }
  // The loop: the last node sees the first one at its true relative pose.
  edges.push_back({0, truth.size() - 1, truth[0].inverse() * truth.back(), true, 10.0});
  const double before = (drifted.back().translation() - truth.back().translation()).norm();
  const auto optimized = optimize_pose_graph(drifted, edges, 1.0, 100);
  double max_after = 0;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    max_after = std::max(max_after, (optimized[i].translation() - truth[i].translation()).norm());
  }
  EXPECT_GT(before, 3.0);  // the drift is real (about 5 m)
  EXPECT_LT(max_after, 0.25 * before);
  EXPECT_LT((optimized.back().translation() - truth.back().translation()).norm(), 1.0);
  EXPECT_NEAR((optimized[0].translation() - truth[0].translation()).norm(), 0.0, 1e-9);  // fixed
}

TEST(PoseGraph, FalseLoopEdgeIsInconsistentAfterOptimisation) {
  // A straight chain of 10 m edges with odometry-like information, and two loop edges: a true
  // one (node 0 seen from node 6 at its odometry pose) and a false one claiming node 6 sits 15 m
  // to the side of node 0. After optimisation only the false edge keeps a large chi^2.
  std::vector<Eigen::Isometry3d> nodes;
  std::vector<PoseGraphEdge> edges;
  for (int i = 0; i < 7; ++i) nodes.push_back(pose_xy_yaw(10.0 * i, 0, 0));
  Eigen::Matrix<double, 6, 6> odo_info = Eigen::Matrix<double, 6, 6>::Zero();
  odo_info.diagonal() << 100, 100, 100, 3e4, 3e4, 3e4;  // sigma 0.1 m, ~0.33 deg per edge
  for (std::size_t i = 1; i < nodes.size(); ++i) {
    edges.push_back({i - 1, i, nodes[i - 1].inverse() * nodes[i], false, 1.0, odo_info});
  }
  Eigen::Matrix<double, 6, 6> loop_info = Eigen::Matrix<double, 6, 6>::Zero();
  loop_info.diagonal() << 400, 400, 400, 1e5, 1e5, 1e5;
  const PoseGraphEdge good{0, 6, nodes[0].inverse() * nodes[6], true, 1.0, loop_info};
  const PoseGraphEdge bad{0, 6, pose_xy_yaw(60.0, 15.0, 0), true, 1.0, loop_info};
  const auto with_good = optimize_pose_graph(nodes, [&] { auto e = edges; e.push_back(good); return e; }(), 3.0);
  const auto with_bad = optimize_pose_graph(nodes, [&] { auto e = edges; e.push_back(bad); return e; }(), 3.0);
  EXPECT_LT(edge_chi2(good, with_good), 1e-6);
  EXPECT_GT(edge_chi2(bad, with_bad), 50.0);  // SlamConfig::max_loop_chi2 drops it
  EXPECT_NEAR(edge_chi2(edges[0], nodes), 0.0, 1e-12);
}

/// A submap of an "urban" scene: ground, walls of a street grid and pillars.
Submap make_submap(std::uint32_t seed, double density = 1.0) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-40, 40);
  std::normal_distribution<double> noise(0, 0.02);
  Submap s;
  // Walls at random positions and orientations.
  for (int w = 0; w < 12; ++w) {
    const Eigen::Vector2d a(u(rng), u(rng));
    const double yaw = std::uniform_real_distribution<double>(0, M_PI)(rng);
    const double len = std::uniform_real_distribution<double>(5, 25)(rng);
    const Eigen::Vector2d d(std::cos(yaw), std::sin(yaw));
    for (double t = 0; t < len; t += 0.25 / density) {
      for (double z = 0; z < 4; z += 0.5) {
        const Eigen::Vector2d p = a + d * t;
        s.points_submap.emplace_back(p.x() + noise(rng), p.y() + noise(rng), z);
      }
    }
  }
  for (int k = 0; k < 30; ++k) {
    const Eigen::Vector2d c(u(rng), u(rng));
    for (int j = 0; j < 40; ++j) {
      const double ang = j * 2 * M_PI / 40;
      for (double z = 0; z < 3; z += 0.5) s.points_submap.emplace_back(c.x() + 0.3 * std::cos(ang), c.y() + 0.3 * std::sin(ang), z);
    }
  }
  return s;
}

TEST(LoopDetection, FindsARotatedAndTranslatedCopy) {
  const Submap a = make_submap(7);
  const Eigen::Isometry3d T_a_b = pose_xy_yaw(6.0, -3.5, 0.6);  // b's points expressed in a: T_a_b * p_b
  Submap b;
  for (const auto& p : a.points_submap) b.points_submap.push_back(T_a_b.inverse() * p);
  const LoopCandidate c = detect_loop(b, a);
  ASSERT_TRUE(c.accepted) << c.reason;
  EXPECT_LT((c.closure.T_match_query.translation() - T_a_b.translation()).norm(), 0.2);
  const Eigen::AngleAxisd dr(c.closure.T_match_query.linear().transpose() * T_a_b.linear());
  EXPECT_LT(std::abs(dr.angle()), 0.02);
  EXPECT_GT(c.closure.overlap, 0.8);
}

TEST(LoopDetection, RejectsUnrelatedSubmaps) {
  const LoopCandidate c = detect_loop(make_submap(1), make_submap(2));
  EXPECT_FALSE(c.accepted);
  EXPECT_FALSE(c.reason.empty());
  EXPECT_FALSE(detect_loop(Submap{}, make_submap(2)).accepted);
}

// The in-memory sequence description the pipeline tests give for the loop frames.
SequenceInfo loop_info(std::size_t num_frames) {
  SequenceInfo info;
  info.name = "loop";
  info.dataloader = "memory";
  info.num_frames = num_frames;
  return info;
}

/// The loop preset seen by a sparse VLP-16-like sensor (900 columns to keep the test short), all
/// frames rendered in memory; `frames` = 0 renders the full lap. `first` > 0 starts the sequence
/// later (a `--frames` range): `gt`, `labels` and the result then hold frames first, first + 1, ...
std::vector<Frame> sparse_loop_frames(std::vector<Eigen::Isometry3d>& gt, std::size_t frames = 0,
                                      std::vector<std::vector<std::uint32_t>>* labels = nullptr,
                                      std::size_t first = 0) {
  SynthConfig sc;
  sc.preset = SynthPreset::kLoop;
  sc.lidar = SynthLidarConfig::vlp16();
  sc.lidar.num_columns = 900;
  sc.image_scale = 0.05;  // the cameras are not used
  const SynthScene scene(sc);
  const std::size_t n = frames == 0 ? scene.num_frames() : first + frames;
  std::vector<Frame> out;
  for (std::size_t i = first; i < n; ++i) {
    SynthFrame sf = render_frame(scene, i);
    Frame f;
    f.index = i;
    f.stamp_s = sf.stamp_s;
    f.cloud = std::move(sf.cloud);
    f.T_world_lidar_gt = sf.T_world_lidar;
    gt.push_back(sf.T_world_lidar);
    if (labels) labels->push_back(std::move(sf.labels));
    out.push_back(std::move(f));
  }
  return out;
}

TEST(SlamLoop, LoopClosureCorrectsSparseLidarDriftOnTheLoopPreset) {
  // One lap around the block with a 16-beam sensor: the odometry drifts (mostly in z); the
  // closure of the last submap onto the first corrects it. Same input for both trajectories.
  std::vector<Eigen::Isometry3d> gt;
  const std::vector<Frame> frames = sparse_loop_frames(gt);
  SlamConfig config;
  config.splitting_distance_m = 50.0;
  LidarSlam slam(config);
  GlobalMapBuilder map_builder;  // the global map export of snow_odometry --slam --map
  std::size_t revisions = 0;
  for (const Frame& f : frames) {
    const SlamFrameResult r = slam.register_frame(f);
    map_builder.add_odometry_frame(slam.odometry(), r.odometry, r.T_world_lidar);
    if (r.poses_revised) ++revisions;
  }
  if (slam.finish()) ++revisions;
  ASSERT_GE(slam.submaps().size(), 5U);
  ASSERT_GE(slam.closures().size(), 1U);
  for (const LoopClosure& c : slam.closures()) {
    // Every kept closure joins the end of the lap to its start and is accurate.
    EXPECT_EQ(c.match_submap, 0U);
    const Eigen::Isometry3d T_gt = gt[slam.submaps()[c.match_submap].first_frame].inverse() *
                                   gt[slam.submaps()[c.query_submap].first_frame];
    EXPECT_LT((T_gt.inverse() * c.T_match_query).translation().norm(), 0.3);
    EXPECT_LT(c.chi2, config.max_loop_chi2);
  }
  EXPECT_GE(revisions, 2U);  // the start-up refinement, then the closure
  const TrajectoryMetrics odo = evaluate_trajectory(gt, slam.odometry_poses());
  const TrajectoryMetrics corrected = evaluate_trajectory(gt, slam.poses());
  EXPECT_GT(odo.ate_rmse_m, 0.3);    // there is drift to correct
  EXPECT_GT(odo.final_error_m, 1.0);
  EXPECT_LT(corrected.ate_rmse_m, 0.5 * odo.ate_rmse_m)
      << "odometry ATE " << odo.ate_rmse_m << " m, SLAM ATE " << corrected.ate_rmse_m << " m";
  EXPECT_LT(corrected.final_error_m, 0.25 * odo.final_error_m);
  // The correction is spread smoothly: frame-to-frame motion stays that of the odometry (no jump
  // at submap boundaries).
  const auto slam_poses = slam.poses();
  double max_step_change_m = 0;
  for (std::size_t i = 1; i < slam_poses.size(); ++i) {
    const Eigen::Vector3d d_slam = (slam_poses[i - 1].inverse() * slam_poses[i]).translation();
    const Eigen::Vector3d d_odo = (slam.odometry_poses()[i - 1].inverse() * slam.odometry_poses()[i]).translation();
    max_step_change_m = std::max(max_step_change_m, (d_slam - d_odo).norm());
  }
  EXPECT_LT(max_step_change_m, 0.05);
  // The exported global map (snow_odometry --slam --map) with the corrected poses lies closer to
  // the same points placed with the ground-truth poses than with the drifting odometry poses
  // (each trajectory SE(3)-aligned to the truth first, as the ATE): 95th percentile of the
  // nearest-neighbour offset 0.50 vs 1.09 m measured; and closing the loop merges the doubled
  // surfaces where the lap ends (415k vs 535k points).
  const auto to_world = [](const PointCloud& c) {
    std::vector<Eigen::Vector3d> v;
    for (const auto& p : c.xyz) v.push_back(p.cast<double>());
    return v;
  };
  // evaluate_trajectory aligns the trajectories re-anchored at frame 0: the reference map too.
  std::vector<Eigen::Isometry3d> gt0;
  for (const auto& T : gt) gt0.push_back(gt.front().inverse() * T);
  VoxelHashMap reference;
  reference.add_points(to_world(map_builder.map(gt0)));
  const auto offset_p95_m = [&](const PointCloud& c, const std::vector<Eigen::Isometry3d>& poses) {
    const Eigen::Isometry3d T_gt_est = evaluate_trajectory(gt0, poses).T_gt_est;
    std::vector<double> d;
    for (const auto& q : to_world(c)) {
      const auto n = reference.nearest(T_gt_est * q, 3.0, 3);
      d.push_back(n ? n->distance_m : 3.0);
    }
    const auto k = static_cast<std::ptrdiff_t>(0.95 * static_cast<double>(d.size()));
    std::nth_element(d.begin(), d.begin() + k, d.end());
    return d[static_cast<std::size_t>(k)];
  };
  const PointCloud slam_map = map_builder.map(slam_poses);
  const PointCloud odo_map = map_builder.map(slam.odometry_poses());
  const double slam_offset_m = offset_p95_m(slam_map, slam_poses);
  const double odo_offset_m = offset_p95_m(odo_map, slam.odometry_poses());
  EXPECT_LT(slam_offset_m, 0.6 * odo_offset_m)
      << "SLAM map " << slam_offset_m << " m, odometry map " << odo_offset_m << " m";
  EXPECT_LT(static_cast<double>(slam_map.size()), 0.9 * static_cast<double>(odo_map.size()));
}

TEST(SlamSubmaps, StartupRefinedPosesAndPointsReachEverySubmap) {
  // 2.5 m submaps close before the odometry's start-up refinement (frame 10) revises frames 0..10:
  // the SLAM must take over the revised poses and still fill every submap.
  std::vector<Eigen::Isometry3d> gt;
  const std::vector<Frame> frames = sparse_loop_frames(gt, 15);
  SlamConfig config;
  config.splitting_distance_m = 2.5;
  LidarSlam slam(config);
  LidarOdometry odometry(config.odometry);
  for (const Frame& f : frames) {
    slam.register_frame(f);
    odometry.register_frame(f);
  }
  slam.finish();
  ASSERT_GE(slam.submaps().size(), 4U);
  for (const Submap& s : slam.submaps()) {
    EXPECT_GT(s.points_submap.size(), 1000U) << "submap from frame " << s.first_frame;
    EXPECT_TRUE(s.T_world_submap.isApprox(odometry.poses()[s.first_frame], 1e-12));
  }
  ASSERT_EQ(slam.odometry_poses().size(), odometry.poses().size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_TRUE(slam.odometry_poses()[i].isApprox(odometry.poses()[i], 1e-12)) << "frame " << i;
  }
  EXPECT_TRUE(slam.closures().empty());  // nothing to close on a straight 14 m
}

/// Segments nothing: the pipeline tests below only exercise poses.
class NullSegmenter final : public Segmenter {
 public:
  [[nodiscard]] std::string_view name() const override { return "null"; }
  std::vector<MaskResult> segment(const cv::Mat3b& bgr, std::span<const ObjectPrompt> prompts) override {
    std::vector<MaskResult> out(prompts.size());
    for (auto& m : out) m.mask = cv::Mat1b(bgr.size(), static_cast<unsigned char>(0));
    return out;
  }
};

TEST(SlamPipeline, PoseSourceSlamPlacesFramesWithTheSlamEstimate) {
  std::vector<Eigen::Isometry3d> gt;
  const std::vector<Frame> frames = sparse_loop_frames(gt, 25);
  PipelineConfig pc;
  pc.pose_source = PoseSource::kSlam;
  pc.slam.splitting_distance_m = 5.0;
  const SequenceInfo info = loop_info(frames.size());
  Pipeline pipeline(info, pc, std::make_unique<NullSegmenter>());
  SlamConfig sc = pc.slam;
  sc.odometry = pc.odometry;
  LidarSlam reference(sc);
  for (const Frame& f : frames) {
    const FrameResult r = pipeline.process(f);
    const SlamFrameResult s = reference.register_frame(f);
    EXPECT_TRUE(r.T_world_lidar.isApprox(s.T_world_lidar, 1e-12)) << "frame " << f.index;
  }
  pipeline.finish();
  reference.finish();
  ASSERT_EQ(pipeline.poses().size(), frames.size());
  const auto expected = reference.poses();
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_TRUE(pipeline.poses()[i].isApprox(expected[i], 1e-12)) << "frame " << i;
  }
  EXPECT_EQ(pipeline.scene_graph().source.poses, "slam");
  EXPECT_LT(evaluate_trajectory(gt, pipeline.poses()).ate_rmse_m, 0.2);
}

TEST(SlamPipeline, ClosureReexpressesTheWindowInTheCorrectedWorldFrame) {
  // One lap of the sparse loop; no cameras, so every cluster is a LiDAR-only object. With 50 m
  // submaps the loop closes in finish(): the last window frames were placed ~2.8 m off (odometry
  // drift) and must end up where the final poses put them.
  std::vector<Eigen::Isometry3d> gt;
  std::vector<std::vector<std::uint32_t>> labels;
  const std::vector<Frame> frames = sparse_loop_frames(gt, 0, &labels);
  PipelineConfig pc;
  pc.pose_source = PoseSource::kSlam;
  pc.slam.splitting_distance_m = 50.0;
  pc.cluster.max_range_m = 25.0;    // objects near the road only: keeps the test short
  pc.refine.max_iterations = 0;
  const SequenceInfo info = loop_info(frames.size());
  Pipeline pipeline(info, pc, std::make_unique<NullSegmenter>());
  std::vector<Eigen::Isometry3d> placed;  // the pose each frame was placed with when processed
  for (const Frame& f : frames) placed.push_back(pipeline.process(f).T_world_lidar);
  ASSERT_TRUE(pipeline.finish());
  const FourDsg g = pipeline.scene_graph();
  ASSERT_EQ(g.frames.size(), pc.tracker.window_size);
  for (const FrameGraph& fg : g.frames) {
    EXPECT_TRUE(fg.T_world_ego.isApprox(pipeline.poses()[fg.frame_index], 1e-12)) << "frame " << fg.frame_index;
  }
  // Every observation is where the final pose puts its points; compared with the ground-truth
  // centroid of the instance most of its points belong to (points placed with the true pose),
  // against the same points placed with the pose of their processing time (no re-expression).
  double error_final = 0;
  double error_placed = 0;
  std::size_t matched = 0;
  std::size_t observations = 0;
  for (const ObjectTrack& o : g.objects) {
    for (const StepToken& t : o.observations) {
      ++observations;
      const Frame& f = frames[t.frame_index];
      Eigen::Vector3d sum_final = Eigen::Vector3d::Zero();
      Eigen::Vector3d sum_placed = Eigen::Vector3d::Zero();
      std::map<std::uint32_t, std::size_t> votes;
      for (const std::uint32_t i : t.point_indices) {
        sum_final += pipeline.poses()[t.frame_index] * f.cloud.xyz[i].cast<double>();
        sum_placed += placed[t.frame_index] * f.cloud.xyz[i].cast<double>();
        if (const std::uint32_t instance = labels[t.frame_index][i] >> 16; instance != 0) ++votes[instance];
      }
      const auto n = static_cast<double>(t.point_indices.size());
      EXPECT_LT((t.centroid_world_m - sum_final / n).norm(), 1e-9) << "object " << o.id << " frame " << t.frame_index;
      EXPECT_TRUE(t.centroid_world_m.isApprox(t.shape.mean_m, 0.0));
      if (votes.empty()) continue;
      const auto best = std::max_element(votes.begin(), votes.end(),
                                         [](const auto& a, const auto& b) { return a.second < b.second; });
      if (2 * best->second < t.point_indices.size()) continue;  // mostly background
      Eigen::Vector3d sum_gt = Eigen::Vector3d::Zero();
      std::size_t n_gt = 0;
      for (std::size_t i = 0; i < f.cloud.size(); ++i) {
        if (labels[t.frame_index][i] >> 16 != best->first) continue;
        sum_gt += gt[t.frame_index] * f.cloud.xyz[i].cast<double>();
        ++n_gt;
      }
      const Eigen::Vector3d c_gt = sum_gt / static_cast<double>(n_gt);
      error_final += (t.centroid_world_m - c_gt).norm();
      error_placed += (sum_placed / n - c_gt).norm();
      ++matched;
    }
  }
  ASSERT_GT(observations, 0U);
  ASSERT_GT(matched, 0U);
  error_final /= static_cast<double>(matched);
  error_placed /= static_cast<double>(matched);
  std::cout << "window: " << observations << " observations, " << matched
            << " on ground-truth instances; mean centroid error " << error_placed << " m as placed, "
            << error_final << " m re-expressed\n";
  EXPECT_GT(error_placed, 1.0);  // the drift that finish() corrects
  EXPECT_LT(error_final, 0.25 * error_placed);
}

/// pose_source odometry over `frames` frames of the lap from frame `first` on: the start-up
/// refinement (at the 11th frame) revises the earlier poses, and the pipeline must take them over
/// and re-express its window exactly as after a SLAM closure.
void expect_startup_revision_reexpresses_the_window(std::size_t first, std::size_t frames) {
  std::vector<Eigen::Isometry3d> gt;
  const std::vector<Frame> seq = sparse_loop_frames(gt, frames, nullptr, first);
  PipelineConfig pc;
  pc.pose_source = PoseSource::kOdometry;
  pc.cluster.max_range_m = 25.0;  // objects near the road only: keeps the test short
  pc.refine.max_iterations = 0;
  ASSERT_GT(seq.size(), pc.odometry.startup_refine_frames + 1);
  const SequenceInfo info = loop_info(first + frames);
  Pipeline pipeline(info, pc, std::make_unique<NullSegmenter>());
  LidarOdometry reference(pc.odometry);
  std::vector<Eigen::Isometry3d> placed;  // the pose each frame was placed with when processed
  std::map<std::size_t, std::size_t> position;  // Frame::index -> position in `seq`
  for (const Frame& f : seq) {
    const FrameResult r = pipeline.process(f);
    const OdometryFrameResult o = reference.register_frame(f);
    EXPECT_TRUE(r.T_world_lidar.isApprox(o.T_world_lidar, 1e-12)) << "frame " << f.index;
    EXPECT_EQ(r.odometry.revised_poses, o.revised_poses);
    position[f.index] = placed.size();
    placed.push_back(r.T_world_lidar);
  }
  EXPECT_FALSE(pipeline.finish());  // nothing left to revise without SLAM
  ASSERT_EQ(pipeline.poses().size(), seq.size());
  ASSERT_EQ(reference.poses().size(), seq.size());
  std::size_t moved = 0;  // frames whose pose the refinement changed after they were placed
  for (std::size_t k = 0; k < seq.size(); ++k) {
    EXPECT_TRUE(pipeline.poses()[k].isApprox(reference.poses()[k], 1e-12)) << "frame " << seq[k].index;
    if ((placed[k].translation() - reference.poses()[k].translation()).norm() > 1e-6) ++moved;
  }
  EXPECT_GT(moved, 0U);
  const FourDsg g = pipeline.scene_graph();
  ASSERT_EQ(g.frames.size(), pc.tracker.window_size);
  for (const FrameGraph& fg : g.frames) {
    EXPECT_TRUE(fg.T_world_ego.isApprox(pipeline.poses()[position.at(fg.frame_index)], 1e-12))
        << "frame " << fg.frame_index;
  }
  // Every window observation is where the final pose puts its points, including those of the
  // frames placed before the refinement.
  std::size_t revised_observations = 0;
  for (const ObjectTrack& o : g.objects) {
    for (const StepToken& t : o.observations) {
      const std::size_t k = position.at(t.frame_index);
      Eigen::Vector3d sum_final = Eigen::Vector3d::Zero();
      Eigen::Vector3d sum_placed = Eigen::Vector3d::Zero();
      for (const std::uint32_t i : t.point_indices) {
        sum_final += pipeline.poses()[k] * seq[k].cloud.xyz[i].cast<double>();
        sum_placed += placed[k] * seq[k].cloud.xyz[i].cast<double>();
      }
      const auto n = static_cast<double>(t.point_indices.size());
      EXPECT_LT((t.centroid_world_m - sum_final / n).norm(), 1e-9) << "object " << o.id << " frame " << t.frame_index;
      EXPECT_TRUE(t.centroid_world_m.isApprox(t.shape.mean_m, 0.0));
      if ((sum_placed / n - sum_final / n).norm() > 1e-6) ++revised_observations;
    }
  }
  EXPECT_GT(revised_observations, 0U);  // the window did hold frames placed before the refinement
}

TEST(OdometryPipeline, StartupRefinementReexpressesTheWindow) {
  expect_startup_revision_reexpresses_the_window(0, 13);
}

TEST(OdometryPipeline, StartupRefinementOfAFrameRangeStartingLater) {
  // As `snow_run --frames 5:18`: the odometry's poses index its own registrations (from frame 5).
  expect_startup_revision_reexpresses_the_window(5, 13);
}

// Localisation in a prior map (Pipeline::set_prior_map): a start 45 deg off with the global
// relocalisation off loses frame 0; the first localised frame moves it into the map frame
// (LidarOdometry revised_poses), and the pipeline must take that over and re-express its window
// as after any other revision. Poses equal the odometry's own run; the 4DSG lives in the map frame.
TEST(OdometryPipeline, PriorMapLocalisationRevisesTheLostFramesAndTheWindow) {
  std::vector<Eigen::Isometry3d> gt;
  const std::vector<Frame> seq = sparse_loop_frames(gt, 12);
  GlobalMapBuilder builder;
  for (std::size_t k = 0; k < seq.size(); ++k) {
    std::vector<Eigen::Vector3d> pts;
    for (const auto& q : seq[k].cloud.xyz) pts.push_back(q.cast<double>());
    builder.add_frame(k, pts, gt[k]);
  }
  std::vector<Eigen::Vector3d> map;
  for (const auto& q : builder.map(gt).xyz) map.push_back(q.cast<double>());
  Eigen::Isometry3d start = gt.front();
  start.linear() = start.linear() * Eigen::AngleAxisd(20.0 * M_PI / 180.0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  PipelineConfig pc;
  pc.pose_source = PoseSource::kOdometry;
  pc.odometry.localisation_relocalise_interval_frames = 0;
  pc.cluster.max_range_m = 25.0;
  pc.refine.max_iterations = 0;
  Pipeline pipeline(loop_info(seq.size()), pc, std::make_unique<NullSegmenter>());
  pipeline.set_prior_map(map, start);
  LidarOdometry reference(pc.odometry);
  reference.set_prior_map(map, start);
  std::string states;
  std::vector<Eigen::Isometry3d> placed;
  for (const Frame& f : seq) {
    const FrameResult r = pipeline.process(f);
    const OdometryFrameResult o = reference.register_frame(f);
    EXPECT_TRUE(r.T_world_lidar.isApprox(o.T_world_lidar, 1e-12)) << f.index;
    EXPECT_EQ(r.odometry.revised_poses, o.revised_poses);
    states += r.odometry.localisation == LocalisationState::kLocalised ? 'L' : 'X';
    placed.push_back(r.T_world_lidar);
  }
  // Measured: lost 0-1 (the local search alone; 20 deg is outside this sparse sensor's basin at
  // frame 0), localised from frame 2, which revises frames 0 and 1.
  const std::size_t found = states.find('L');
  ASSERT_GE(found, 1U) << states;
  ASSERT_NE(found, std::string::npos) << states;
  EXPECT_EQ(states, std::string(found, 'X') + std::string(seq.size() - found, 'L'));
  ASSERT_EQ(pipeline.poses().size(), seq.size());
  for (std::size_t k = 0; k < seq.size(); ++k) {
    EXPECT_TRUE(pipeline.poses()[k].isApprox(reference.poses()[k], 1e-12)) << k;
    // In the map frame, also the revised lost frames (dead-reckoned: within 0.3 m measured 0.0x).
    EXPECT_LT((pipeline.poses()[k].translation() - gt[k].translation()).norm(), k < found ? 0.3 : 0.1) << k;
    if (k < found) {
      EXPECT_GT((placed[k].translation() - pipeline.poses()[k].translation()).norm(), 0.05) << k;  // moved
    }
  }
  const FourDsg g = pipeline.scene_graph();
  EXPECT_EQ(g.source.poses, "prior_map");  // the world frame is the map's
  const Pipeline plain(loop_info(seq.size()), pc, std::make_unique<NullSegmenter>());
  EXPECT_EQ(plain.scene_graph().source.poses, "odometry");
  ASSERT_EQ(g.frames.size(), pc.tracker.window_size);
  std::size_t observations = 0;
  for (const FrameGraph& fg : g.frames) {
    EXPECT_TRUE(fg.T_world_ego.isApprox(pipeline.poses()[fg.frame_index], 1e-12)) << "frame " << fg.frame_index;
  }
  for (const ObjectTrack& o : g.objects) {
    for (const StepToken& t : o.observations) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (const std::uint32_t i : t.point_indices) sum += pipeline.poses()[t.frame_index] * seq[t.frame_index].cloud.xyz[i].cast<double>();
      EXPECT_LT((t.centroid_world_m - sum / static_cast<double>(t.point_indices.size())).norm(), 1e-9)
          << "object " << o.id << " frame " << t.frame_index;
      ++observations;
    }
  }
  EXPECT_GT(observations, 0U);
  // Another pose source cannot take a prior map.
  PipelineConfig slam_config = pc;
  slam_config.pose_source = PoseSource::kSlam;
  Pipeline slam(loop_info(seq.size()), slam_config, std::make_unique<NullSegmenter>());
  EXPECT_THROW(slam.set_prior_map(map, start), ConfigError);
}

TEST(SlamConfig, RejectsBadValuesByName) {
  SlamConfig c;
  c.splitting_distance_m = 0;
  try {
    validate(c);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("splitting_distance_m"), std::string::npos);
  }
}

}  // namespace
}  // namespace snow
