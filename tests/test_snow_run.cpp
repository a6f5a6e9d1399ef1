// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// End-to-end tests of snow_run: the synthetic default against its ground truth, the shared KITTI
// tracking frames, and bad input (named error, nonzero exit, no 4dsg.json left behind).
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <chrono>
#include <cstdint>
#include <thread>
#include <filesystem>
#include <map>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Geometry>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "snow/atomic_file.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/projection.hpp"
#include "snow/synth.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {
namespace fs = std::filesystem;

std::string frame_name(std::size_t i, const char* ext) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%06zu%s", i, ext);
  return buf;
}

/// A small synthetic sequence shared by the tests of this file (generated once).
const fs::path& synthetic_sequence() {
  static test::TempDir dir;
  static const fs::path seq = [] {
    SynthConfig config;
    config.num_frames = 12;
    const fs::path p = dir.path() / "seq";
    (void)generate_sequence(config, p);
    return p;
  }();
  return seq;
}

struct PointIou {
  double iou = 0;
};

/// Recall of ground-truth cars and pedestrians that the camera sees with at least `min_points`
/// LiDAR points: a GT instance is found when some libsnow object's points overlap it with
/// IoU >= 0.5 (point sets). Returns (found, total).
std::pair<int, int> object_recall(const fs::path& seq, const fs::path& out, std::size_t frames,
                                  std::size_t min_points) {
  auto loader = open_dataloader("native", seq);
  int found = 0;
  int total = 0;
  for (std::size_t f = 0; f < frames; ++f) {
    const Frame frame = loader->load(f);
    const auto gt = read_labels(seq / "gt" / "labels" / frame_name(f, ".label"));
    const auto est = read_labels(out / "labels" / frame_name(f, ".label"));
    EXPECT_EQ(gt.size(), frame.cloud.size());
    EXPECT_EQ(est.size(), frame.cloud.size());
    if (gt.size() != est.size()) return {0, 1};
    const auto proj = project_cloud(frame.cloud, loader->info().cameras.front());
    std::map<std::uint32_t, std::vector<std::size_t>> gt_points;  // visible points per GT instance
    for (std::size_t i : proj.visible) {
      const std::uint32_t cls = gt[i] & 0xFFFFU;
      const std::uint32_t inst = gt[i] >> 16U;
      if (inst != 0 && (cls == 10 || cls == 30)) gt_points[inst].push_back(i);
    }
    for (const auto& [inst, pts] : gt_points) {
      if (pts.size() < min_points) continue;
      ++total;
      std::map<std::uint32_t, std::size_t> overlap;
      for (std::size_t i : pts) {
        if (est[i] >> 16U) ++overlap[est[i] >> 16U];
      }
      double best = 0;
      for (const auto& [id, n] : overlap) {
        std::size_t est_size = 0;
        for (std::uint32_t l : est) est_size += (l >> 16U) == id ? 1 : 0;
        std::size_t gt_size = 0;
        for (std::uint32_t l : gt) gt_size += (l >> 16U) == inst ? 1 : 0;
        best = std::max(best, static_cast<double>(n) / static_cast<double>(est_size + gt_size - n));
      }
      found += best >= 0.5 ? 1 : 0;
    }
  }
  return {found, total};
}

TEST(SnowRun, SyntheticSequenceEndToEndMatchesGroundTruth) {
  const fs::path& seq = synthetic_sequence();
  test::TempDir out;
  const auto r = test::run_tool("snow_run", {"--dataloader", "native", seq.string(), "--output",
                                             out.path().string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  ASSERT_FALSE(r.signaled);
  for (const char* f : {"4dsg.json", "poses_kitti.txt", "run_report.json", "prompt.txt", "viz/bev.png"}) {
    EXPECT_TRUE(fs::exists(out.path() / f)) << f;
  }
  const FourDsg graph = read_fourdsg(out.path() / "4dsg.json");
  EXPECT_EQ(graph.frames.size(), 10U);  // window T = 10 of 12 frames
  EXPECT_GT(graph.objects.size(), 3U);
  const auto poses = read_poses_kitti(out.path() / "poses_kitti.txt");
  const auto gt_poses = read_poses_kitti(seq / "gt" / "poses_kitti.txt");
  ASSERT_EQ(poses.size(), 12U);
  // Odometry anchors the world frame: final position within 0.3 m of the ground truth.
  EXPECT_LT((poses.back().translation() - gt_poses[11].translation()).norm(), 0.3);
  const auto [found, total] = object_recall(seq, out.path(), 12, 50);
  ASSERT_GT(total, 10);
  EXPECT_GE(static_cast<double>(found) / total, 0.6) << found << " of " << total;
  const auto report = nlohmann::json::parse(read_file(out.path() / "run_report.json"));
  EXPECT_EQ(report["frames_processed"], 12);
  EXPECT_GT(report["mean_stage_times"]["total_s"].get<double>(), 0.0);

  // Object identities against the ground-truth instances (snow_eval tracking). Recorded on these
  // 12 frames: IDF1 0.907, MOTA 0.870, 2 ID switches, mean point IoU 0.894 (docs/benchmarks.md).
  const fs::path metrics = out.path() / "tracking.json";
  const auto e = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run",
                                              out.path().string(), "--json", metrics.string()});
  ASSERT_EQ(e.exit_code, 0) << e.err;
  const auto m = nlohmann::json::parse(read_file(metrics));
  EXPECT_EQ(m["frames"].size(), 12U);
  EXPECT_EQ(m["points"], "seen by a camera");  // auto: the run made no LiDAR-only objects
  EXPECT_TRUE(m["all_point_frames"].empty());
  EXPECT_GE(m["gt_trajectories"].get<int>(), 10);
  EXPECT_GE(m["idf1"].get<double>(), 0.8) << e.out;
  EXPECT_GE(m["mota"].get<double>(), 0.75) << e.out;
  EXPECT_LE(m["id_switches"].get<int>(), 3) << e.out;
  EXPECT_GE(m["mean_iou"].get<double>(), 0.85) << e.out;
}

TEST(SnowEvalTracking, BadInputNamesTheFile) {
  const fs::path& seq = synthetic_sequence();
  test::TempDir out;
  // No labels/ folder: not a snow_run output.
  auto r = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run", out.path().string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("labels"), std::string::npos) << r.err;
  // Labels of another scan size (another sequence's output).
  fs::create_directories(out.path() / "labels");
  write_labels(out.path() / "labels" / "000002.label", std::vector<std::uint32_t>(17, 0U));
  r = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run", out.path().string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("000002.label"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("17 labels"), std::string::npos) << r.err;
  // A threshold outside [0.5, 1) is a usage error.
  r = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run", out.path().string(),
                                   "--min-iou", "0.2"});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(r.signaled);
  // A run report that is not JSON (points auto reads it), and one without per-frame records.
  out.write("run_report.json", "{\"per_frame\": [");
  r = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run", out.path().string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("run_report.json: not valid JSON"), std::string::npos) << r.err;
  out.write("run_report.json", "{\"per_frame\": [{\"frame\": 0}]}");
  r = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run", out.path().string()});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("run_report.json: per_frame[0]"), std::string::npos) << r.err;
  // --points camera does not read it.
  r = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run", out.path().string(),
                                   "--points", "camera"});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("000002.label"), std::string::npos) << r.err;
}

// Progress in a log (stderr is a pipe here): whole lines, no carriage returns, one per frame
// while the run has fewer than ten frames.
TEST(SnowRun, ProgressInALogIsWholeLines) {
  const fs::path& seq = synthetic_sequence();
  test::TempDir out;
  const auto r = test::run_tool("snow_run", {"--dataloader", "native", seq.string(), "--output",
                                             out.path().string(), "--frames", "0:3"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << r.err;
  for (const char* line : {"snow_run: frame 1/3 ", "snow_run: frame 2/3 ", "snow_run: frame 3/3 "}) {
    EXPECT_NE(("\n" + r.err).find(std::string("\n") + line), std::string::npos) << line << " in\n" << r.err;
  }
  EXPECT_NE(r.err.find("objects "), std::string::npos);
}

TEST(SnowRun, OutputIsDeterministic) {
  const fs::path& seq = synthetic_sequence();
  test::TempDir a;
  test::TempDir b;
  for (const auto* out : {&a, &b}) {
    const auto r = test::run_tool("snow_run", {"--dataloader", "native", seq.string(), "--output",
                                               out->path().string(), "--quiet", "--frames", "0:4"});
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  EXPECT_EQ(read_file(a.path() / "4dsg.json"), read_file(b.path() / "4dsg.json"));
  EXPECT_EQ(read_file(a.path() / "labels" / "000003.label"), read_file(b.path() / "labels" / "000003.label"));
}

TEST(SnowRun, KittiTrackingFramesRunAndValidate) {
  const fs::path data = test::data_root() / "kitti-tracking-2011_09_26";
  SNOW_REQUIRE_PATH(data / "training" / "calib" / "0000.txt");
  test::TempDir out;
  const auto r = test::run_tool("snow_run", {"--dataloader", "kitti_tracking", "--sequence", "0000",
                                             data.string(), "--config",
                                             (test::source_dir() / "configs" / "kitti.json").string(),
                                             "--output", out.path().string(), "--quiet"},
                                1800);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const FourDsg graph = read_fourdsg(out.path() / "4dsg.json");
  EXPECT_EQ(graph.frames.size(), 10U);
  EXPECT_GT(graph.objects.size(), 5U);
  auto loader = open_dataloader("kitti_tracking", data, "0000");
  EXPECT_EQ(read_poses_kitti(out.path() / "poses_kitti.txt").size(), loader->size());
  // Labels line up with the scans.
  const Frame f0 = loader->load(0);
  EXPECT_EQ(read_labels(out.path() / "labels" / "000000.label").size(), f0.cloud.size());
}

struct BadRun {
  const char* name;
  std::vector<std::string> args;  // {OUT} and {SEQ} are substituted
  const char* expect_in_message;
};

// The KITTI odometry release's sweeps are already motion-compensated: snow_run does not deskew
// them again unless the config names odometry.deskew; KITTI tracking (raw) sweeps are deskewed.
TEST(SnowRun, DeskewsOnlySweepsThatNeedIt) {
  const fs::path odometry = test::data_root() / "kitti-odometry";
  const fs::path tracking = test::data_root() / "kitti-tracking-2011_09_26";
  SNOW_REQUIRE_PATH(odometry / "sequences" / "00" / "calib.txt");
  SNOW_REQUIRE_PATH(tracking / "training" / "calib" / "0000.txt");
  const std::string config = (test::source_dir() / "configs" / "kitti.json").string();
  const auto deskew = [&](const std::string& loader, const fs::path& data, const std::string& seq,
                          std::vector<std::string> extra) {
    test::TempDir out;
    std::vector<std::string> args{"--dataloader", loader, "--sequence", seq, data.string(), "--config",
                                  config, "--frames", "0:2", "--output", out.path().string(), "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = test::run_tool("snow_run", args, 600);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    const auto report = nlohmann::json::parse(read_file(out.path() / "run_report.json"));
    return report["config"]["odometry"]["deskew"].get<bool>();
  };
  EXPECT_FALSE(deskew("kitti", odometry, "00", {}));
  EXPECT_TRUE(deskew("kitti", odometry, "00", {"--set", "odometry.deskew=true"}));
  EXPECT_TRUE(deskew("kitti_tracking", tracking, "0000", {}));
}

// Azimuth deskew times span one LiDAR revolution, which the dataloader reports: 0.05 s for the
// 20 Hz nuScenes sensor, whose keyframes are 0.5 s apart, with its phase (-0.025 s: nuScenes
// stamps the sweep's end). A config or --set that names a key wins.
TEST(SnowRun, SweepPeriodComesFromTheSequence) {
  const fs::path nuscenes = test::data_root() / "nuscenes-sample";
  SNOW_REQUIRE_PATH(nuscenes / "info.json");
  const auto sweep = [&](std::vector<std::string> extra) {
    test::TempDir out;
    std::vector<std::string> args{"--dataloader", "nuscenes_info", nuscenes.string(), "--output",
                                  out.path().string(), "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = test::run_tool("snow_run", args, 600);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    const auto report = nlohmann::json::parse(read_file(out.path() / "run_report.json"));
    return report["config"]["odometry"];
  };
  const auto from_sequence = sweep({});
  EXPECT_DOUBLE_EQ(from_sequence["sweep_period_s"].get<double>(), 0.05);
  EXPECT_DOUBLE_EQ(from_sequence["azimuth_zero_time_s"].get<double>(), -0.025);
  const auto named = sweep({"--set", "odometry.sweep_period_s=0.1", "--set", "odometry.azimuth_zero_time_s=0"});
  EXPECT_DOUBLE_EQ(named["sweep_period_s"].get<double>(), 0.1);
  EXPECT_DOUBLE_EQ(named["azimuth_zero_time_s"].get<double>(), 0.0);
  EXPECT_DOUBLE_EQ(from_sequence["vertical_correction_deg"].get<double>(), 0.0);  // not a KITTI HDL-64
}

// The KITTI HDL-64's 0.205 deg elevation correction comes from the sequence, as in snow_odometry,
// so snow_run without --config places KITTI frames with the same poses as snow_odometry.
TEST(SnowRun, KittiElevationCorrectionComesFromTheSequence) {
  const fs::path odometry = test::data_root() / "kitti-odometry";
  SNOW_REQUIRE_PATH(odometry / "sequences" / "00" / "calib.txt");
  test::TempDir out;
  const auto run = [&](const std::string& name, const std::string& frames, std::vector<std::string> extra) {
    std::vector<std::string> args{"--dataloader", "kitti", "--sequence", "00", odometry.string(), "--frames",
                                  frames, "--output", (out.path() / name).string(), "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    const auto r = test::run_tool("snow_run", args, 600);
    EXPECT_EQ(r.exit_code, 0) << r.err;
    return nlohmann::json::parse(read_file(out.path() / name / "run_report.json"))["config"]["odometry"];
  };
  EXPECT_DOUBLE_EQ(run("seq", "0:12", {})["vertical_correction_deg"].get<double>(), 0.205);
  EXPECT_DOUBLE_EQ(
      run("set", "0:1", {"--set", "odometry.vertical_correction_deg=0"})["vertical_correction_deg"].get<double>(), 0.0);
  const auto o = test::run_tool("snow_odometry", {"--dataloader", "kitti", "--sequence", "00", odometry.string(),
                                                  "--output", (out.path() / "odo.txt").string()},
                                600);
  ASSERT_EQ(o.exit_code, 0) << o.err;
  // Frames 0..11 are final once the start-up refinement (frame 10) has revised 0..10, and the
  // pipeline takes that revision over: the same text, line for line.
  std::istringstream odo(read_file(out.path() / "odo.txt"));
  std::istringstream mine(read_file(out.path() / "seq" / "poses_kitti.txt"));
  std::string a;
  std::string b;
  for (int i = 0; i < 12; ++i) {
    ASSERT_TRUE(std::getline(odo, a) && std::getline(mine, b)) << "frame " << i;
    EXPECT_EQ(a, b) << "frame " << i;
  }
  EXPECT_FALSE(std::getline(mine, b));
}

TEST(SnowRun, BadInputGivesNamedErrorAndNoGraph) {
  const fs::path& seq = synthetic_sequence();
  test::TempDir tmp;
  const fs::path bad_config = tmp.write("bad.json", R"({"cluster": {"hdbscan": {"min_cluster_sise": 5}}})");
  const fs::path typed_config = tmp.write("typed.json", R"({"segmentation": {"prompts": {"num_points": "four"}}})");
  const fs::path broken_json = tmp.write("broken.json", R"({"cluster": )");
  // A KITTI tracking layout whose calibration lacks P2.
  tmp.write("kt/training/calib/0000.txt", "P0: 1 0 0 0 0 1 0 0 0 0 1 0\nR0_rect: 1 0 0 0 1 0 0 0 1\n"
                                           "Tr_velo_to_cam: 1 0 0 0 0 1 0 0 0 0 1 0\n");
  tmp.write("kt/training/velodyne/0000/000000.bin", std::string(32, '\0'));
  const std::vector<BadRun> cases = {
      {"missing data folder", {"--dataloader", "kitti", "--sequence", "00", "/nonexistent/kitti"}, "/nonexistent/kitti"},
      {"unknown dataloader", {"--dataloader", "kittti", "{SEQ}"}, "kittti"},
      {"unknown config key", {"--dataloader", "native", "{SEQ}", "--config", bad_config.string()}, "min_cluster_sise"},
      {"wrong config type", {"--dataloader", "native", "{SEQ}", "--config", typed_config.string()}, "num_points"},
      {"corrupt config", {"--dataloader", "native", "{SEQ}", "--config", broken_json.string()}, "broken.json"},
      {"bad --set", {"--dataloader", "native", "{SEQ}", "--set", "tracker.window_size=-3"}, "window_size"},
      {"calibration without P2", {"--dataloader", "kitti_tracking", "--sequence", "0000", (tmp.path() / "kt").string()}, "P2"},
      {"frames out of range", {"--dataloader", "native", "{SEQ}", "--frames", "100:200"}, "frames"},
  };
  for (const auto& c : cases) {
    const fs::path out = tmp.path() / ("out_" + std::to_string(&c - cases.data()));
    std::vector<std::string> args;
    for (const auto& a : c.args) args.push_back(a == "{SEQ}" ? seq.string() : a);
    args.insert(args.end(), {"--output", out.string(), "--quiet"});
    const auto r = test::run_tool("snow_run", args);
    EXPECT_FALSE(r.signaled) << c.name;
    EXPECT_NE(r.exit_code, 0) << c.name;
    EXPECT_NE(r.err.find(c.expect_in_message), std::string::npos) << c.name << ": " << r.err;
    EXPECT_FALSE(fs::exists(out / "4dsg.json")) << c.name;
  }
}

// --prior-map: the pipeline localises in a fixed map, so the 4DSG and the poses are in the map's
// frame. The map here is this sequence's own odometry map moved 40 m (a map frame unrelated to
// the first LiDAR frame; translated only, because shape tokens and the H_hop check use
// world-axis extents, so a turned world frame changes which objects are kept); without
// --initial-pose the start, 43 m off, is found by the global relocalisation.
TEST(SnowRun, PriorMapPutsPosesAndGraphInTheMapFrame) {
  const fs::path& seq = synthetic_sequence();
  test::TempDir tmp;
  const auto odo = test::run_tool("snow_odometry", {"--dataloader", "native", seq.string(), "--output",
                                                    (tmp.path() / "odo.txt").string(), "--map",
                                                    (tmp.path() / "map.ply").string()});
  ASSERT_EQ(odo.exit_code, 0) << odo.err;
  Eigen::Isometry3d T_map_odo = Eigen::Isometry3d::Identity();
  T_map_odo.translation() = Eigen::Vector3d(40.0, -15.0, 0.0);
  PointCloud map = read_cloud(tmp.path() / "map.ply").cloud;
  for (auto& p : map.xyz) p = (T_map_odo * p.cast<double>()).cast<float>();
  write_cloud_ply(tmp.path() / "moved.ply", map);

  const fs::path plain = tmp.path() / "plain";
  const auto rp = test::run_tool("snow_run", {"--dataloader", "native", seq.string(), "--output", plain.string(), "--quiet"});
  ASSERT_EQ(rp.exit_code, 0) << rp.err;
  const fs::path loc = tmp.path() / "loc";
  const auto rl = test::run_tool("snow_run", {"--dataloader", "native", seq.string(), "--output", loc.string(),
                                              "--quiet", "--prior-map", (tmp.path() / "moved.ply").string()});
  ASSERT_EQ(rl.exit_code, 0) << rl.err;
  EXPECT_NE(rl.err.find("localisation: 12 localised, 0 outside the map, 0 lost of 12 frames (1 placed by global relocalisation)"),
            std::string::npos) << rl.err;
  const auto plain_poses = read_poses_kitti(plain / "poses_kitti.txt");
  const auto loc_poses = read_poses_kitti(loc / "poses_kitti.txt");
  ASSERT_EQ(loc_poses.size(), plain_poses.size());
  for (std::size_t i = 0; i < loc_poses.size(); ++i) {
    const Eigen::Isometry3d expected = T_map_odo * plain_poses[i];
    EXPECT_LT((loc_poses[i].translation() - expected.translation()).norm(), 0.1) << i;
    EXPECT_LT(Eigen::AngleAxisd(loc_poses[i].rotation().transpose() * expected.rotation()).angle(), 0.01) << i;
  }
  // The graph: its ego poses and objects in the map frame.
  const FourDsg pg = read_fourdsg(plain / "4dsg.json");
  const FourDsg lg = read_fourdsg(loc / "4dsg.json");
  EXPECT_EQ(pg.source.poses, "odometry");
  EXPECT_EQ(lg.source.poses, "prior_map");  // read back: the reader takes the value
  ASSERT_EQ(lg.frames.size(), pg.frames.size());
  for (std::size_t k = 0; k < lg.frames.size(); ++k) {
    const Eigen::Vector3d expected = T_map_odo * pg.frames[k].T_world_ego.translation();
    EXPECT_LT((lg.frames[k].T_world_ego.translation() - expected).norm(), 0.1) << k;
  }
  ASSERT_FALSE(lg.objects.empty());
  for (const auto& o : lg.objects) {
    // Each localised object has a counterpart of the plain run where the map frame puts it.
    const Eigen::Vector3d c = o.observations.back().centroid_world_m;
    double nearest = 1e9;
    for (const auto& q : pg.objects) {
      for (const auto& t : q.observations) {
        if (t.frame_index == o.observations.back().frame_index) {
          nearest = std::min(nearest, (c - T_map_odo * t.centroid_world_m).norm());
        }
      }
    }
    EXPECT_LT(nearest, 0.3) << "object " << o.id;
  }
  const auto report = nlohmann::json::parse(read_file(loc / "run_report.json"));
  EXPECT_EQ(report["localisation"]["localised"], 12);
  EXPECT_EQ(report["localisation"]["relocalised"], 1);
  EXPECT_EQ(report["per_frame"][0]["localisation"], "localised");
  EXPECT_FALSE(nlohmann::json::parse(read_file(plain / "run_report.json")).contains("localisation"));

  // Misuse and a map of another place: named errors, nothing written.
  SynthConfig other;
  other.preset = SynthPreset::kLoop;
  other.num_frames = 4;
  (void)generate_sequence(other, tmp.path() / "loop");
  ASSERT_EQ(test::run_tool("snow_odometry", {"--dataloader", "native", (tmp.path() / "loop").string(), "--output",
                                             (tmp.path() / "loop.txt").string(), "--map",
                                             (tmp.path() / "loop.ply").string()})
                .exit_code,
            0);
  struct Case {
    const char* name;
    std::vector<std::string> args;
    int exit_code;
    const char* message;
  };
  const std::vector<Case> cases = {
      {"slam", {"--prior-map", (tmp.path() / "moved.ply").string(), "--set", "pose_source=slam"}, 3, "pose_source"},
      {"no map", {"--initial-pose", "0 0 0 0 0 0"}, 2, "--prior-map"},
      {"bad pose", {"--prior-map", (tmp.path() / "moved.ply").string(), "--initial-pose", "1 2 x"}, 2, "'x'"},
      {"missing map", {"--prior-map", (tmp.path() / "none.ply").string()}, 3, "none.ply"},
      {"another place", {"--prior-map", (tmp.path() / "loop.ply").string(), "--frames", "0:4"}, 4, "no frame was localised"},
  };
  for (const auto& c : cases) {
    const fs::path out = tmp.path() / ("bad_" + std::string(c.name));
    std::vector<std::string> args = {"--dataloader", "native", seq.string(), "--output", out.string(), "--quiet"};
    args.insert(args.end(), c.args.begin(), c.args.end());
    const auto r = test::run_tool("snow_run", args);
    EXPECT_EQ(r.exit_code, c.exit_code) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(c.message), std::string::npos) << c.name << ": " << r.err;
    EXPECT_FALSE(fs::exists(out / "4dsg.json")) << c.name;
    EXPECT_FALSE(fs::exists(out / "poses_kitti.txt")) << c.name;
  }
}

// Ctrl-C mid-run: snow_run stops after the frame in flight, writes a valid 4DSG of the frames it
// finished, reports the interruption, and exits with 130.
TEST(SnowRun, InterruptKeepsFinishedOutputsValid) {
  const fs::path& seq = synthetic_sequence();
  test::TempDir out;
  const std::string exe = (test::bin_dir() / "snow_run").string();
  const std::vector<std::string> args = {exe, "--dataloader", "native", seq.string(), "--output",
                                         out.path().string(), "--quiet"};
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    execv(exe.c_str(), argv.data());
    _exit(127);
  }
  // Wait until two frames are finished (their label files exist), then interrupt.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::minutes(5);
  const fs::path second = out.path() / "labels" / "000001.label";
  int status = 0;
  bool exited_early = false;
  while (!fs::exists(second) && std::chrono::steady_clock::now() < deadline) {
    if (waitpid(pid, &status, WNOHANG) == pid) {
      exited_early = true;
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_FALSE(exited_early) << "snow_run finished before it could be interrupted";
  ASSERT_TRUE(fs::exists(second));
  ASSERT_EQ(kill(pid, SIGINT), 0);
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status)) << "snow_run died from a signal";
  EXPECT_EQ(WEXITSTATUS(status), 130);

  const auto report = nlohmann::json::parse(read_file(out.path() / "run_report.json"));
  EXPECT_TRUE(report["interrupted"].get<bool>());
  const auto processed = report["frames_processed"].get<std::size_t>();
  EXPECT_GE(processed, 2U);
  EXPECT_LT(processed, 12U);
  const FourDsg graph = read_fourdsg(out.path() / "4dsg.json");  // parses and validates
  EXPECT_EQ(graph.frames.size(), std::min<std::size_t>(processed, 10));
  EXPECT_EQ(read_poses_kitti(out.path() / "poses_kitti.txt").size(), processed);
  for (std::size_t f = 0; f < processed; ++f) {
    EXPECT_TRUE(fs::exists(out.path() / "labels" / frame_name(f, ".label"))) << f;
  }
  EXPECT_FALSE(fs::exists(out.path() / "labels" / frame_name(processed, ".label")));
  // No temporary files of the atomic writes are left behind.
  for (const auto& entry : fs::recursive_directory_iterator(out.path())) {
    EXPECT_EQ(entry.path().filename().string().find(".tmp"), std::string::npos) << entry.path();
  }
}

}  // namespace
}  // namespace snow
