// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <limits>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "snow/config_io.hpp"
#include "snow/error.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {

std::string message_of(const std::string& json, const std::vector<std::string>& sets = {}) {
  try {
    (void)pipeline_config_from_json(json, "cfg.json", sets);
  } catch (const ConfigError& e) {
    return e.what();
  }
  return "";
}

TEST(ConfigIo, EmptyObjectGivesDefaults) {
  const PipelineConfig c = pipeline_config_from_json("{}", "cfg.json");
  const PipelineConfig d;
  EXPECT_EQ(c.cluster.hdbscan.min_cluster_size, d.cluster.hdbscan.min_cluster_size);
  EXPECT_EQ(c.tracker.window_size, 10U);
  EXPECT_EQ(c.segmentation.prompts.num_points, 4);
  EXPECT_EQ(c.segmenter.backend, "default");
}

TEST(ConfigIo, ReadsNestedKeysAndEnums) {
  const PipelineConfig c = pipeline_config_from_json(
      R"({"cluster": {"hdbscan": {"min_cluster_size": 15, "selection": "leaf"}},
          "step": {"rule": "iou", "threshold": 0.4}, "pose_source": "ground_truth",
          "odometry": {"voxel_size_m": 0.5}})",
      "cfg.json");
  EXPECT_EQ(c.cluster.hdbscan.min_cluster_size, 15U);
  EXPECT_EQ(c.cluster.hdbscan.selection, ClusterSelection::kLeaf);
  EXPECT_EQ(c.step.rule, PatchOverlapRule::kIou);
  EXPECT_DOUBLE_EQ(c.step.threshold, 0.4);
  EXPECT_EQ(c.pose_source, PoseSource::kGroundTruth);
  EXPECT_DOUBLE_EQ(c.odometry.voxel_size_m, 0.5);
}

TEST(ConfigIo, ReadsEveryDefaultSegmenterRefinement) {
  const auto refinement = [](const char* name) {
    const std::string json = std::string(R"({"segmenter": {"default": {"refinement": ")") + name + "\"}}}";
    const PipelineConfig c = pipeline_config_from_json(json, "cfg.json");
    // The writer gives the same name back.
    EXPECT_EQ(pipeline_config_from_json(pipeline_config_to_json(c), "w.json").segmenter.default_backend.refinement,
              c.segmenter.default_backend.refinement);
    return c.segmenter.default_backend.refinement;
  };
  EXPECT_EQ(PipelineConfig{}.segmenter.default_backend.refinement, ImageRefinement::kGrabCut);
  EXPECT_EQ(refinement("grabcut"), ImageRefinement::kGrabCut);
  EXPECT_EQ(refinement("grabcut_opencv"), ImageRefinement::kGrabCutOpenCv);
  EXPECT_EQ(refinement("watershed"), ImageRefinement::kWatershed);
  EXPECT_NE(message_of(R"({"segmenter": {"default": {"refinement": "graphcut"}}})").find("graphcut"), std::string::npos);
}

TEST(ConfigIo, ReadsTheSlamPoseSourceAndSection) {
  const PipelineConfig c = pipeline_config_from_json(
      R"({"pose_source": "slam", "slam": {"splitting_distance_m": 40, "loop": {"min_overlap": 0.5}}})",
      "cfg.json");
  EXPECT_EQ(c.pose_source, PoseSource::kSlam);
  EXPECT_DOUBLE_EQ(c.slam.splitting_distance_m, 40.0);
  EXPECT_DOUBLE_EQ(c.slam.loop.min_overlap, 0.5);
  EXPECT_DOUBLE_EQ(c.slam.max_loop_chi2, SlamConfig{}.max_loop_chi2);  // missing keys keep defaults
  EXPECT_NE(message_of(R"({"slam": {"loop": {"overlap": 0.5}}})").find("slam.loop.overlap"), std::string::npos);
  EXPECT_NE(message_of(R"({"slam": {"splitting_distance_m": 0}})").find("splitting_distance_m"), std::string::npos);
  // Round trip through the writer keeps the section.
  const PipelineConfig back = pipeline_config_from_json(pipeline_config_to_json(c), "written.json");
  EXPECT_EQ(back.pose_source, PoseSource::kSlam);
  EXPECT_DOUBLE_EQ(back.slam.splitting_distance_m, 40.0);
}

TEST(ConfigIo, UnknownKeysAreRejectedWithTheirPath) {
  const std::string m = message_of(R"({"cluster": {"hdbscan": {"min_size": 3}}})");
  EXPECT_NE(m.find("cluster.hdbscan.min_size"), std::string::npos) << m;
  EXPECT_NE(m.find("cfg.json"), std::string::npos) << m;
  EXPECT_NE(message_of(R"({"odometry": {"voxel": 1}})").find("voxel"), std::string::npos);
  EXPECT_NE(message_of(R"({"tracker": {"graph": {"kk": 1}}})").find("tracker.graph.kk"), std::string::npos);
}

TEST(ConfigIo, WrongTypesAndRangesAreNamed) {
  EXPECT_NE(message_of(R"({"segmentation": {"prompts": {"num_points": "four"}}})").find("segmentation.prompts.num_points"), std::string::npos);
  EXPECT_NE(message_of(R"({"segmentation": {"prompts": {"min_visible_points": -1}}})").find("min_visible_points"), std::string::npos);
  EXPECT_NE(message_of(R"({"step": {"rule": "union"}})").find("union"), std::string::npos);
  EXPECT_NE(message_of(R"({"cluster": 3})").find("cluster"), std::string::npos);
  EXPECT_NE(message_of(R"([1, 2])").find("object"), std::string::npos);
  EXPECT_NE(message_of(R"({"cluster": )").find("not valid JSON"), std::string::npos);
  EXPECT_FALSE(message_of(R"({"segmentation": {"prompts": {"num_points": 0}}})").empty());
  // Out-of-range values are named by their full path in the pipeline config, segmenter included.
  EXPECT_NE(message_of(R"({"cluster": {"hdbscan": {"min_cluster_size": 1}}})").find("cluster.hdbscan.min_cluster_size"),
            std::string::npos);
  EXPECT_NE(message_of(R"({"tracker": {"graph": {"k": -1}}})").find("tracker.graph.k"), std::string::npos);
  const std::string seg = message_of("{}", {"segmenter.default.grabcut_iterations=0"});
  EXPECT_NE(seg.find("segmenter.default.grabcut_iterations"), std::string::npos) << seg;
}

TEST(ConfigIo, SetOverridesApplyBeforeParsing) {
  const PipelineConfig c = pipeline_config_from_json(
      R"({"cluster": {"hdbscan": {"min_cluster_size": 15}}})", "cfg.json",
      {"cluster.hdbscan.min_cluster_size=25", "segmenter.backend=default", "tracker.max_speed_mps=12.5"});
  EXPECT_EQ(c.cluster.hdbscan.min_cluster_size, 25U);
  EXPECT_DOUBLE_EQ(c.tracker.max_speed_mps, 12.5);
  EXPECT_NE(message_of("{}", {"tracker.windw=3"}).find("tracker.windw"), std::string::npos);
  EXPECT_NE(message_of("{}", {"novalue"}).find("key=value"), std::string::npos);
}

TEST(ConfigIo, EchoRoundTripsEveryField) {
  PipelineConfig c;
  c.cluster.hdbscan.min_cluster_size = 17;
  c.tracker.graph.k = 5;
  c.segmenter.sam2.encoder_path = "/models/enc.onnx";
  c.odometry.voxel_size_m = 0.75;
  c.cluster.max_range_m = std::numeric_limits<double>::infinity();
  c.cluster.vertical_scale = 0.5;
  const std::string text = pipeline_config_to_json(c);
  const PipelineConfig back = pipeline_config_from_json(text, "echo");
  EXPECT_EQ(pipeline_config_to_json(back), text);
  EXPECT_EQ(back.cluster.hdbscan.min_cluster_size, 17U);
  EXPECT_DOUBLE_EQ(back.cluster.vertical_scale, 0.5);
  EXPECT_EQ(back.segmenter.sam2.encoder_path, "/models/enc.onnx");
  // Infinite defaults survive (written as "inf").
  EXPECT_NE(text.find("\"inf\""), std::string::npos);
}

TEST(ConfigIo, ShippedConfigsParse) {
  for (const char* name : {"default.json", "kitti.json", "nuscenes.json"}) {
    EXPECT_NO_THROW((void)load_pipeline_config(test::source_dir() / "configs" / name)) << name;
  }
  EXPECT_THROW((void)load_pipeline_config(test::source_dir() / "configs" / "missing.json"), ConfigError);
}

}  // namespace
}  // namespace snow
