// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <map>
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

// docs/config.md, "Every key and its default": one row per key of the built-in defaults, each with
// that default. A key added to the config without a row (or a default changed without the doc)
// fails here, naming the key.
TEST(ConfigDocs, EveryKeyTableListsEachBuiltInDefault) {
  // JSON pointers ("/odometry/voxel_size_m") as the doc's dotted keys.
  const nlohmann::json flat = nlohmann::json::parse(pipeline_config_to_json(PipelineConfig{})).flatten();
  std::map<std::string, nlohmann::json> defaults;
  for (const auto& [pointer, value] : flat.items()) {
    std::string key = pointer.substr(1);
    std::replace(key.begin(), key.end(), '/', '.');
    defaults.emplace(key, value);
  }
  ASSERT_GT(defaults.size(), 100U);

  std::ifstream in(test::source_dir() / "docs" / "config.md");
  ASSERT_TRUE(in.good());
  std::map<std::string, std::string> documented;
  bool in_section = false;
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("## ", 0) == 0) in_section = line == "## Every key and its default";
    if (!in_section || line.rfind("| `", 0) != 0) continue;
    const std::size_t key_end = line.find("` | ", 3);
    ASSERT_NE(key_end, std::string::npos) << line;
    const std::size_t value_end = line.find(" |", key_end + 4);
    ASSERT_NE(value_end, std::string::npos) << line;
    const std::string key = line.substr(3, key_end - 3);
    std::string value = line.substr(key_end + 4, value_end - key_end - 4);
    if (value.size() >= 2 && value.front() == '`' && value.back() == '`') value = value.substr(1, value.size() - 2);
    EXPECT_TRUE(documented.emplace(key, value).second) << "documented twice: " << key;
  }
  for (const auto& [key, value] : defaults) {
    const auto it = documented.find(key);
    if (it == documented.end()) {
      ADD_FAILURE() << "docs/config.md has no row for " << key;
      continue;
    }
    if (value.is_number()) {
      double doc_value = 0;
      try {
        doc_value = std::stod(it->second);
      } catch (const std::exception&) {
        ADD_FAILURE() << key << ": documented default \"" << it->second << "\" is not a number";
        continue;
      }
      EXPECT_NEAR(doc_value, value.get<double>(), 1e-9 * std::max(1.0, std::abs(value.get<double>()))) << key;
    } else {
      EXPECT_EQ(it->second, value.dump()) << key;  // true / false / "string"
    }
  }
  for (const auto& [key, value] : documented) {
    EXPECT_TRUE(defaults.count(key) > 0) << "docs/config.md documents a key the config does not have: " << key;
  }
}

}  // namespace
}  // namespace snow
