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
#include <map>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "detail/json_text.hpp"
#include "detail/object_cap.hpp"
#include "snow/config_io.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/io.hpp"
#include "snow/pipeline.hpp"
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
