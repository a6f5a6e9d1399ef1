// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// snow::evaluate_boxes (objects against 3D box annotations) on hand-built boxes and labels with
// exact expected counts and IoUs, the info-file reader, and `snow_run` + `snow_eval boxes` end to
// end on the nuScenes sample (nuScenes v1.0-mini, CC BY-NC-SA 4.0; skipped when absent).
#include <cmath>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "snow/box_eval.hpp"
#include "snow/error.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {
namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;

constexpr std::uint32_t kCam0 = 1U;
constexpr std::uint32_t kCam1 = 2U;

/// Builds a frame point by point.
struct FrameBuilder {
  BoxEvalFrame f;
  void add(float x, float y, float z, std::uint32_t object, std::uint32_t cameras = kCam0) {
    f.xyz.emplace_back(x, y, z);
    f.labels.push_back(object << 16U);
    f.camera_mask.push_back(cameras);
  }
};

AnnotatedBox make_box(Eigen::Vector3d c, Eigen::Vector3d size, double yaw, int class_id, std::string name,
                      bool care = true) {
  AnnotatedBox a;
  a.box.center_m = c;
  a.box.size_m = size;
  a.box.yaw_rad = yaw;
  a.class_id = class_id;
  a.class_name = std::move(name);
  a.care = care;
  return a;
}

TEST(OrientedBox, ContainsRespectsYawAndCentreZ) {
  OrientedBox b;
  b.center_m = Eigen::Vector3d(0, 10, 1);
  b.size_m = Eigen::Vector3d(4, 1, 2);
  b.yaw_rad = std::numbers::pi / 2;  // length along +y
  EXPECT_TRUE(b.contains({0, 11.9, 1}));
  EXPECT_TRUE(b.contains({0.45, 8.1, 0.05}));  // z is the centre: the bottom is at 0
  EXPECT_FALSE(b.contains({1.8, 10, 1}));      // along x only the width (1 m) counts
  EXPECT_FALSE(b.contains({0, 10, -0.05}));
  EXPECT_FALSE(b.contains({0, 12.1, 1}));
}

// A: car, matched by object 1 (8 shared, 2 more box points, 2 more object points: IoU 8/12), seen by
// two cameras. B: pedestrian along +y (yaw 90°), split between object 2 (6 inside, 7 outside:
// IoU 6/19) and object 5 (6 inside: IoU 6/12 = 0.5, not above 0.5): unmatched. C: don't-care
// barrier fully covered by object 4. D: car with 3 of 5 points seen (< min_points 5): don't-care,
// covered by object 6. Object 3 lies in no box; object 7 has only unseen points.
BoxEvalFrame scene() {
  FrameBuilder b;
  b.f.frame = 4;
  b.f.boxes = {make_box({10, 0, 0}, {4, 2, 2}, 0.0, 0, "car"),
               make_box({0, 10, 0}, {4, 1, 2}, std::numbers::pi / 2, 7, "pedestrian"),
               make_box({-10, 0, 0}, {1, 1, 1}, 0.3, 9, "barrier", false),
               make_box({0, -10, 0}, {2, 2, 2}, 0.0, 0, "car")};
  for (int k = 0; k < 10; ++k) {
    b.add(9.0F + 0.2F * static_cast<float>(k), 0, 0, k < 8 ? 1 : 0, k < 5 ? kCam0 : kCam1);
  }
  b.add(13.0F, 0, 0, 1);
  b.add(13.2F, 0, 0, 1);
  for (int k = 0; k < 12; ++k) b.add(0, 8.5F + 0.25F * static_cast<float>(k), 0, k < 6 ? 2 : 5);
  for (int k = 0; k < 7; ++k) b.add(1.8F, 9.0F + 0.2F * static_cast<float>(k), 0, 2);
  for (int k = 0; k < 6; ++k) b.add(-10, -0.4F + 0.16F * static_cast<float>(k), 0, 4);
  for (int k = 0; k < 5; ++k) b.add(0, -10.5F + 0.2F * static_cast<float>(k), 0, 6, k < 3 ? kCam0 : 0U);
  for (int k = 0; k < 5; ++k) b.add(50, 50 + 0.1F * static_cast<float>(k), 0, 3, kCam0 | kCam1);
  b.add(60, 0, 0, 7, 0U);
  b.f.object_cameras = {{1, 2}, {2, 1}, {3, 2}, {7, 3}};
  return b.f;
}

TEST(EvaluateBoxes, HandBuiltSceneGivesExactCounts) {
  const std::vector<BoxEvalFrame> frames{scene()};
  BoxEvalConfig config;
  config.min_points = 5;
  const BoxEvalResult r = evaluate_boxes(frames, config);

  ASSERT_EQ(r.boxes.size(), 4U);
  const BoxScore& a = r.boxes[0];
  EXPECT_EQ(a.frame, 4U);
  EXPECT_TRUE(a.care);
  EXPECT_EQ(a.points, 10U);
  EXPECT_EQ(a.counted_points, 10U);
  EXPECT_EQ(a.cameras, 2U);
  EXPECT_EQ(a.objects, 1U);
  EXPECT_EQ(a.best_object, 1U);
  EXPECT_DOUBLE_EQ(a.best_iou, 8.0 / 12.0);
  EXPECT_TRUE(a.matched);

  const BoxScore& b = r.boxes[1];
  EXPECT_TRUE(b.care);
  EXPECT_EQ(b.points, 12U);
  EXPECT_EQ(b.cameras, 1U);
  EXPECT_EQ(b.objects, 2U);
  EXPECT_EQ(b.best_object, 5U);
  EXPECT_DOUBLE_EQ(b.best_iou, 0.5);
  EXPECT_EQ(b.best_object_boxes, 1U);
  EXPECT_FALSE(b.matched);

  EXPECT_FALSE(r.boxes[2].care);
  EXPECT_TRUE(r.boxes[2].matched);
  EXPECT_DOUBLE_EQ(r.boxes[2].best_iou, 1.0);
  const BoxScore& d = r.boxes[3];
  EXPECT_FALSE(d.care);
  EXPECT_EQ(d.points, 5U);
  EXPECT_EQ(d.counted_points, 3U);

  EXPECT_EQ(r.care_boxes, 2U);
  EXPECT_EQ(r.matched_boxes, 1U);
  EXPECT_DOUBLE_EQ(r.recall, 0.5);
  EXPECT_DOUBLE_EQ(r.mean_iou, 8.0 / 12.0);
  ASSERT_EQ(r.per_class.size(), 2U);
  EXPECT_EQ(r.per_class[0].name, "car");
  EXPECT_EQ(r.per_class[0].boxes, 1U);
  EXPECT_EQ(r.per_class[0].matched, 1U);
  EXPECT_DOUBLE_EQ(r.per_class[0].recall, 1.0);
  EXPECT_EQ(r.per_class[1].name, "pedestrian");
  EXPECT_EQ(r.per_class[1].boxes, 1U);
  EXPECT_EQ(r.per_class[1].matched, 0U);

  EXPECT_EQ(r.objects.objects, 6U);  // 1..6; object 7 has no counted point
  EXPECT_EQ(r.objects.matched, 1U);
  EXPECT_EQ(r.objects.matched_dont_care, 2U);
  EXPECT_EQ(r.objects.unmatched, 3U);
  EXPECT_EQ(r.objects.fragments, 2U);
  EXPECT_EQ(r.objects.fragments_mostly_inside, 1U);  // object 5; object 2 is mostly outside
  EXPECT_EQ(r.objects.unannotated, 1U);

  EXPECT_TRUE(r.cross_camera.objects_known);
  EXPECT_EQ(r.cross_camera.objects_multi_camera, 2U);  // objects 1 and 3 (7 has no counted point)
  EXPECT_EQ(r.cross_camera.objects_multi_camera_matched, 1U);
  EXPECT_EQ(r.cross_camera.boxes_multi_camera, 1U);
  EXPECT_EQ(r.cross_camera.boxes_multi_camera_matched, 1U);
  EXPECT_THAT(r.report(), HasSubstr("recall 0.500 (1/2)"));
  EXPECT_THAT(r.report(), HasSubstr("missed: frame 4 box 1 (pedestrian, 12 points): 2 object(s) on it, best object 5 IoU 0.500"));
}

TEST(EvaluateBoxes, MinPointsDecidesCareAndUnseenPointsDoNotCount) {
  std::vector<BoxEvalFrame> frames{scene()};
  BoxEvalConfig config;
  config.min_points = 3;  // box D (3 seen points) now counts, and object 6 matches it
  BoxEvalResult r = evaluate_boxes(frames, config);
  EXPECT_EQ(r.care_boxes, 3U);
  EXPECT_EQ(r.matched_boxes, 2U);
  EXPECT_TRUE(r.boxes[3].care);
  EXPECT_EQ(r.per_class[0].boxes, 2U);
  EXPECT_EQ(r.objects.matched, 2U);
  EXPECT_EQ(r.objects.matched_dont_care, 1U);

  config.min_points = 11;  // only B (12 points) is left
  r = evaluate_boxes(frames, config);
  EXPECT_EQ(r.care_boxes, 1U);
  EXPECT_EQ(r.matched_boxes, 0U);
  EXPECT_EQ(r.objects.matched, 0U);
  EXPECT_EQ(r.objects.matched_dont_care, 3U);  // objects 1, 4, 6 on don't-care boxes

  // Without camera masks every point counts (D's 5 points), and no box has camera figures.
  frames[0].camera_mask.clear();
  frames[0].object_cameras.clear();
  config.min_points = 5;
  r = evaluate_boxes(frames, config);
  EXPECT_EQ(r.boxes[3].counted_points, 5U);
  EXPECT_TRUE(r.boxes[3].care);
  EXPECT_EQ(r.boxes[0].cameras, 0U);
  EXPECT_FALSE(r.cross_camera.objects_known);
  EXPECT_EQ(r.objects.objects, 7U);
}

TEST(EvaluateBoxes, PointInOverlappingBoxesGoesToTheNearestCentre) {
  FrameBuilder b;
  b.f.boxes = {make_box({0, 0, 0}, {4, 4, 4}, 0.0, 0, "car"), make_box({1.5, 0, 0}, {1, 1, 1}, 0.0, 7, "pedestrian")};
  b.add(1.4F, 0, 0, 1);  // in both: nearer to the small box
  b.add(-1.5F, 0, 0, 2);
  BoxEvalConfig config;
  config.min_points = 1;
  const BoxEvalResult r = evaluate_boxes(std::vector<BoxEvalFrame>{b.f}, config);
  EXPECT_EQ(r.boxes[0].points, 1U);
  EXPECT_EQ(r.boxes[1].points, 1U);
  EXPECT_EQ(r.boxes[0].best_object, 2U);
  EXPECT_EQ(r.boxes[1].best_object, 1U);
  EXPECT_EQ(r.boxes[0].best_object_boxes, 1U);
  EXPECT_EQ(r.matched_boxes, 2U);
}

TEST(EvaluateBoxes, EmptyInputAndBadArguments) {
  const BoxEvalResult empty = evaluate_boxes(std::vector<BoxEvalFrame>{});
  EXPECT_EQ(empty.care_boxes, 0U);
  EXPECT_DOUBLE_EQ(empty.recall, 0.0);
  EXPECT_FALSE(empty.cross_camera.objects_known);
  BoxEvalFrame bad = scene();
  bad.labels.pop_back();
  EXPECT_THROW(evaluate_boxes(std::vector<BoxEvalFrame>{bad}), Error);
  BoxEvalConfig config;
  config.min_iou = 0.4;
  EXPECT_THROW(evaluate_boxes(std::vector<BoxEvalFrame>{scene()}, config), ConfigError);
}

TEST(ReadInfoBoxes, ReadsBoxesClassesAndCareFlags) {
  const test::TempDir dir;
  const fs::path info = dir.write("info.json", R"({
    "metainfo": {"categories": {"car": 0, "pedestrian": 7}},
    "data_list": [{"instances": [
      {"bbox_3d": [1, 2, -0.5, 4.5, 1.9, 1.6, 0.25], "bbox_label_3d": 0, "num_lidar_pts": 45, "bbox_3d_isvalid": true},
      {"bbox_3d": [3, 4, 1, 0.7, 0.6, 1.7, -1, 0.1, 0.2], "bbox_label_3d": 7, "num_lidar_pts": 0, "bbox_3d_isvalid": false},
      {"bbox_3d": [5, 6, 0, 1, 1, 1, 0], "bbox_label_3d": -1},
      {"bbox_3d": [5, 6, 0, 1, 1, 1, 0], "bbox_label": 3}]}, {"instances": []}]})");
  const auto frames = read_info_boxes(info);
  ASSERT_EQ(frames.size(), 2U);
  EXPECT_TRUE(frames[1].empty());
  ASSERT_EQ(frames[0].size(), 4U);
  const AnnotatedBox& a = frames[0][0];
  EXPECT_EQ(a.box.center_m, Eigen::Vector3d(1, 2, -0.5));
  EXPECT_EQ(a.box.size_m, Eigen::Vector3d(4.5, 1.9, 1.6));
  EXPECT_DOUBLE_EQ(a.box.yaw_rad, 0.25);
  EXPECT_EQ(a.class_name, "car");
  EXPECT_EQ(a.annotated_points, 45U);
  EXPECT_TRUE(a.care);
  EXPECT_EQ(frames[0][1].class_name, "pedestrian");
  EXPECT_FALSE(frames[0][1].care);  // bbox_3d_isvalid false
  EXPECT_EQ(frames[0][2].class_name, "other");
  EXPECT_FALSE(frames[0][2].care);  // label -1
  EXPECT_EQ(frames[0][3].class_name, "class 3");
  EXPECT_TRUE(frames[0][3].care);
}

TEST(ReadInfoBoxes, MalformedBoxNamesFieldAndIndex) {
  const test::TempDir dir;
  const auto message = [&](const std::string& text) -> std::string {
    const fs::path info = dir.write("info.json", text);
    try {
      read_info_boxes(info);
    } catch (const IoError& e) {
      return e.what();
    }
    return "no error";
  };
  EXPECT_THAT(message(R"({"data_list": [{"instances": [{"bbox_3d": [1, 2, 0, 4, 0, 1.5, 0], "bbox_label_3d": 0}]}]})"),
              AllOf(HasSubstr("info.json"), HasSubstr("data_list[0].instances[0].bbox_3d[4]"), HasSubstr("> 0")));
  EXPECT_THAT(message(R"({"data_list": [{"instances": [{"bbox_3d": [1, 2, 0, 4, 1, null, 0], "bbox_label_3d": 0}]}]})"),
              HasSubstr("data_list[0].instances[0].bbox_3d[5]"));
  EXPECT_THAT(message(R"({"data_list": [{"instances": [{"bbox_3d": [1, 2, 0, 4, 1, 1, 0], "bbox_label_3d": 0.5}]}]})"),
              HasSubstr("data_list[0].instances[0].bbox_label_3d"));
  EXPECT_THAT(message(R"({"data_list": [{"instances": [{"bbox_3d": [1, 2, 0, 4, 1, 1, 0]}]}]})"),
              HasSubstr("missing key 'bbox_label"));
  EXPECT_THAT(message(R"({"data_list": [{}]})"), HasSubstr("data_list[0]: missing key 'instances'"));
  EXPECT_THROW(read_info_boxes(dir.path() / "nowhere.json"), IoError);
}

// The whole pipeline on the nuScenes sample (6 cameras, configs/nuscenes.json), scored against the
// 69 human boxes. Bounds sit just below the measured figures (docs/benchmarks.md, "Objects against
// nuScenes 3D boxes"): at >= 20 points the one car and the truck are found, 4 of 7 boxes overall.
TEST(BoxEvalNuscenes, PipelineObjectsRecallAnnotatedBoxes) {
  const fs::path info = test::data_root() / "nuscenes-sample" / "info.json";
  SNOW_REQUIRE_PATH(info);
  const test::TempDir dir;
  const fs::path out = dir.path() / "run";
  const auto run = test::run_tool(
      "snow_run", {"--dataloader", "nuscenes_info", info.string(), "--output", out.string(), "--config",
                   (test::source_dir() / "configs" / "nuscenes.json").string(), "--quiet"});
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const auto score = [&](int min_points, const fs::path& info_arg) {
    const fs::path json = dir.path() / ("boxes" + std::to_string(min_points) + ".json");
    const auto e = test::run_tool("snow_eval", {"boxes", "--info", info_arg.string(), "--run", out.string(),
                                                "--min-points", std::to_string(min_points), "--json", json.string()});
    EXPECT_EQ(e.exit_code, 0) << e.err;
    std::ifstream in(json);
    return nlohmann::json::parse(in);
  };
  const auto recall_of = [](const nlohmann::json& j, const std::vector<std::string>& names) {
    std::size_t boxes = 0;
    std::size_t matched = 0;
    for (const auto& c : j.at("per_class")) {
      for (const auto& n : names) {
        if (c.at("name") == n) {
          boxes += c.at("boxes").get<std::size_t>();
          matched += c.at("matched").get<std::size_t>();
        }
      }
    }
    return std::pair{matched, boxes};
  };
  const nlohmann::json j20 = score(20, info);
  // Measured: car 1/1, truck 1/1, barrier 2/5; pedestrians: no box has 20 points.
  const auto [car_m, car_n] = recall_of(j20, {"car", "pedestrian"});
  EXPECT_EQ(car_n, 1U);
  EXPECT_GE(static_cast<double>(car_m), 0.9 * static_cast<double>(car_n));
  EXPECT_EQ(j20.at("care_boxes"), 7);
  EXPECT_GE(j20.at("recall").get<double>(), 0.5);  // measured 4/7 = 0.571
  EXPECT_GT(j20.at("mean_iou").get<double>(), 0.7);  // measured 0.779
  // Measured at >= 10 points: car 1/2, pedestrian 3/3.
  const nlohmann::json j10 = score(10, info.parent_path());  // the folder stands for its info.json
  const auto [m10, n10] = recall_of(j10, {"car", "pedestrian"});
  EXPECT_EQ(n10, 5U);
  EXPECT_GE(static_cast<double>(m10) / static_cast<double>(n10), 0.75);  // measured 0.8
  // Composition: most objects are things nobody annotated (buildings, vegetation, poles).
  const auto& objects = j20.at("objects");
  EXPECT_GT(objects.at("unannotated").get<std::size_t>(), objects.at("fragments").get<std::size_t>());
  EXPECT_EQ(objects.at("objects").get<std::size_t>(),
            objects.at("matched").get<std::size_t>() + objects.at("matched_dont_care").get<std::size_t>() +
                objects.at("fragments").get<std::size_t>() + objects.at("unannotated").get<std::size_t>());
}

}  // namespace
}  // namespace snow
