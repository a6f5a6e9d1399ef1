// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow::evaluate_placement and `snow_eval placement`: a hand-made window whose run world frame is
// a rotated and shifted copy of the ground truth's, with errors known by construction; the CLI on
// the same case written to disk and on a short snow_synth + snow_run sequence; bad input.
#include <cstdint>
#include <filesystem>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/placement_eval.hpp"
#include "snow/synth.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {
namespace fs = std::filesystem;

constexpr std::uint32_t kStuff = 40;  // a class id without instance (road)

std::uint32_t object_label(std::uint32_t id) { return id << 16; }
std::uint32_t instance_label(std::uint32_t instance) { return instance << 16 | 10U; }

Eigen::Isometry3d pose(const Eigen::Matrix3d& R, const Eigen::Vector3d& t) {
  Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
  T.linear() = R;
  T.translation() = t;
  return T;
}

/// Rotations about z by 90° and 180°, with exact entries.
Eigen::Matrix3d yaw90() { return (Eigen::Matrix3d() << 0, -1, 0, 1, 0, 0, 0, 0, 1).finished(); }
Eigen::Matrix3d yaw180() { return (Eigen::Matrix3d() << -1, 0, 0, 0, -1, 0, 0, 0, 1).finished(); }

/// Two frames. The run's world frame is B · (the ground truth's): T_world_lidar = B · T_gtworld_lidar,
/// so T_gtworld_world = B⁻¹ and every distance is the same in both worlds and in the LiDAR frame.
///   frame 0: object 3 on stuff only (no instance); object 4 with 1 of its 3 points on instance 9
///            (below a share of 0.5; with 0.3: error |mean(p2,p3,p4) − p2| = 1 m); object 5 has no
///            labelled point.
///   frame 1: object 1 = instance 7 exactly, its centroid shifted by 1 m (consistency 1, error 1);
///            object 2: two points on instance 3, two on instance 5 (tie: 3, share 0.5), exact
///            centroid; instance 3 also holds a point outside the object, so its centroid lies 2 m
///            from the object's (error 2).
struct Scenario {
  FourDsg graph;
  std::vector<PlacementFrame> frames;
  Eigen::Isometry3d B = pose(yaw90(), {1, 2, 3});
  std::vector<Eigen::Isometry3d> gt_poses{pose(yaw180(), {10, 0, 0}), pose(yaw180(), {8, 0, 0})};
};

StepToken observation(std::size_t frame, const Eigen::Vector3d& c_world, std::int64_t points) {
  StepToken t;
  t.frame_index = frame;
  t.stamp_s = 0.1 * static_cast<double>(frame);
  t.t_start_s = t.stamp_s;
  t.t_end_s = t.stamp_s;
  t.centroid_world_m = c_world;
  t.shape.mean_m = c_world;
  t.num_points = points;
  return t;
}

Scenario scenario() {
  Scenario s;
  for (std::size_t k = 0; k < 2; ++k) {
    PlacementFrame f;
    f.frame_index = k;
    f.T_gtworld_lidar = s.gt_poses[k];
    f.T_world_lidar = s.B * s.gt_poses[k];
    s.frames.push_back(f);
  }
  const auto add = [](PlacementFrame& f, const Eigen::Vector3f& p, std::uint32_t est, std::uint32_t gt) {
    f.xyz.push_back(p);
    f.est.push_back(est);
    f.gt.push_back(gt);
  };
  PlacementFrame& f0 = s.frames[0];
  add(f0, {4, 4, 0}, object_label(3), kStuff);
  add(f0, {4, 6, 0}, object_label(3), kStuff);
  add(f0, {0, 0, 0}, object_label(4), instance_label(9));
  add(f0, {3, 0, 0}, object_label(4), kStuff);
  add(f0, {0, 0, 0}, object_label(4), kStuff);
  PlacementFrame& f1 = s.frames[1];
  for (const Eigen::Vector3f& p : {Eigen::Vector3f(1, 0, 0), Eigen::Vector3f(3, 0, 0), Eigen::Vector3f(1, 2, 0),
                                   Eigen::Vector3f(3, 2, 0)}) {
    add(f1, p, object_label(1), instance_label(7));
  }
  add(f1, {5, 0, 0}, object_label(2), instance_label(5));
  add(f1, {7, 0, 0}, object_label(2), instance_label(5));
  add(f1, {5, 2, 0}, object_label(2), instance_label(3));
  add(f1, {7, 2, 0}, object_label(2), instance_label(3));
  add(f1, {6, 5, 0}, 0, instance_label(3));
  add(f1, {0, 9, 0}, 0, kStuff);

  const auto world = [&](std::size_t k, const Eigen::Vector3d& p_lidar) { return s.frames[k].T_world_lidar * p_lidar; };
  const auto track = [](ObjectId id, std::vector<StepToken> obs) {
    ObjectTrack t;
    t.id = id;
    const std::size_t k = obs.front().frame_index;
    t.presence.push_back({k, k, obs.front().stamp_s, obs.front().stamp_s});
    t.observations = std::move(obs);
    return t;
  };
  s.graph.source.sequence = "placement";
  s.graph.source.dataloader = "native";
  for (std::size_t k = 0; k < 2; ++k) {
    FrameGraph fg;
    fg.frame_index = k;
    fg.stamp_s = 0.1 * static_cast<double>(k);
    fg.T_world_ego = s.frames[k].T_world_lidar;
    s.graph.frames.push_back(fg);
  }
  s.graph.frames[0].nodes = {3, 4, 5};
  s.graph.frames[1].nodes = {1, 2};
  s.graph.objects.push_back(track(1, {observation(1, world(1, {2, 1, 0}) + Eigen::Vector3d(0.6, 0, 0.8), 4)}));
  s.graph.objects.push_back(track(2, {observation(1, world(1, {6, 1, 0}), 4)}));
  s.graph.objects.push_back(track(3, {observation(0, world(0, {4, 5, 0}), 2)}));
  s.graph.objects.push_back(track(4, {observation(0, world(0, {1, 0, 0}), 3)}));
  s.graph.objects.push_back(track(5, {observation(0, world(0, {0, 0, 0}), 0)}));
  return s;
}

TEST(PlacementEval, HandComputedErrorsUnderARotatedWorldFrame) {
  const Scenario s = scenario();
  const PlacementEvalResult r = evaluate_placement(s.graph, s.frames, s.B.inverse());
  EXPECT_EQ(r.observations, 5U);
  EXPECT_EQ(r.matched, 2U);
  EXPECT_EQ(r.no_instance, 1U);
  EXPECT_EQ(r.below_share, 1U);
  EXPECT_EQ(r.without_points, 1U);
  EXPECT_EQ(r.first_frame, 0U);
  EXPECT_EQ(r.last_frame, 1U);
  EXPECT_NEAR(r.mean_error_m, 1.5, 1e-12);
  EXPECT_NEAR(r.max_consistency_m, 1.0, 1e-12);
  // Frame order, then the window's object order.
  ASSERT_EQ(r.per_observation.size(), 5U);
  const std::vector<ObjectId> order{3, 4, 5, 1, 2};
  for (std::size_t i = 0; i < order.size(); ++i) EXPECT_EQ(r.per_observation[i].object_id, order[i]) << i;
  const ObservationPlacement& o4 = r.per_observation[1];
  EXPECT_EQ(o4.points, 3U);
  EXPECT_EQ(o4.gt_instance, 9U);
  EXPECT_EQ(o4.gt_votes, 1U);
  EXPECT_FALSE(o4.matched);
  const ObservationPlacement& o5 = r.per_observation[2];
  EXPECT_EQ(o5.points, 0U);
  EXPECT_FALSE(o5.matched);
  const ObservationPlacement& o1 = r.per_observation[3];
  EXPECT_EQ(o1.gt_instance, 7U);
  EXPECT_NEAR(o1.consistency_m, 1.0, 1e-12);
  EXPECT_NEAR(o1.error_m, 1.0, 1e-12);
  const ObservationPlacement& o2 = r.per_observation[4];
  EXPECT_EQ(o2.gt_instance, 3U);  // tie 2 : 2 with instance 5
  EXPECT_EQ(o2.gt_votes, 2U);
  EXPECT_TRUE(o2.matched);        // share 0.5 is enough
  EXPECT_NEAR(o2.consistency_m, 0.0, 1e-12);
  EXPECT_NEAR(o2.error_m, 2.0, 1e-12);

  // A lower share admits object 4 (1 m off its instance's single point).
  PlacementEvalConfig config;
  config.min_share = 0.3;
  const PlacementEvalResult low = evaluate_placement(s.graph, s.frames, s.B.inverse(), config);
  EXPECT_EQ(low.matched, 3U);
  EXPECT_EQ(low.below_share, 0U);
  EXPECT_NEAR(low.per_observation[1].error_m, 1.0, 1e-12);
  EXPECT_NEAR(low.mean_error_m, 4.0 / 3.0, 1e-12);

  // The world frames related wrongly: every matched centroid is off by the difference.
  const PlacementEvalResult wrong = evaluate_placement(s.graph, s.frames, Eigen::Isometry3d::Identity());
  EXPECT_GT(wrong.mean_error_m, 5.0);
  EXPECT_NEAR(wrong.max_consistency_m, 1.0, 1e-12);  // consistency needs no ground truth
}

TEST(PlacementEval, EmptyWindowAndBadArguments) {
  const Scenario s = scenario();
  const PlacementEvalResult empty = evaluate_placement(FourDsg{}, {}, Eigen::Isometry3d::Identity());
  EXPECT_EQ(empty.observations, 0U);
  EXPECT_EQ(empty.mean_error_m, 0.0);
  EXPECT_TRUE(observed_frames(FourDsg{}).empty());
  EXPECT_EQ(observed_frames(s.graph), (std::vector<std::size_t>{0, 1}));
  PlacementEvalConfig config;
  for (const double share : {0.0, -0.5, 1.5}) {
    config.min_share = share;
    EXPECT_THROW((void)evaluate_placement(s.graph, s.frames, s.B.inverse(), config), ConfigError) << share;
  }
  // A frame with an observation missing, labels of another length: caller bugs.
  EXPECT_THROW((void)evaluate_placement(s.graph, std::span(s.frames).first(1), s.B.inverse()), std::invalid_argument);
  std::vector<PlacementFrame> short_labels = s.frames;
  short_labels[1].gt.pop_back();
  EXPECT_THROW((void)evaluate_placement(s.graph, short_labels, s.B.inverse()), std::invalid_argument);
}

std::string frame_name(std::size_t i, const char* ext) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%06zu%s", i, ext);
  return buf;
}

/// The scenario on disk: a native sequence (xyzi clouds, no cameras, ground-truth poses and
/// labels) and a run folder (4dsg.json, poses_kitti.txt, labels/).
void write_scenario(const Scenario& s, const fs::path& seq, const fs::path& run, bool with_gt_poses = true) {
  nlohmann::json manifest = {{"schema", "libsnow.sequence/1"},
                             {"name", "placement"},
                             {"lidar", {{"point_layout", "xyzi"}}},
                             {"frames", nlohmann::json::array()}};
  std::vector<Eigen::Isometry3d> run_poses;
  fs::create_directories(run / "labels");
  for (const PlacementFrame& f : s.frames) {
    PointCloud cloud;
    cloud.xyz = f.xyz;
    write_cloud_bin(seq / "lidar" / frame_name(f.frame_index, ".bin"), cloud);
    write_labels(seq / "gt" / "labels" / frame_name(f.frame_index, ".label"), f.gt);
    write_labels(run / "labels" / frame_name(f.frame_index, ".label"), f.est);
    manifest["frames"].push_back({{"stamp_s", 0.1 * static_cast<double>(f.frame_index)},
                                  {"cloud", "lidar/" + frame_name(f.frame_index, ".bin")}});
    run_poses.push_back(f.T_world_lidar);
  }
  if (with_gt_poses) {
    write_poses_kitti(seq / "gt" / "poses_kitti.txt", s.gt_poses);
    manifest["ground_truth"] = {{"poses_kitti", "gt/poses_kitti.txt"}};
  }
  write_file_atomic(seq / "sequence.json", manifest.dump(1));
  write_poses_kitti(run / "poses_kitti.txt", run_poses);
  write_fourdsg(run / "4dsg.json", s.graph);
}

std::vector<std::string> placement_args(const fs::path& seq, const fs::path& run, const fs::path& json) {
  return {"placement", "--sequence", seq.string(), "--run", run.string(), "--json", json.string()};
}

TEST(SnowEvalPlacement, HandMadeRunOnDisk) {
  const Scenario s = scenario();
  test::TempDir dir;
  const fs::path seq = dir.path() / "seq";
  const fs::path run = dir.path() / "run";
  const fs::path json = dir.path() / "placement.json";
  write_scenario(s, seq, run);
  auto r = test::run_tool("snow_eval", placement_args(seq, run, json));
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find(run.string() + ": window frames 0..1, 5 observations, 2 on ground-truth instances: mean "
                                      "centroid error 1.500 m; largest distance to the centroid under the final "
                                      "poses 1 m"),
            std::string::npos)
      << r.out;
  EXPECT_NE(r.out.find("not scored: 1 with no point on a ground-truth instance, 1 whose instance holds less than "
                       "0.5 of their points, 1 without labelled points"),
            std::string::npos)
      << r.out;
  const auto j = nlohmann::json::parse(read_file(json));
  EXPECT_EQ(j["schema"], "libsnow.placement_eval/1");
  EXPECT_EQ(j["frames"], nlohmann::json::array({0, 1}));
  EXPECT_EQ(j["anchor_frame"], 0);
  EXPECT_EQ(j["observations"], 5);
  EXPECT_EQ(j["matched"], 2);
  EXPECT_EQ(j["below_share"], 1);
  EXPECT_NEAR(j["mean_error_m"].get<double>(), 1.5, 1e-9);
  EXPECT_NEAR(j["max_consistency_m"].get<double>(), 1.0, 1e-9);

  auto args = placement_args(seq, run, json);
  args.insert(args.end(), {"--min-share", "0.3"});
  r = test::run_tool("snow_eval", args);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("3 on ground-truth instances: mean centroid error 1.333 m"), std::string::npos) << r.out;

  // A run report names the processed frames; the poses must match them line for line.
  write_file_atomic(run / "run_report.json", R"({"per_frame": [{"frame": 0}, {"frame": 1}]})");
  r = test::run_tool("snow_eval", placement_args(seq, run, json));
  EXPECT_EQ(r.exit_code, 0) << r.err;
  write_file_atomic(run / "run_report.json", R"({"per_frame": [{"frame": 1}]})");
  r = test::run_tool("snow_eval", placement_args(seq, run, json));
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("poses_kitti.txt: 2 poses for 1 processed frames in run_report.json"), std::string::npos) << r.err;
}

TEST(SnowEvalPlacement, BadInputNamesTheFile) {
  const Scenario s = scenario();
  test::TempDir dir;
  const fs::path seq = dir.path() / "seq";
  const fs::path run = dir.path() / "run";
  const fs::path json = dir.path() / "placement.json";
  const auto expect_bad = [&](int code, const std::vector<std::string>& needles, std::vector<std::string> extra = {}) {
    auto args = placement_args(seq, run, json);
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = test::run_tool("snow_eval", args);
    EXPECT_EQ(r.exit_code, code) << r.err;
    EXPECT_FALSE(r.signaled);
    for (const std::string& n : needles) EXPECT_NE(r.err.find(n), std::string::npos) << n << " in: " << r.err;
    EXPECT_FALSE(fs::exists(json));
  };
  write_scenario(s, seq, run);
  fs::remove(run / "4dsg.json");
  expect_bad(3, {"4dsg.json", "missing"});
  write_scenario(s, seq, run);
  // Poses of the wrong length: too few for the window, more than the sequence has frames.
  write_poses_kitti(run / "poses_kitti.txt", {s.frames[0].T_world_lidar});
  expect_bad(3, {"poses_kitti.txt", "no pose of it"});
  write_poses_kitti(run / "poses_kitti.txt", {s.B, s.B, s.B});
  expect_bad(3, {"poses_kitti.txt", "has 2 frames"});
  write_scenario(s, seq, run);
  // Labels of another scan size; a missing label file of the run and of the ground truth.
  write_labels(run / "labels" / "000001.label", std::vector<std::uint32_t>(17, 0U));
  expect_bad(3, {"000001.label", "17 labels"});
  fs::remove(run / "labels" / "000001.label");
  expect_bad(3, {"000001.label", "missing"});
  write_scenario(s, seq, run);
  fs::remove(seq / "gt" / "labels" / "000000.label");
  expect_bad(3, {"gt/labels/000000.label", "missing"});
  // No ground-truth poses.
  fs::remove_all(seq);
  write_scenario(s, seq, run, false);
  expect_bad(3, {seq.string(), "no ground-truth poses"});
  // Usage errors: a share outside (0, 1].
  write_scenario(s, seq, run);
  expect_bad(2, {}, {"--min-share", "0"});
  expect_bad(2, {}, {"--min-share", "1.5"});
}

TEST(SnowEvalPlacement, ShortSyntheticRunFollowsItsPosesAndTheGroundTruth) {
  test::TempDir dir;
  const fs::path seq = dir.path() / "seq";
  const fs::path run = dir.path() / "run";
  const fs::path json = dir.path() / "placement.json";
  SynthConfig config;
  config.num_frames = 4;
  (void)generate_sequence(config, seq);
  const auto r = test::run_tool("snow_run", {"--dataloader", "native", seq.string(), "--output", run.string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const auto e = test::run_tool("snow_eval", placement_args(seq, run, json));
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const auto j = nlohmann::json::parse(read_file(json));
  EXPECT_EQ(j["frames"], nlohmann::json::array({0, 1, 2, 3}));
  EXPECT_GE(j["observations"].get<int>(), 20) << e.out;
  EXPECT_GE(j["matched"].get<int>(), j["observations"].get<int>() / 2) << e.out;
  // The centroids are those of the labelled points under the written poses, up to the 4DSG's
  // millimetre grid (at most √3 · 0.5 mm).
  EXPECT_LT(j["max_consistency_m"].get<double>(), 0.9e-3) << e.out;
  // Odometry over 4 frames and the objects' partial views: well under a metre.
  EXPECT_LT(j["mean_error_m"].get<double>(), 0.6) << e.out;
}

}  // namespace
}  // namespace snow
