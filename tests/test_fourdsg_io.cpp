// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/fourdsg_io.hpp"

#include <algorithm>
#include <cctype>
#include <cstddef>
#include <fstream>
#include <string>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "snow/error.hpp"
#include "snow/scene_graph.hpp"
#include "snow/step.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {

using Json = nlohmann::json;

// A small validator for the subset of JSON Schema that docs/4dsg.schema.json uses:
// $ref (local #/$defs/...), type, const, enum, required, properties, additionalProperties=false,
// items, minItems, maxItems, minimum, maximum. Returns the first violation with its JSON path.
class MiniValidator {
 public:
  explicit MiniValidator(Json schema) : root_(std::move(schema)) {}

  std::string validate(const Json& doc) const { return check(root_, doc, "$"); }

 private:
  const Json& resolve(const Json& s) const {
    if (!s.contains("$ref")) return s;
    const std::string ref = s["$ref"];
    const std::string prefix = "#/$defs/";
    EXPECT_EQ(ref.rfind(prefix, 0), 0U) << ref;
    return resolve(root_["$defs"][ref.substr(prefix.size())]);
  }
  static bool has_type(const Json& v, const std::string& type) {
    if (type == "object") return v.is_object();
    if (type == "array") return v.is_array();
    if (type == "string") return v.is_string();
    if (type == "boolean") return v.is_boolean();
    if (type == "integer") return v.is_number_integer();
    if (type == "number") return v.is_number();
    ADD_FAILURE() << "validator does not know type " << type;
    return false;
  }
  std::string check(const Json& schema_in, const Json& v, const std::string& path) const {
    const Json& s = resolve(schema_in);
    static const std::set<std::string> kKnown{"$schema", "$id", "title", "description", "$defs", "type",
                                              "const", "enum", "required", "properties",
                                              "additionalProperties", "items", "minItems", "maxItems",
                                              "minimum", "maximum"};
    for (auto it = s.begin(); it != s.end(); ++it) {
      if (!kKnown.count(it.key())) ADD_FAILURE() << "validator does not know keyword " << it.key();
    }
    if (s.contains("type") && !has_type(v, s["type"])) return path + ": not of type " + s["type"].dump();
    if (s.contains("const") && v != s["const"]) return path + ": not " + s["const"].dump();
    if (s.contains("enum")) {
      bool found = false;
      for (const auto& e : s["enum"]) found = found || e == v;
      if (!found) return path + ": not in enum";
    }
    if (s.contains("minimum") && v.is_number() && v.get<double>() < s["minimum"].get<double>()) {
      return path + ": below minimum";
    }
    if (s.contains("maximum") && v.is_number() && v.get<double>() > s["maximum"].get<double>()) {
      return path + ": above maximum";
    }
    if (v.is_object()) {
      for (const auto& r : s.value("required", Json::array())) {
        if (!v.contains(r.get<std::string>())) return path + ": missing " + r.get<std::string>();
      }
      const Json props = s.value("properties", Json::object());
      for (auto it = v.begin(); it != v.end(); ++it) {
        if (props.contains(it.key())) {
          std::string e = check(props[it.key()], it.value(), path + "." + it.key());
          if (!e.empty()) return e;
        } else if (s.contains("additionalProperties") && !s["additionalProperties"].get<bool>()) {
          return path + ": additional property " + it.key();
        }
      }
    }
    if (v.is_array()) {
      if (s.contains("minItems") && v.size() < s["minItems"].get<std::size_t>()) return path + ": too few items";
      if (s.contains("maxItems") && v.size() > s["maxItems"].get<std::size_t>()) return path + ": too many items";
      if (s.contains("items")) {
        for (std::size_t i = 0; i < v.size(); ++i) {
          std::string e = check(s["items"], v[i], path + "[" + std::to_string(i) + "]");
          if (!e.empty()) return e;
        }
      }
    }
    return {};
  }
  Json root_;
};

Json load_schema() {
  std::ifstream in(test::source_dir() / "docs" / "4dsg.schema.json");
  EXPECT_TRUE(in.good());
  return Json::parse(in);
}

// A window with awkward float values (float32 noise, negative zero, sub-grid digits).
FourDsg sample_graph() {
  FourDsg g;
  g.source.sequence = "synthetic/\"quoted\"";
  g.source.dataloader = "native";
  g.source.poses = "odometry";
  g.source.segmenter = "default";
  g.source.cameras = {"cam_front", "cam_left"};
  g.source.libsnow_version = "0.1.0";
  g.window_size = 10;
  g.frame_period_s = 0.1;
  std::vector<ObjectId> ids{2, 5};
  for (std::size_t f = 0; f < 3; ++f) {
    const double stamp = 0.1 * static_cast<double>(f) + 1e-9;
    std::vector<StepToken> toks;
    for (int k = 0; k < 2; ++k) {
      cv::Mat1b mask(48, 160, static_cast<unsigned char>(0));
      mask(cv::Rect(10 * k, 3, 37, 20)).setTo(255);
      cv::Mat3b bgr(48, 160, cv::Vec3b(10, 200, 90));
      ObjectObservation obs;
      obs.views.push_back({"cam_front", mask, bgr, 0.87654F, {0.1F, -0.2F, 1.0F / 3.0F}});
      PointCloud cloud;
      for (int i = 0; i < 30; ++i) {
        cloud.xyz.emplace_back(6.6F + 0.1F * static_cast<float>(i % 7) + static_cast<float>(k) * 4.F,
                               -0.0001F * static_cast<float>(i), 0.3F * static_cast<float>(i % 5));
        obs.point_indices.push_back(static_cast<std::uint32_t>(i));
      }
      Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
      T.linear() = Eigen::AngleAxisd(0.1 * static_cast<double>(f), Eigen::Vector3d::UnitZ()).toRotationMatrix();
      T.translation() = Eigen::Vector3d(1.0 / 3.0 * static_cast<double>(f), 0, 0);
      toks.push_back(encode_step(f, stamp, cloud, T, obs));
    }
    Eigen::Isometry3d T_world_ego = Eigen::Isometry3d::Identity();
    T_world_ego.linear() = Eigen::AngleAxisd(0.1 * static_cast<double>(f), Eigen::Vector3d::UnitZ()).toRotationMatrix();
    g.frames.push_back(build_frame_graph(f, stamp, T_world_ego, ids, toks));
    for (std::size_t k = 0; k < 2; ++k) {
      if (g.objects.size() <= k) {
        g.objects.emplace_back();
        g.objects[k].id = ids[k];
      }
      toks[k].t_start_s = 1e-9;
      g.objects[k].observations.push_back(toks[k]);
    }
  }
  g.objects[0].presence = {{0, 2, 1e-9, 0.2}};
  g.objects[1].presence = {{0, 0, 0, 0}, {2, 2, 0.2, 0.2}};
  g.objects[1].observations.erase(g.objects[1].observations.begin() + 1);
  g.objects[1].active = false;
  g.objects[1].label = "car";
  g.objects[1].label_source = "test";
  return g;
}

// The most digits after a decimal point that follows a digit (regex [0-9]\.[0-9]+), scanned by
// hand: GCC 12 warns (-Wmaybe-uninitialized) inside libstdc++'s regex in sanitizer builds.
std::size_t longest_fraction_digits(const std::string& text) {
  std::size_t longest = 0;
  for (std::size_t i = 1; i + 1 < text.size(); ++i) {
    if (text[i] != '.' || !std::isdigit(static_cast<unsigned char>(text[i - 1]))) continue;
    std::size_t n = 0;
    while (i + 1 + n < text.size() && std::isdigit(static_cast<unsigned char>(text[i + 1 + n]))) ++n;
    longest = std::max(longest, n);
  }
  return longest;
}

TEST(FourDsgJson, NumbersAreRoundedNeverFloatNoise) {
  const std::string text = to_json(sample_graph());
  if (const char* dump = std::getenv("SNOW_DUMP_4DSG")) write_fourdsg(dump, sample_graph());
  // 6.6F is 6.599999904632568 as a double: it must print as 6.6 (3 decimals at most).
  EXPECT_EQ(text.find("6.599999"), std::string::npos);
  EXPECT_NE(text.find("\"schema\": \"libsnow.4dsg/1\""), std::string::npos);
  EXPECT_LE(longest_fraction_digits(text), 6U);  // no [0-9]\.[0-9]{7,}
  EXPECT_EQ(text.find("-0,"), std::string::npos);
  EXPECT_EQ(text.find("e-"), std::string::npos);
  EXPECT_EQ(text.back(), '\n');
}

TEST(FourDsgJson, WrittenDocumentsValidateAgainstTheSchemaFile) {
  const MiniValidator v(load_schema());
  const Json doc = Json::parse(to_json(sample_graph()));
  EXPECT_EQ(v.validate(doc), "");
  EXPECT_EQ(v.validate(Json::parse(to_json(FourDsg{}))), "");
  for (const char* poses : {"odometry", "slam", "ground_truth", "prior_map", "external"}) {
    FourDsg g = sample_graph();
    g.source.poses = poses;
    EXPECT_EQ(v.validate(Json::parse(to_json(g))), "") << poses;
    EXPECT_EQ(fourdsg_from_json(to_json(g)).source.poses, poses);  // the reader takes every value
  }
  // The validator does catch violations.
  Json bad = doc;
  bad["objects"][0]["observations"][0].erase("shape");
  EXPECT_NE(v.validate(bad), "");
  bad = doc;
  bad["frames"][0]["edges"][0]["relations"][0] = "beside";
  EXPECT_NE(v.validate(bad), "");
}

void expect_same(const FourDsg& a, const FourDsg& b) {
  EXPECT_EQ(a.source.sequence, b.source.sequence);
  EXPECT_EQ(a.source.cameras, b.source.cameras);
  EXPECT_EQ(a.window_size, b.window_size);
  EXPECT_EQ(a.frame_period_s, b.frame_period_s);
  ASSERT_EQ(a.frames.size(), b.frames.size());
  for (std::size_t f = 0; f < a.frames.size(); ++f) {
    EXPECT_EQ(a.frames[f].frame_index, b.frames[f].frame_index);
    EXPECT_EQ(a.frames[f].stamp_s, b.frames[f].stamp_s);
    EXPECT_EQ(a.frames[f].T_world_ego.matrix(), b.frames[f].T_world_ego.matrix());
    EXPECT_EQ(a.frames[f].nodes, b.frames[f].nodes);
    ASSERT_EQ(a.frames[f].edges.size(), b.frames[f].edges.size());
    for (std::size_t e = 0; e < a.frames[f].edges.size(); ++e) {
      EXPECT_EQ(a.frames[f].edges[e].distance_m, b.frames[f].edges[e].distance_m);
      EXPECT_EQ(a.frames[f].edges[e].relations, b.frames[f].edges[e].relations);
    }
  }
  ASSERT_EQ(a.objects.size(), b.objects.size());
  for (std::size_t o = 0; o < a.objects.size(); ++o) {
    const auto& x = a.objects[o];
    const auto& y = b.objects[o];
    EXPECT_EQ(x.id, y.id);
    EXPECT_EQ(x.active, y.active);
    EXPECT_EQ(x.label, y.label);
    ASSERT_EQ(x.presence.size(), y.presence.size());
    for (std::size_t p = 0; p < x.presence.size(); ++p) {
      EXPECT_EQ(x.presence[p].first_frame, y.presence[p].first_frame);
      EXPECT_EQ(x.presence[p].t_start_s, y.presence[p].t_start_s);
    }
    ASSERT_EQ(x.observations.size(), y.observations.size());
    for (std::size_t k = 0; k < x.observations.size(); ++k) {
      const auto& s = x.observations[k];
      const auto& t = y.observations[k];
      EXPECT_EQ(s.frame_index, t.frame_index);
      EXPECT_EQ(s.stamp_s, t.stamp_s);
      EXPECT_EQ(s.t_start_s, t.t_start_s);
      EXPECT_EQ(s.centroid_world_m, t.centroid_world_m);
      EXPECT_EQ(s.shape.std_m, t.shape.std_m);
      EXPECT_EQ(s.shape.max_m, t.shape.max_m);
      EXPECT_EQ(s.num_points, t.num_points);
      EXPECT_EQ(s.colour_histogram, t.colour_histogram);
      EXPECT_EQ(s.embedding, t.embedding);
      ASSERT_EQ(s.views.size(), t.views.size());
      for (std::size_t v = 0; v < s.views.size(); ++v) {
        EXPECT_EQ(s.views[v].mask_bbox_px, t.views[v].mask_bbox_px);
        EXPECT_EQ(s.views[v].mask_score, t.views[v].mask_score);
        ASSERT_EQ(s.views[v].patches.size(), t.views[v].patches.size());
        for (std::size_t p = 0; p < s.views[v].patches.size(); ++p) {
          EXPECT_EQ(s.views[v].patches[p].cell, t.views[v].patches[p].cell);
          EXPECT_EQ(s.views[v].patches[p].row, t.views[v].patches[p].row);
          EXPECT_EQ(s.views[v].patches[p].col, t.views[v].patches[p].col);
          EXPECT_EQ(s.views[v].patches[p].overlap, t.views[v].patches[p].overlap);
          EXPECT_EQ(s.views[v].patches[p].crop_px, t.views[v].patches[p].crop_px);
        }
      }
    }
  }
}

// An object no camera saw (lidar_only_objects): no views, no colour histogram, no embedding.
TEST(FourDsgJson, ObjectsWithoutViewsValidateAndRoundTrip) {
  FourDsg g = sample_graph();
  ASSERT_FALSE(g.objects.empty());
  for (StepToken& obs : g.objects[0].observations) {
    obs.views.clear();
    obs.colour_histogram.clear();
    obs.embedding.clear();
  }
  const std::string text = to_json(g);
  EXPECT_EQ(MiniValidator(load_schema()).validate(Json::parse(text)), "");
  EXPECT_TRUE(Json::parse(text)["objects"][0]["observations"][0]["views"].empty());
  const FourDsg back = fourdsg_from_json(text);
  expect_same(quantized(g), back);
  EXPECT_EQ(to_json(back), text);
}

TEST(FourDsgJson, RoundTripIsLosslessAtTheStatedPrecision) {
  const FourDsg g = sample_graph();
  const std::string text = to_json(g);
  const FourDsg back = fourdsg_from_json(text);
  expect_same(back, quantized(g));
  EXPECT_EQ(to_json(back), text);               // byte-identical rewrite
  EXPECT_EQ(to_json(quantized(g)), text);       // quantizing is what the writer does
  EXPECT_EQ(to_json(quantized(quantized(g))), text);
  // Quantization error is within half a grid step.
  EXPECT_NEAR(back.objects[0].observations[0].centroid_world_m.x(),
              g.objects[0].observations[0].centroid_world_m.x(), 0.0005);
  EXPECT_NEAR(back.frames[0].stamp_s, g.frames[0].stamp_s, 5e-7);
  EXPECT_TRUE(back.objects[0].observations[0].point_indices.empty());
}

TEST(FourDsgJson, OutputIsByteIdenticalRegardlessOfThreads) {
  const std::string reference = to_json(sample_graph());
  std::vector<std::string> outs(4);
  std::vector<std::thread> threads;
  for (auto& out : outs) {
    threads.emplace_back([&out] { out = to_json(sample_graph()); });
  }
  for (auto& t : threads) t.join();
  for (const auto& out : outs) EXPECT_EQ(out, reference);
}

TEST(FourDsgJson, FilesRoundTripThroughAtomicWrites) {
  const test::TempDir dir;
  const auto path = dir.path() / "out" / "4dsg.json";
  write_fourdsg(path, sample_graph());
  const FourDsg back = read_fourdsg(path);
  EXPECT_EQ(to_json(back), to_json(sample_graph()));
  EXPECT_THROW((void)read_fourdsg(dir.path() / "missing.json"), IoError);
}

std::string error_of(const std::string& text) {
  try {
    (void)fourdsg_from_json(text, "doc.json");
  } catch (const IoError& e) {
    return e.what();
  }
  return "no error";
}

TEST(FourDsgJson, ReaderRejectsNewerSchemaAndMalformedFieldsNamingThePath) {
  const Json doc = Json::parse(to_json(sample_graph()));
  Json newer = doc;
  newer["schema"] = "libsnow.4dsg/2";
  const std::string e1 = error_of(newer.dump());
  EXPECT_NE(e1.find("doc.json"), std::string::npos) << e1;
  EXPECT_NE(e1.find("libsnow.4dsg/2"), std::string::npos) << e1;
  EXPECT_NE(e1.find("newer"), std::string::npos) << e1;
  Json other = doc;
  other["schema"] = "spark_dsg";
  EXPECT_NE(error_of(other.dump()).find("unsupported schema \"spark_dsg\""), std::string::npos);

  Json bad = doc;
  bad["objects"][1]["observations"][0]["centroid_world_m"] = Json::array({1, 2});
  const std::string e2 = error_of(bad.dump());
  EXPECT_NE(e2.find("$.objects[1].observations[0].centroid_world_m"), std::string::npos) << e2;
  bad = doc;
  bad["frames"][2]["edges"][0]["relations"][0] = "beside";
  const std::string e3 = error_of(bad.dump());
  EXPECT_NE(e3.find("$.frames[2].edges[0].relations[0]"), std::string::npos) << e3;
  EXPECT_NE(e3.find("beside"), std::string::npos) << e3;
  bad = doc;
  bad["objects"][0]["observations"][0]["views"][0]["cells"][0] = 256;
  EXPECT_NE(error_of(bad.dump()).find("views[0].cells[0]"), std::string::npos);
  bad = doc;
  bad["window"]["sizee"] = 3;
  EXPECT_NE(error_of(bad.dump()).find("unknown field \"sizee\""), std::string::npos);
  bad = doc;
  bad["objects"][0].erase("presence");
  EXPECT_NE(error_of(bad.dump()).find("$.objects[0]: missing field \"presence\""), std::string::npos);
  bad = doc;
  bad["source"]["poses"] = "gps";
  const std::string e4 = error_of(bad.dump());
  EXPECT_NE(e4.find("$.source.poses"), std::string::npos) << e4;
  EXPECT_NE(e4.find("\"gps\""), std::string::npos) << e4;
  bad = doc;
  bad["objects"][0]["id"] = "2";
  EXPECT_NE(error_of(bad.dump()).find("$.objects[0].id: expected an integer"), std::string::npos);
  EXPECT_NE(error_of("{\"schema\": ").find("invalid JSON"), std::string::npos);
  EXPECT_NE(error_of("[]").find("expected an object"), std::string::npos);
}

}  // namespace
}  // namespace snow
