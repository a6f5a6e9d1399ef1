// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Pipeline::process end to end on hand-made frames (LiDAR-only objects: `lidar_only_objects`), and
// on KITTI odometry frame 0 (no camera images) against its SemanticKITTI car instances.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <gmock/gmock.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "snow/atomic_file.hpp"
#include "snow/config_io.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/pipeline.hpp"
#include "snow/synth.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {

using ::testing::HasSubstr;

/// Box-shaped objects standing on a flat road, sampled like a dense LiDAR would see them.
struct BoxScene {
  Frame frame;
  std::vector<std::vector<std::uint32_t>> box_points;  ///< point indices of each box, ascending
};

/// A road at z = -1.73 m (sensor height) over ±25 m, and car-sized boxes (4 x 1.8 x 1.5 m, 0.3 m above
/// the road like a car body over its wheels) at `centres_xy`: their top and the sides that face the sensor, sampled every 0.1 m.
BoxScene box_scene(const std::vector<Eigen::Vector2f>& centres_xy) {
  BoxScene s;
  s.frame.index = 0;
  s.frame.stamp_s = 0;
  s.frame.T_world_lidar_gt = Eigen::Isometry3d::Identity();
  constexpr float kGround = -1.73F;
  for (float x = -25.F; x <= 25.F; x += 0.25F) {
    for (float y = -25.F; y <= 25.F; y += 0.25F) s.frame.cloud.xyz.emplace_back(x, y, kGround);
  }
  const Eigen::Vector3f h = Eigen::Vector3f(4.0F, 1.8F, 1.5F) / 2;
  for (const Eigen::Vector2f& c : centres_xy) {
    std::vector<std::uint32_t> idx;
    const auto add = [&](float x, float y, float z) {
      idx.push_back(static_cast<std::uint32_t>(s.frame.cloud.xyz.size()));
      s.frame.cloud.xyz.emplace_back(c.x() + x, c.y() + y, kGround + 0.3F + h.z() + z);
    };
    for (float z = -h.z(); z <= h.z(); z += 0.1F) {
      for (float x = -h.x(); x <= h.x(); x += 0.1F) add(x, c.y() > 0 ? -h.y() : h.y(), z);  // side facing y = 0
      for (float y = -h.y(); y <= h.y(); y += 0.1F) add(c.x() > 0 ? -h.x() : h.x(), y, z);  // end facing x = 0
    }
    for (float x = -h.x(); x <= h.x(); x += 0.1F) {
      for (float y = -h.y(); y <= h.y(); y += 0.1F) add(x, y, h.z());
    }
    s.box_points.push_back(std::move(idx));
  }
  return s;
}

/// A camera at the LiDAR origin looking along +x (640 x 480, f = 400 px).
PinholeCamera front_camera() {
  PinholeCamera cam;
  cam.name = "front";
  cam.width_px = 640;
  cam.height_px = 480;
  cam.fx = cam.fy = 400;
  cam.cx = 320;
  cam.cy = 240;
  Eigen::Matrix3d R_lidar_camera;  // camera x right = -y, y down = -z, z forward = +x
  R_lidar_camera << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  cam.T_lidar_camera.linear() = R_lidar_camera;
  return cam;
}

/// Grey image with every box the camera sees painted red (the convex hull of its projection).
cv::Mat3b render_boxes(const BoxScene& s, const PinholeCamera& cam) {
  cv::Mat3b img(cam.height_px, cam.width_px, cv::Vec3b(120, 120, 120));
  for (const auto& box : s.box_points) {
    std::vector<cv::Point> px;
    for (const std::uint32_t i : box) {
      const auto uv = project(cam, cam.T_camera_lidar() * s.frame.cloud.xyz[i].cast<double>());
      if (uv && in_image(cam, *uv)) px.emplace_back(static_cast<int>(uv->x()), static_cast<int>(uv->y()));
    }
    if (px.size() < 3) continue;
    std::vector<cv::Point> hull;
    cv::convexHull(px, hull);
    cv::fillConvexPoly(img, hull, cv::Scalar(30, 30, 200));
  }
  return img;
}

PipelineConfig config_with(LidarOnlyObjects mode) {
  PipelineConfig c;
  c.pose_source = PoseSource::kGroundTruth;
  c.lidar_only_objects = mode;
  return c;
}

/// Point IoU of an object's labels with a point set.
double point_iou(const std::vector<std::uint32_t>& labels, std::uint32_t id, const std::vector<std::uint32_t>& pts) {
  std::size_t inter = 0;
  for (const std::uint32_t i : pts) inter += (labels[i] >> 16U) == id ? 1 : 0;
  const std::size_t est = static_cast<std::size_t>(
      std::count_if(labels.begin(), labels.end(), [id](std::uint32_t l) { return (l >> 16U) == id; }));
  return static_cast<double>(inter) / static_cast<double>(est + pts.size() - inter);
}

/// For each box, the best point IoU of any object of `r` with it.
std::vector<double> best_ious(const BoxScene& s, const FrameResult& r) {
  std::vector<double> best;
  for (const auto& box : s.box_points) {
    double b = 0;
    for (const ObjectId id : r.object_ids) b = std::max(b, point_iou(r.instance_labels, id, box));
    best.push_back(b);
  }
  return best;
}

const std::vector<Eigen::Vector2f> kBoxes{{12.F, 0.F}, {-12.F, 3.F}, {0.F, -12.F}, {3.F, 14.F}};

TEST(LidarOnlyObjects, ConfigParsesValidatesAndRoundTrips) {
  EXPECT_EQ(PipelineConfig{}.lidar_only_objects, LidarOnlyObjects::kAuto);
  EXPECT_EQ(pipeline_config_from_json(R"({"lidar_only_objects": "on"})", "cfg.json").lidar_only_objects,
            LidarOnlyObjects::kOn);
  EXPECT_EQ(pipeline_config_from_json("{}", "cfg.json", {"lidar_only_objects=off"}).lidar_only_objects,
            LidarOnlyObjects::kOff);
  for (const char* bad : {R"({"lidar_only_objects": "sometimes"})", R"({"lidar_only_objects": true})"}) {
    try {
      (void)pipeline_config_from_json(bad, "cfg.json");
      ADD_FAILURE() << "accepted " << bad;
    } catch (const ConfigError& e) {
      EXPECT_THAT(e.what(), HasSubstr("cfg.json"));
      EXPECT_THAT(e.what(), HasSubstr("lidar_only_objects"));
    }
  }
  EXPECT_THAT([] {
    try {
      (void)pipeline_config_from_json(R"({"lidar_only_objects": "sometimes"})", "cfg.json");
    } catch (const ConfigError& e) {
      return std::string(e.what());
    }
    return std::string();
  }(), HasSubstr("\"sometimes\""));
  for (const LidarOnlyObjects m : {LidarOnlyObjects::kOff, LidarOnlyObjects::kOn, LidarOnlyObjects::kAuto}) {
    PipelineConfig c;
    c.lidar_only_objects = m;
    EXPECT_EQ(pipeline_config_from_json(pipeline_config_to_json(c), "dump").lidar_only_objects, m);
  }
}

// No camera image at all: with auto or on every box is an object (its whole cluster, no views);
// with off (SNOW as published) there is none.
TEST(LidarOnlyObjects, FrameWithoutCamerasFindsTheBoxesUnlessOff) {
  const BoxScene s = box_scene(kBoxes);
  SequenceInfo info;
  info.name = "boxes";
  for (const LidarOnlyObjects mode : {LidarOnlyObjects::kAuto, LidarOnlyObjects::kOn, LidarOnlyObjects::kOff}) {
    SCOPED_TRACE(static_cast<int>(mode));
    Pipeline pipeline(info, config_with(mode));
    const FrameResult r = pipeline.process(s.frame);
    EXPECT_EQ(r.num_prompts, 0U);
    if (mode == LidarOnlyObjects::kOff) {
      EXPECT_FALSE(r.lidar_only_objects);
      EXPECT_TRUE(r.object_ids.empty());
      EXPECT_TRUE(pipeline.scene_graph().objects.empty());
      continue;
    }
    EXPECT_TRUE(r.lidar_only_objects);
    EXPECT_EQ(r.num_candidate_points, s.frame.cloud.size());
    ASSERT_EQ(r.object_ids.size(), kBoxes.size());  // the boxes and nothing else (the road is ground)
    EXPECT_EQ(r.num_objects_without_views, kBoxes.size());
    for (const double iou : best_ious(s, r)) EXPECT_GT(iou, 0.95);
    // The 4DSG holds them without views, with their geometry, and survives a write/read.
    const FourDsg graph = pipeline.scene_graph();
    ASSERT_EQ(graph.objects.size(), kBoxes.size());
    for (const auto& track : graph.objects) {
      ASSERT_EQ(track.observations.size(), 1U);
      const StepToken& t = track.observations[0];
      EXPECT_TRUE(t.views.empty());
      EXPECT_TRUE(t.colour_histogram.empty());
      double d = 1e9;  // to the nearest box's point centroid
      for (const auto& box : s.box_points) {
        Eigen::Vector3d mean = Eigen::Vector3d::Zero();
        for (const std::uint32_t i : box) mean += s.frame.cloud.xyz[i].cast<double>();
        d = std::min(d, (mean / static_cast<double>(box.size()) - t.centroid_world_m).norm());
      }
      EXPECT_LT(d, 0.05);
      EXPECT_NEAR(t.shape.extent_m().z(), 1.5, 0.05);
    }
    const FourDsg back = fourdsg_from_json(to_json(graph));
    EXPECT_EQ(to_json(back), to_json(graph));
  }
}

// With a camera image the default (auto) is SNOW as published, output for output; on adds the
// boxes the camera cannot see as objects without views and keeps the seen box's view.
TEST(LidarOnlyObjects, FrameWithCameraIsUnchangedUnderAutoAndOnAddsUnseenBoxes) {
  BoxScene s = box_scene(kBoxes);
  SequenceInfo info;
  info.name = "boxes";
  info.cameras.push_back(front_camera());
  s.frame.images.push_back({"front", render_boxes(s, info.cameras[0]), 0.0});

  const auto run = [&](LidarOnlyObjects mode) {
    Pipeline pipeline(info, config_with(mode));
    FrameResult r = pipeline.process(s.frame);
    return std::pair{std::move(r), to_json(pipeline.scene_graph())};
  };
  const auto [off, off_json] = run(LidarOnlyObjects::kOff);
  const auto [automatic, auto_json] = run(LidarOnlyObjects::kAuto);
  const auto [on, on_json] = run(LidarOnlyObjects::kOn);

  // Only the box in front (index 0) is in the image: SNOW finds it through its mask (with some road
  // in its mask) and nothing else.
  ASSERT_FALSE(off.object_ids.empty());
  EXPECT_EQ(off.num_objects_without_views, 0U);
  const std::vector<double> off_iou = best_ious(s, off);
  EXPECT_GT(off_iou[0], 0.3);
  for (std::size_t k = 1; k < kBoxes.size(); ++k) EXPECT_EQ(off_iou[k], 0.0) << "box " << k;
  EXPECT_FALSE(automatic.lidar_only_objects);
  EXPECT_EQ(automatic.instance_labels, off.instance_labels);
  EXPECT_EQ(automatic.object_ids, off.object_ids);
  EXPECT_EQ(automatic.num_candidate_points, off.num_candidate_points);
  EXPECT_EQ(automatic.num_clusters, off.num_clusters);
  EXPECT_EQ(automatic.num_prompts, off.num_prompts);
  EXPECT_EQ(auto_json, off_json);

  // on: the three boxes no camera sees are whole objects without views; objects with views are
  // all in the image (in front of the camera).
  EXPECT_TRUE(on.lidar_only_objects);
  EXPECT_GT(on.num_candidate_points, off.num_candidate_points);
  EXPECT_EQ(on.num_objects_without_views, kBoxes.size() - 1);
  const std::vector<double> on_iou = best_ious(s, on);
  EXPECT_GT(on_iou[0], 0.3);
  for (std::size_t k = 1; k < kBoxes.size(); ++k) EXPECT_GT(on_iou[k], 0.95) << "box " << k;
  const FourDsg graph = fourdsg_from_json(on_json);
  std::size_t with_views = 0;
  for (const auto& track : graph.objects) {
    const StepToken& t = track.observations.at(0);
    if (t.views.empty()) {
      EXPECT_LT(t.centroid_world_m.x(), 6.0);  // an unseen box
      continue;
    }
    ++with_views;
    EXPECT_EQ(t.views[0].camera, "front");
    EXPECT_GT(t.centroid_world_m.x(), 9.0);  // the box in front
  }
  EXPECT_EQ(with_views, off.object_ids.size());
}

// KITTI odometry 00 frame 0 has no camera images; its SemanticKITTI labels mark 13 cars (class 10).
// With configs/kitti.json (lidar_only_objects auto) the objects are LiDAR clusters alone; a labelled
// car of >= 50 points is recovered when some object's points overlap it with IoU > 0.5.
// Measured: all 10 such cars recovered (best IoU 0.72-0.99); 98 objects in all, by the class of most
// of their points: vegetation 30, unlabelled 28, car 12, building 9, trunk 7,
// other-object 5, sidewalk 2, other-structure 2, terrain, pole and the moving motorcyclist 1 each
// (docs/benchmarks.md). The bound leaves one car of margin.
TEST(LidarOnlyObjects, KittiOdometryFrame0RecoversLabelledCars) {
  const std::filesystem::path root = test::data_root() / "kitti-odometry";
  const std::filesystem::path label_file = root / "sequences" / "00" / "labels" / "000000.label";
  SNOW_REQUIRE_PATH(label_file);
  SNOW_REQUIRE_PATH(root / "sequences" / "00" / "velodyne" / "000000.bin");
  const PipelineConfig config = load_pipeline_config(test::source_dir() / "configs" / "kitti.json");
  ASSERT_EQ(config.lidar_only_objects, LidarOnlyObjects::kAuto);
  auto loader = open_dataloader("kitti", root, "00");
  const Frame frame = loader->load(0);
  ASSERT_TRUE(frame.images.empty());
  Pipeline pipeline(loader->info(), config);
  const FrameResult r = pipeline.process(frame);
  EXPECT_TRUE(r.lidar_only_objects);
  EXPECT_EQ(r.num_objects_without_views, r.object_ids.size());

  const std::vector<std::uint32_t> gt = read_labels(label_file);
  ASSERT_EQ(gt.size(), frame.cloud.size());
  std::map<std::uint32_t, std::vector<std::uint32_t>> cars;  // instance -> points
  for (std::uint32_t i = 0; i < gt.size(); ++i) {
    if ((gt[i] & 0xFFFFU) == 10U) cars[gt[i] >> 16U].push_back(i);
  }
  EXPECT_EQ(cars.size(), 13U);
  std::map<std::uint32_t, std::size_t> object_size;
  std::map<std::pair<std::uint32_t, std::uint32_t>, std::size_t> overlap;  // (object, car) -> points
  for (std::uint32_t i = 0; i < gt.size(); ++i) {
    const std::uint32_t id = r.instance_labels[i] >> 16U;
    if (id == 0) continue;
    ++object_size[id];
    if ((gt[i] & 0xFFFFU) == 10U) ++overlap[{id, gt[i] >> 16U}];
  }
  int total = 0;
  int recovered = 0;
  for (const auto& [car, pts] : cars) {
    if (pts.size() < 50) continue;
    ++total;
    double best = 0;
    for (const auto& [key, n] : overlap) {
      if (key.second != car) continue;
      best = std::max(best, static_cast<double>(n) /
                                static_cast<double>(object_size[key.first] + pts.size() - n));
    }
    recovered += best > 0.5 ? 1 : 0;
  }
  // Composition of the objects by the SemanticKITTI class of most of their points.
  std::map<std::uint32_t, std::map<std::uint32_t, std::size_t>> classes;  // object -> class -> points
  for (std::uint32_t i = 0; i < gt.size(); ++i) {
    if (const std::uint32_t id = r.instance_labels[i] >> 16U) ++classes[id][gt[i] & 0xFFFFU];
  }
  std::map<std::uint32_t, int> composition;
  for (const auto& [id, counts] : classes) {
    ++composition[std::max_element(counts.begin(), counts.end(), [](const auto& a, const auto& b) {
                    return a.second < b.second;
                  })->first];
  }
  std::string summary;
  for (const auto& [cls, n] : composition) summary += " " + std::to_string(cls) + ":" + std::to_string(n);
  RecordProperty("cars_recovered", std::to_string(recovered) + "/" + std::to_string(total));
  RecordProperty("composition", summary);
  std::printf("KITTI 00/000000 LiDAR-only: %d of %d cars (>= 50 points) recovered; %zu objects by class:%s\n",
              recovered, total, r.object_ids.size(), summary.c_str());
  ASSERT_EQ(total, 10);
  EXPECT_GE(recovered, 9) << "of " << total;
}

// snow_run on a sequence without cameras (the synthetic sequence's manifest with its cameras
// removed): one stderr line says so even with --quiet, the run report records the effective mode,
// and the objects (no views) are the ground-truth instances (snow_eval tracking, which counts all
// points in the frames the run report marks as LiDAR-only).
TEST(LidarOnlyObjects, SnowRunOnACameraLessSequenceSaysSoAndFindsObjects) {
  test::TempDir tmp;
  const std::filesystem::path seq = tmp.path() / "seq";
  SynthConfig synth;
  synth.num_frames = 4;
  (void)generate_sequence(synth, seq);
  nlohmann::json manifest = nlohmann::json::parse(read_file(seq / "sequence.json"));
  manifest["cameras"] = nlohmann::json::array();
  for (auto& f : manifest["frames"]) f.erase("images");
  const std::filesystem::path nocam = tmp.write("seq/nocam.json", manifest.dump());
  const auto run = [&](const std::string& data, const std::string& out, std::vector<std::string> extra) {
    std::vector<std::string> args{"--dataloader", "native", data, "--output", (tmp.path() / out).string(), "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    return test::run_tool("snow_run", args, 300);
  };
  const auto report_of = [&](const std::string& out) {
    return nlohmann::json::parse(read_file(tmp.path() / out / "run_report.json"));
  };

  const auto on = run(nocam.string(), "auto", {});
  ASSERT_EQ(on.exit_code, 0) << on.err;
  EXPECT_EQ(on.err, "snow_run: synthetic-urban has no camera images (frame 0): objects come from LiDAR "
                    "clusters alone (lidar_only_objects auto)\n");
  nlohmann::json report = report_of("auto");
  EXPECT_EQ(report["lidar_only_objects"]["config"], "auto");
  EXPECT_EQ(report["lidar_only_objects"]["effective"], "on");
  EXPECT_EQ(report["lidar_only_objects"]["frames"], 4);
  EXPECT_GT(report["counts"]["objects"].get<int>(), 20);
  EXPECT_EQ(report["counts"]["objects_without_views"], report["counts"]["objects"]);
  const FourDsg graph = read_fourdsg(tmp.path() / "auto" / "4dsg.json");
  ASSERT_FALSE(graph.objects.empty());
  for (const auto& track : graph.objects) {
    for (const auto& obs : track.observations) EXPECT_TRUE(obs.views.empty());
  }
  EXPECT_TRUE(std::filesystem::exists(tmp.path() / "auto" / "prompt.txt"));
  EXPECT_TRUE(std::filesystem::exists(tmp.path() / "auto" / "viz" / "bev.png"));
  // Scored against the sequence's ground truth on all points (no camera sees any). Measured on
  // these 4 frames: IDF1 0.879, MOTA 0.779, 0 ID switches, mean point IoU 0.920.
  const std::filesystem::path metrics = tmp.path() / "tracking.json";
  const auto e = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run",
                                              (tmp.path() / "auto").string(), "--json", metrics.string()});
  ASSERT_EQ(e.exit_code, 0) << e.err;
  EXPECT_THAT(e.out, HasSubstr("4 frames, all points, match"));
  const auto m = nlohmann::json::parse(read_file(metrics));
  EXPECT_EQ(m["points"], "all");
  EXPECT_EQ(m["all_point_frames"], nlohmann::json::parse("[0, 1, 2, 3]"));
  EXPECT_GT(m["gt_detections"].get<int>(), 40);
  EXPECT_GE(m["idf1"].get<double>(), 0.85) << e.out;
  EXPECT_GE(m["mota"].get<double>(), 0.75) << e.out;
  EXPECT_GE(m["mean_iou"].get<double>(), 0.9) << e.out;
  // Counting only the points the original sequence's camera sees ignores the instances outside its
  // field of view, which the LiDAR-only run did find.
  const auto cam_only = test::run_tool("snow_eval", {"tracking", "--sequence", seq.string(), "--run",
                                                     (tmp.path() / "auto").string(), "--points", "camera",
                                                     "--json", metrics.string()});
  ASSERT_EQ(cam_only.exit_code, 0) << cam_only.err;
  const auto m_cam = nlohmann::json::parse(read_file(metrics));
  EXPECT_EQ(m_cam["points"], "seen by a camera");
  EXPECT_LT(m_cam["gt_detections"].get<int>(), m["gt_detections"].get<int>() * 3 / 4)
      << m_cam["gt_detections"] << " vs " << m["gt_detections"];

  const auto off = run(nocam.string(), "off", {"--set", "lidar_only_objects=off"});
  ASSERT_EQ(off.exit_code, 0) << off.err;
  EXPECT_THAT(off.err, HasSubstr("no camera images (frame 0): lidar_only_objects is off, so there will be no objects"));
  report = report_of("off");
  EXPECT_EQ(report["lidar_only_objects"]["effective"], "off");
  EXPECT_EQ(report["counts"]["objects"], 0);
  EXPECT_TRUE(read_fourdsg(tmp.path() / "off" / "4dsg.json").objects.empty());

  // The same sequence with its camera: no such line, and auto is off there.
  const auto cam = run(seq.string(), "camera", {"--frames", "0:1"});
  ASSERT_EQ(cam.exit_code, 0) << cam.err;
  EXPECT_EQ(cam.err, "");
  EXPECT_EQ(report_of("camera")["lidar_only_objects"]["effective"], "off");
}

}  // namespace
}  // namespace snow
