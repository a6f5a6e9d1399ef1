// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Robustness guarantees that are not a single bad-input row (docs/robustness.md): names and paths
// that are not UTF-8 never break a JSON writer, and the objects-per-frame cap clamps a crowded
// frame deterministically instead of failing the run.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "detail/object_cap.hpp"
#include "snow/cluster.hpp"
#include "snow/config_io.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/odometry.hpp"
#include "snow/pipeline.hpp"
#include "snow/segmenter_factory.hpp"
#include "snow/voxel_map.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

/// Parses a JSON file the CLIs wrote; it must be UTF-8 (nlohmann rejects ill-formed UTF-8).
nlohmann::json read_json(const fs::path& p) {
  const std::string text = read_text(p);
  EXPECT_TRUE(is_valid_utf8(text)) << p;
  return nlohmann::json::parse(text);
}

// A Latin-1 'é' and a byte that is never UTF-8, as a folder name would hold them.
const std::string kBadName = "seq_\xE9\xFF";
const std::string kBadNameEscaped = "seq_\\xE9\\xFF";

// ------------------------------------------------------------------------ escape_invalid_utf8

TEST(EscapeInvalidUtf8, KeepsWellFormedTextUnchanged) {
  for (const std::string s : {"", "kitti/00", "Stra\xC3\x9F" "e", "\xE2\x82\xAC", "\xF0\x9F\x9A\x97",
                              "\xEF\xBF\xBD", "\xF4\x8F\xBF\xBF"}) {
    EXPECT_TRUE(is_valid_utf8(s)) << s;
    EXPECT_EQ(escape_invalid_utf8(s), s);
  }
}

TEST(EscapeInvalidUtf8, WritesEveryIllFormedByteAsHex) {
  EXPECT_EQ(escape_invalid_utf8(kBadName), kBadNameEscaped);
  EXPECT_EQ(escape_invalid_utf8("\xC0\x80"), "\\xC0\\x80");          // overlong NUL
  EXPECT_EQ(escape_invalid_utf8("\xED\xA0\x80"), "\\xED\\xA0\\x80");  // a surrogate
  EXPECT_EQ(escape_invalid_utf8("\xF4\x90\x80\x80"), "\\xF4\\x90\\x80\\x80");  // > U+10FFFF
  EXPECT_EQ(escape_invalid_utf8("ab\xE2\x82"), "ab\\xE2\\x82");       // truncated at the end
  EXPECT_EQ(escape_invalid_utf8("\x80" "a\xC3\xA9"), "\\x80a\xC3\xA9");  // stray continuation
  for (const std::string& s : {kBadName, std::string("\xC0\x80"), std::string("a\xFE\xFF" "b")}) {
    EXPECT_FALSE(is_valid_utf8(s));
    const std::string once = escape_invalid_utf8(s);
    EXPECT_TRUE(is_valid_utf8(once));
    EXPECT_EQ(escape_invalid_utf8(once), once);  // idempotent
  }
}

TEST(DumpJson, EscapesStringsAndKeysInsteadOfThrowing) {
  nlohmann::json j = {{"name", kBadName}, {"list", {1, kBadName}}, {kBadName, true}};
  EXPECT_THROW((void)j.dump(), nlohmann::json::type_error);
  const nlohmann::json back = nlohmann::json::parse(detail::dump_json(j, 2));
  EXPECT_EQ(back.at("name"), kBadNameEscaped);
  EXPECT_EQ(back.at("list").at(1), kBadNameEscaped);
  EXPECT_TRUE(back.at(kBadNameEscaped).get<bool>());
  const nlohmann::json ok = {{"name", "é"}};
  EXPECT_EQ(detail::dump_json(ok), ok.dump());
}

TEST(FourDsgWriter, NamesThatAreNotUtf8ComeBackHexEscaped) {
  FourDsg graph = fourdsg_from_json(read_text(test::source_dir() / "tests" / "golden" / "scene_small.4dsg.json"));
  graph.source.sequence = kBadName;
  graph.source.cameras = {"cam_\xE9"};
  const std::string text = to_json(graph);
  ASSERT_TRUE(is_valid_utf8(text));
  const FourDsg back = fourdsg_from_json(text);
  EXPECT_EQ(back.source.sequence, kBadNameEscaped);
  ASSERT_EQ(back.source.cameras.size(), 1U);
  EXPECT_EQ(back.source.cameras[0], "cam_\\xE9");
  EXPECT_EQ(to_json(back), text);  // escaping is stable: a round trip writes the same bytes
}

// ------------------------------------------------------------------------ objects-per-frame cap

TEST(ObjectCap, KeepsTheLargestInProposalOrderTiesToTheFirst) {
  EXPECT_EQ(detail::keep_largest({5, 1, 9, 5, 2}, 3), (std::vector<std::size_t>{0, 2, 3}));
  EXPECT_EQ(detail::keep_largest({4, 4, 4}, 2), (std::vector<std::size_t>{0, 1}));
  EXPECT_EQ(detail::keep_largest({3, 1}, 5), (std::vector<std::size_t>{0, 1}));
  EXPECT_EQ(detail::keep_largest({}, 1), (std::vector<std::size_t>{}));
}

TEST(ObjectCap, ConfigIsValidatedAndReadBack) {
  EXPECT_EQ(PipelineConfig{}.max_objects_per_frame, 1000U);
  EXPECT_EQ(pipeline_config_from_json(R"({"max_objects_per_frame": 7})", "cfg.json").max_objects_per_frame, 7U);
  for (const char* bad : {R"({"max_objects_per_frame": 0})", R"({"max_objects_per_frame": 65536})",
                          R"({"max_objects_per_frame": -1})", R"({"max_objects_per_frame": "many"})"}) {
    try {
      (void)pipeline_config_from_json(bad, "cfg.json");
      ADD_FAILURE() << "accepted " << bad;
    } catch (const ConfigError& e) {
      EXPECT_THAT(e.what(), HasSubstr("cfg.json"));
      EXPECT_THAT(e.what(), HasSubstr("max_objects_per_frame"));
    }
  }
  PipelineConfig c;
  c.max_objects_per_frame = 12;
  EXPECT_EQ(pipeline_config_from_json(pipeline_config_to_json(c), "dump").max_objects_per_frame, 12U);
}

/// A three-frame synthetic sequence (native layout) in `dir`.
void synth_sequence(const fs::path& dir) {
  const auto r = test::run_tool("snow_synth", {"--output", dir.string(), "--frames", "3"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
}

/// Instance id -> point count of a SemanticKITTI label file.
std::map<std::uint32_t, std::size_t> instance_sizes(const fs::path& label_file) {
  const std::string bytes = read_text(label_file);
  std::map<std::uint32_t, std::size_t> sizes;
  for (std::size_t i = 0; i + 4 <= bytes.size(); i += 4) {
    std::uint32_t v = 0;
    std::copy_n(bytes.data() + i, 4, reinterpret_cast<char*>(&v));
    if ((v >> 16U) != 0) ++sizes[v >> 16U];
  }
  return sizes;
}

TEST(ObjectCap, ACrowdedFrameIsClampedReportedAndDeterministic) {
  test::TempDir tmp;
  const fs::path seq = tmp.path() / "seq";
  synth_sequence(seq);
  const auto run = [&](const fs::path& out, std::vector<std::string> extra) {
    std::vector<std::string> args{"--dataloader", "native", seq.string(), "--output", out.string(), "--quiet"};
    args.insert(args.end(), extra.begin(), extra.end());
    return test::run_tool("snow_run", args, 120);
  };
  const auto full = run(tmp.path() / "full", {});
  ASSERT_EQ(full.exit_code, 0) << full.err;
  EXPECT_THAT(full.err, ::testing::Not(HasSubstr("max_objects_per_frame")));
  const nlohmann::json full_report = read_json(tmp.path() / "full" / "run_report.json");
  EXPECT_EQ(full_report["counts"]["frames_over_max_objects"], 0);
  ASSERT_GT(full_report["per_frame"][0]["objects"].get<std::size_t>(), 3U) << "the scene must be crowded for cap 3";

  const auto capped = run(tmp.path() / "cap", {"--set", "max_objects_per_frame=3"});
  ASSERT_EQ(capped.exit_code, 0) << capped.err;
  EXPECT_THAT(capped.err, HasSubstr("warning: 3 frame(s) had more objects than max_objects_per_frame = 3"));
  const nlohmann::json report = read_json(tmp.path() / "cap" / "run_report.json");
  EXPECT_EQ(report["config"]["max_objects_per_frame"], 3);
  EXPECT_EQ(report["counts"]["frames_over_max_objects"], 3);
  EXPECT_GT(report["counts"]["capped_proposals"].get<std::size_t>(), 0U);
  for (const auto& f : report["per_frame"]) {
    EXPECT_LE(f["objects"].get<std::size_t>(), 3U);
    EXPECT_GT(f["capped_proposals"].get<std::size_t>() + f["capped_objects"].get<std::size_t>(), 0U);
  }
  const FourDsg graph = read_fourdsg(tmp.path() / "cap" / "4dsg.json");
  for (const auto& fr : graph.frames) EXPECT_LE(fr.nodes.size(), 3U);
  // The labels hold at most 3 objects per frame, and they are big ones: smallest dropped first.
  // (Not exactly the full run's 3 largest: refinement absorbs fewer fragments into them when the
  // small proposals are gone, so sizes differ by a few points.)
  const auto kept = instance_sizes(tmp.path() / "cap" / "labels" / "000000.label");
  ASSERT_FALSE(kept.empty());
  EXPECT_LE(kept.size(), 3U);
  std::vector<std::size_t> all;
  for (const auto& [id, n] : instance_sizes(tmp.path() / "full" / "labels" / "000000.label")) all.push_back(n);
  std::sort(all.rbegin(), all.rend());
  std::size_t smallest_kept = SIZE_MAX;
  for (const auto& [id, n] : kept) smallest_kept = std::min(smallest_kept, n);
  EXPECT_GE(smallest_kept, all[all.size() / 4]) << "a kept object is smaller than the full run's upper quartile";

  // Same input and config: the same bytes.
  const auto again = run(tmp.path() / "cap2", {"--set", "max_objects_per_frame=3"});
  ASSERT_EQ(again.exit_code, 0) << again.err;
  EXPECT_EQ(read_text(tmp.path() / "cap2" / "4dsg.json"), read_text(tmp.path() / "cap" / "4dsg.json"));
  for (const char* f : {"000000.label", "000001.label", "000002.label"}) {
    EXPECT_EQ(read_text(tmp.path() / "cap2" / "labels" / f), read_text(tmp.path() / "cap" / "labels" / f)) << f;
  }
}

// ------------------------------------------------------------------ non-finite points

// Organised clouds (Ouster, PCL with is_dense = false) carry NaN returns, and a library caller may
// pass them on unfiltered (the readers drop them). They keep their index but take part in nothing.

/// `cloud` with a bad point before every 97th point and at the end: NaN, infinite, partly NaN.
/// `bad[i]` marks them; the other points keep their order and channels.
PointCloud with_non_finite_points(const PointCloud& cloud, std::vector<bool>& bad) {
  constexpr float kNan = std::numeric_limits<float>::quiet_NaN();
  constexpr float kInf = std::numeric_limits<float>::infinity();
  const Eigen::Vector3f kinds[] = {{kNan, kNan, kNan}, {kInf, 0.F, 1.F}, {3.F, kNan, -1.F}, {-kInf, -kInf, kInf}};
  PointCloud out;
  bad.clear();
  std::size_t k = 0;
  const auto push = [&](const Eigen::Vector3f& p, std::size_t src, bool is_bad) {
    out.xyz.push_back(p);
    if (cloud.has_intensity()) out.intensity.push_back(is_bad ? 0.F : cloud.intensity[src]);
    if (cloud.has_time()) out.time_s.push_back(is_bad ? 0.F : cloud.time_s[src]);
    if (cloud.has_ring()) out.ring.push_back(is_bad ? std::uint16_t{0} : cloud.ring[src]);
    bad.push_back(is_bad);
  };
  for (std::size_t i = 0; i < cloud.size(); ++i) {
    if (i % 97 == 0) push(kinds[k++ % 4], i, true);
    push(cloud.xyz[i], i, false);
  }
  push(kinds[k % 4], 0, true);
  return out;
}

template <typename T>
std::vector<T> without_bad(const std::vector<T>& v, const std::vector<bool>& bad) {
  std::vector<T> out;
  for (std::size_t i = 0; i < v.size(); ++i) {
    if (!bad[i]) out.push_back(v[i]);
  }
  return out;
}

TEST(NonFinitePoints, VoxelDownsampleNeverKeepsThem) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  const double inf = std::numeric_limits<double>::infinity();
  const std::vector<Eigen::Vector3d> pts = {{0.1, 0.1, 0.1}, {nan, 0, 0},   {inf, 1, 1},      {0.15, 0.1, 0.1},
                                            {5, 5, 5},       {0, -inf, 0}, {1e300, 0, -1e300}};
  // The last is finite but far beyond the voxel keys' range (+-2^20 voxels per axis, which wrap):
  // whether it shares a voxel is unspecified, but nothing about it is undefined behaviour.
  const std::vector<std::size_t> kept = voxel_downsample_indices(pts, 1.0);
  ASSERT_GE(kept.size(), 2U);
  EXPECT_EQ(kept[0], 0U);
  EXPECT_EQ(kept[1], 4U);
  for (const std::size_t i : kept) EXPECT_TRUE(i == 0 || i == 4 || i == 6) << i;
  VoxelHashMap map;
  map.add_points(std::vector<Eigen::Vector3d>(pts.begin(), pts.end() - 1));
  EXPECT_EQ(map.num_points(), 2U);  // (0.15, 0.1, 0.1) is closer than the map's minimum spacing
  const auto near = map.nearest(Eigen::Vector3d(0.2, 0.1, 0.1), 1.0, 1);
  ASSERT_TRUE(near.has_value());
  EXPECT_TRUE(near->point.isApprox(pts[0]));
  EXPECT_FALSE(map.nearest(Eigen::Vector3d(nan, 0, 0), 1.0, 1).has_value());
}

TEST(NonFinitePoints, NonFiniteMotionPriorOrMapPoseIsAClearError) {
  LidarOdometry odo;
  PointCloud cloud;
  for (int i = 0; i < 200; ++i) cloud.xyz.emplace_back(5.F + 0.1F * static_cast<float>(i % 20), 0.2F * static_cast<float>(i / 20), 0.F);
  (void)odo.register_frame(cloud, 0.0);
  Eigen::Isometry3d bad = Eigen::Isometry3d::Identity();
  bad.translation().x() = std::numeric_limits<double>::quiet_NaN();
  const std::optional<Eigen::Isometry3d> prior = bad;
  EXPECT_THAT([&] { (void)odo.register_frame(cloud, 0.1, prior); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("motion prior T_prev_curr is not finite")));
  LidarOdometry loc;
  EXPECT_THAT([&] { loc.set_prior_map({{1, 2, 3}}, bad); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("T_map_lidar0 is not finite")));
  const std::vector<Eigen::Vector3d> only_nan(3, Eigen::Vector3d::Constant(std::numeric_limits<double>::quiet_NaN()));
  EXPECT_THAT([&] { loc.set_prior_map(only_nan, Eigen::Isometry3d::Identity()); },
              ::testing::ThrowsMessage<std::invalid_argument>(HasSubstr("no finite points")));
}

TEST(NonFinitePoints, HdbscanCallsThemNoiseAndClustersTheRestAsWithoutThem) {
  std::vector<Eigen::Vector3f> pts;
  for (int c = 0; c < 3; ++c) {
    for (int i = 0; i < 40; ++i) {
      pts.emplace_back(10.F * static_cast<float>(c) + 0.05F * static_cast<float>(i % 7),
                       0.05F * static_cast<float>(i / 7), 0.01F * static_cast<float>(i % 3));
    }
  }
  std::vector<bool> bad;
  std::vector<Eigen::Vector3f> dirty;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  for (std::size_t i = 0; i < pts.size(); ++i) {
    if (i % 13 == 0) {
      dirty.emplace_back(nan, 0.F, 0.F);
      bad.push_back(true);
    }
    dirty.push_back(pts[i]);
    bad.push_back(false);
  }
  dirty.emplace_back(std::numeric_limits<float>::infinity(), 1.F, 1.F);
  bad.push_back(true);
  HdbscanConfig hc;
  hc.compute_probabilities = true;
  const HdbscanResult a = cluster_hdbscan(std::span<const Eigen::Vector3f>(pts), hc);
  const HdbscanResult b = cluster_hdbscan(std::span<const Eigen::Vector3f>(dirty), hc);
  ASSERT_EQ(a.num_clusters, 3U);
  EXPECT_EQ(b.num_clusters, a.num_clusters);
  EXPECT_EQ(without_bad(b.labels, bad), a.labels);
  EXPECT_EQ(without_bad(b.probabilities, bad), a.probabilities);
  for (std::size_t i = 0; i < bad.size(); ++i) {
    if (bad[i]) {
      EXPECT_EQ(b.labels[i], -1) << i;
      EXPECT_EQ(b.probabilities[i], 0.0) << i;
    }
  }
  // Nothing finite at all: all noise.
  const std::vector<Eigen::Vector3f> none(5, Eigen::Vector3f::Constant(nan));
  const HdbscanResult c = cluster_hdbscan(std::span<const Eigen::Vector3f>(none), hc);
  EXPECT_EQ(c.num_clusters, 0U);
  EXPECT_EQ(c.labels, std::vector<int>(5, -1));
}

/// Frames 0..2 of a generated synthetic sequence.
std::vector<Frame> synthetic_frames(const fs::path& dir, std::unique_ptr<Dataloader>& loader) {
  synth_sequence(dir);
  loader = open_dataloader("native", dir);
  std::vector<Frame> frames;
  for (std::size_t i = 0; i < 3; ++i) frames.push_back(loader->load(i));
  return frames;
}

TEST(NonFinitePoints, ClusteringOdometryAndPipelineIgnoreThem) {
  test::TempDir tmp;
  std::unique_ptr<Dataloader> loader;
  const std::vector<Frame> clean = synthetic_frames(tmp.path() / "seq", loader);
  std::vector<Frame> dirty = clean;
  std::vector<std::vector<bool>> bad(clean.size());
  for (std::size_t f = 0; f < clean.size(); ++f) dirty[f].cloud = with_non_finite_points(clean[f].cloud, bad[f]);

  // Clustering: the bad points are out of range; every other label is what the clean cloud gets.
  const LidarClusterConfig cc = pipeline_cluster_defaults();
  const LidarClusterResult a = cluster_lidar(clean[0].cloud, cc);
  const LidarClusterResult b = cluster_lidar(dirty[0].cloud, cc);
  ASSERT_GT(a.num_clusters, 3U);
  EXPECT_EQ(b.num_clusters, a.num_clusters);
  EXPECT_EQ(without_bad(b.labels, bad[0]), a.labels);
  for (std::size_t i = 0; i < bad[0].size(); ++i) {
    if (bad[0][i]) {
      EXPECT_EQ(b.roles[i], PointRole::kOutOfRange) << i;
    }
  }

  // Odometry: the same poses, also in a prior map that has bad points of its own.
  OdometryConfig oc;
  oc.num_threads = 1;
  LidarOdometry odo_clean(oc), odo_dirty(oc), loc_clean(oc), loc_dirty(oc);
  std::vector<Eigen::Vector3d> map;
  for (const auto& p : clean[0].cloud.xyz) map.push_back(p.cast<double>());
  std::vector<Eigen::Vector3d> dirty_map = map;
  dirty_map.insert(dirty_map.begin() + 10, Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0));
  dirty_map.emplace_back(0, std::numeric_limits<double>::infinity(), 0);
  loc_clean.set_prior_map(map, Eigen::Isometry3d::Identity());
  loc_dirty.set_prior_map(dirty_map, Eigen::Isometry3d::Identity());
  for (std::size_t f = 0; f < clean.size(); ++f) {
    const auto rc = odo_clean.register_frame(clean[f]);
    const auto rd = odo_dirty.register_frame(dirty[f]);
    EXPECT_TRUE(rd.T_world_lidar.isApprox(rc.T_world_lidar, 1e-12)) << f;
    EXPECT_EQ(rd.icp_iterations, rc.icp_iterations) << f;
    EXPECT_TRUE(loc_dirty.register_frame(dirty[f]).T_world_lidar.isApprox(
        loc_clean.register_frame(clean[f]).T_world_lidar, 1e-12)) << f;
  }

  // The whole pipeline: bad points get label 0, every other point the clean run's label.
  PipelineConfig pc;
  pc.odometry.num_threads = 1;
  Pipeline p_clean(loader->info(), pc, make_segmenter(pc.segmenter));
  Pipeline p_dirty(loader->info(), pc, make_segmenter(pc.segmenter));
  std::size_t labelled = 0;
  for (std::size_t f = 0; f < clean.size(); ++f) {
    const FrameResult rc = p_clean.process(clean[f]);
    const FrameResult rd = p_dirty.process(dirty[f]);
    EXPECT_TRUE(rd.T_world_lidar.isApprox(rc.T_world_lidar, 1e-12)) << f;
    EXPECT_EQ(rd.object_ids, rc.object_ids) << f;
    ASSERT_EQ(rd.instance_labels.size(), dirty[f].cloud.size());
    EXPECT_EQ(without_bad(rd.instance_labels, bad[f]), rc.instance_labels) << f;
    for (std::size_t i = 0; i < bad[f].size(); ++i) {
      if (bad[f][i]) {
        EXPECT_EQ(rd.instance_labels[i], 0U) << "frame " << f << " point " << i;
      }
    }
    labelled += static_cast<std::size_t>(std::count_if(rc.instance_labels.begin(), rc.instance_labels.end(),
                                                       [](std::uint32_t v) { return v != 0; }));
  }
  EXPECT_GT(labelled, 1000U);  // the frames do have objects
  EXPECT_EQ(to_json(p_dirty.scene_graph()), to_json(p_clean.scene_graph()));
}

// ------------------------------------------------------------------ non-UTF-8 names, end to end

TEST(NonUtf8Names, EveryCliWritesValidJsonForAFolderNameThatIsNotUtf8) {
  test::TempDir tmp;
  const fs::path root = tmp.path() / kBadName;  // the dataset folder and every output below it
  synth_sequence(root / kBadName);
  // The sequence's name comes from its folder when the manifest names none.
  nlohmann::json manifest = nlohmann::json::parse(read_text(root / kBadName / "sequence.json"));
  manifest.erase("name");
  std::ofstream(root / kBadName / "sequence.json") << manifest.dump(1);

  const fs::path out = root / ("out_" + kBadName);
  const auto run = test::run_tool(
      "snow_run", {"--dataloader", "native", (root / kBadName).string(), "--output", out.string(), "--quiet"}, 120);
  ASSERT_EQ(run.exit_code, 0) << run.err;
  const nlohmann::json graph_json = read_json(out / "4dsg.json");
  EXPECT_EQ(graph_json["source"]["sequence"], kBadNameEscaped);
  const nlohmann::json report = read_json(out / "run_report.json");
  EXPECT_EQ(report["sequence"]["name"], kBadNameEscaped);
  EXPECT_THAT(report["command_line"].dump(), HasSubstr("out_seq_\\\\xE9\\\\xFF"));
  // Names are escaped where the dataloader derives them, so the prompt text is UTF-8 as well.
  EXPECT_TRUE(is_valid_utf8(read_text(out / "prompt.txt"))) << "prompt.txt";

  // The graph reads back, and snow_prompt writes its chat request as JSON from it.
  const auto prompt = test::run_tool("snow_prompt", {"--graph", (out / "4dsg.json").string(), "--question",
                                                     "Which object is \xE9?", "--request", "openai", "--output",
                                                     (root / ("req_" + kBadName + ".json")).string()});
  ASSERT_EQ(prompt.exit_code, 0) << prompt.err;
  const nlohmann::json request = read_json(root / ("req_" + kBadName + ".json"));
  EXPECT_THAT(request.dump(), HasSubstr("\\\\xE9"));

  // snow_odometry (poses in a non-UTF-8 folder) and snow_eval (metrics JSON next to them).
  const fs::path poses = root / ("odo_" + kBadName) / "poses.txt";
  const auto odo = test::run_tool("snow_odometry", {"--dataloader", "native", (root / kBadName).string(),
                                                    "--output", poses.string(), "--diagnostics",
                                                    (root / ("odo_" + kBadName) / "diag.tsv").string()});
  ASSERT_EQ(odo.exit_code, 0) << odo.err;
  const fs::path metrics = root / ("odo_" + kBadName) / "metrics.json";
  const auto eval = test::run_tool("snow_eval", {"odometry", "--gt", (root / kBadName / "gt" / "poses_kitti.txt").string(),
                                                 "--est", poses.string(), "--json", metrics.string()});
  ASSERT_EQ(eval.exit_code, 0) << eval.err;
  EXPECT_EQ(read_json(metrics)["num_poses"], 3);
  const fs::path seg = root / ("seg_" + kBadName);
  const auto seg_eval = test::run_tool("snow_eval", {"segmentation", "--frames", "0", "--json",
                                                     (seg / "seg.json").string(), "--overlay",
                                                     (seg / "pictures").string()}, 120);
  ASSERT_EQ(seg_eval.exit_code, 0) << seg_eval.err;
  EXPECT_GT(read_json(seg / "seg.json")["masks"].get<std::size_t>(), 0U);
  EXPECT_FALSE(fs::is_empty(seg / "pictures"));
}

}  // namespace
}  // namespace snow
