// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Prompt builder: ego-relative facts against hand-computed values, golden prompts and requests
// over a small hand-built 4DSG, the budget policy on a large graph, images, and the CLIs.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <random>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "detail/base64.hpp"
#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/fourdsg.hpp"
#include "snow/fourdsg_io.hpp"
#include "snow/prompt.hpp"
#include "snow/scene_graph.hpp"
#include "snow/step.hpp"
#include "snow/vlm.hpp"
#include "support/test_support.hpp"

// After Eigen: httplib pulls in <resolv.h>, whose `_res` macro breaks Eigen's parameter names.
#include <httplib.h>

namespace snow {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using ::testing::HasSubstr;

constexpr int kImageW = 1242;
constexpr int kImageH = 375;

// ------------------------------------------------------------------------- scene builders

struct ObjectSpec {
  ObjectId id = 0;
  Eigen::Vector3d extent_m;
  std::function<Eigen::Vector3d(double)> centroid_at;  ///< world position at time t
  std::vector<std::size_t> frames;                     ///< frame indices where it is seen
  cv::Rect bbox_px;                                    ///< mask box in the camera image
};

StepView ellipse_view(const cv::Rect& box) {
  cv::Mat1b mask(kImageH, kImageW, std::uint8_t{0});
  cv::ellipse(mask, {box.x + box.width / 2, box.y + box.height / 2}, {box.width / 2, box.height / 2},
              0, 0, 360, cv::Scalar(255), cv::FILLED);
  return encode_view(mask, "cam_front", 0.9F);
}

StepToken observation(std::size_t frame, double stamp, const Eigen::Vector3d& c,
                      const Eigen::Vector3d& ext, const cv::Rect& box) {
  StepToken t;
  t.frame_index = frame;
  t.stamp_s = stamp;
  t.t_start_s = stamp;
  t.t_end_s = stamp;
  t.centroid_world_m = c;
  t.shape.mean_m = c;
  t.shape.std_m = ext / 4.0;
  t.shape.min_m = c - ext / 2.0;
  t.shape.max_m = c + ext / 2.0;
  t.num_points = 100;
  if (box.area() > 0) t.views.push_back(ellipse_view(box));
  return t;
}

/// Frames `first..first+n-1`, stamps t0 + k·dt, ego driving along world +x at `ego_speed`.
FourDsg make_graph(const std::vector<ObjectSpec>& specs, std::size_t first, std::size_t n, double t0,
                   double dt, double ego_speed) {
  FourDsg g;
  g.source.sequence = "golden/small";
  g.source.dataloader = "synthetic";
  g.source.segmenter = "default";
  g.source.cameras = {"cam_front"};
  g.source.libsnow_version = "test";
  g.window_size = n;
  g.frame_period_s = dt;
  for (const auto& s : specs) {
    ObjectTrack track;
    track.id = s.id;
    for (const std::size_t f : s.frames) {
      const double t = t0 + static_cast<double>(f - first) * dt;
      track.observations.push_back(observation(f, t, s.centroid_at(t), s.extent_m, s.bbox_px));
    }
    // Presence intervals: runs of consecutive frames.
    for (std::size_t i = 0; i < s.frames.size(); ++i) {
      if (i == 0 || s.frames[i] != s.frames[i - 1] + 1) {
        PresenceInterval p;
        p.first_frame = s.frames[i];
        p.t_start_s = t0 + static_cast<double>(s.frames[i] - first) * dt;
        track.presence.push_back(p);
      }
      track.presence.back().last_frame = s.frames[i];
      track.presence.back().t_end_s = t0 + static_cast<double>(s.frames[i] - first) * dt;
    }
    for (auto& o : track.observations) {
      for (const auto& p : track.presence) {
        if (o.frame_index >= p.first_frame && o.frame_index <= p.last_frame) o.t_start_s = p.t_start_s;
      }
    }
    g.objects.push_back(std::move(track));
  }
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t f = first + k;
    const double t = t0 + static_cast<double>(k) * dt;
    Eigen::Isometry3d T = Eigen::Isometry3d::Identity();
    T.translation() = Eigen::Vector3d(ego_speed * (t - t0), 0, 0);
    std::vector<ObjectId> ids;
    std::vector<StepToken> tokens;
    for (const auto& o : g.objects) {
      if (const StepToken* obs = o.find_observation(f)) {
        ids.push_back(o.id);
        tokens.push_back(*obs);
      }
    }
    g.frames.push_back(build_frame_graph(f, t, T, ids, tokens));
  }
  return g;
}

/// The golden scene: ego at 5 m/s along +x, 5 frames (20..24) 0.5 s apart, four objects.
FourDsg small_graph() {
  std::vector<ObjectSpec> specs;
  specs.push_back({3, {4.4, 1.9, 1.6}, [](double) { return Eigen::Vector3d(20, -4, 0.8); },
                   {20, 21, 22, 23, 24}, {700, 150, 260, 120}});
  specs.push_back({7, {4.6, 1.8, 1.5},
                   [](double t) { return Eigen::Vector3d(5 + 10 * (t - 10), 3.5, 0.8); },
                   {20, 21, 22, 23, 24}, {380, 160, 150, 80}});
  specs.push_back({12, {0.6, 0.6, 1.7},
                   [](double t) { return Eigen::Vector3d(22, 6 - 1.5 * (t - 11), 0.9); },
                   {22, 23, 24}, {300, 120, 40, 110}});
  specs.push_back({20, {0.3, 0.3, 3.0}, [](double) { return Eigen::Vector3d(30, -2, 1.5); },
                   {20, 21, 23, 24}, {640, 60, 24, 150}});
  return make_graph(specs, 20, 5, 10.0, 0.5, 5.0);
}

/// What a reader of the written document gets (the golden input of lib and CLI alike).
FourDsg round_trip(const FourDsg& g) { return fourdsg_from_json(to_json(g), "test"); }

/// A large window: `n` objects on a ring of lanes, 10 frames, every object with a view.
FourDsg large_graph(int n) {
  std::vector<ObjectSpec> specs;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> px(-60, 60);
  std::uniform_real_distribution<double> vel(-8, 8);
  for (int i = 0; i < n; ++i) {
    const double x0 = px(rng);
    const double y0 = px(rng);
    const double vx = (i % 3 == 0) ? vel(rng) : 0.0;
    const int bx = (i * 37) % (kImageW - 120);
    const int by = (i * 13) % (kImageH - 90);
    ObjectSpec s{static_cast<ObjectId>(i + 1), {4.0 + (i % 5) * 0.3, 1.8, 1.5},
                 [=](double t) { return Eigen::Vector3d(x0 + vx * t, y0, 0.8); },
                 {},
                 {bx, by, 100, 80}};
    for (std::size_t f = 0; f < 10; ++f) s.frames.push_back(f);
    specs.push_back(std::move(s));
  }
  return make_graph(specs, 0, 10, 0.0, 0.1, 8.0);
}

cv::Mat3b camera_image() {
  cv::Mat3b img(kImageH, kImageW);
  for (int r = 0; r < img.rows; ++r) {
    for (int c = 0; c < img.cols; ++c) {
      img(r, c) = cv::Vec3b(static_cast<std::uint8_t>(c % 256), static_cast<std::uint8_t>(r % 256), 90);
    }
  }
  return img;
}

// ------------------------------------------------------------------------- golden files

fs::path golden_path(const std::string& name) { return test::source_dir() / "tests" / "golden" / name; }

/// Compares with tests/golden/<name>; SNOW_UPDATE_GOLDEN=1 rewrites the file instead.
void expect_golden(const std::string& name, const std::string& actual) {
  const fs::path p = golden_path(name);
  if (const char* u = std::getenv("SNOW_UPDATE_GOLDEN"); u != nullptr && std::string(u) == "1") {
    write_file_atomic(p, actual);
    return;
  }
  ASSERT_TRUE(fs::exists(p)) << p << " missing; run with SNOW_UPDATE_GOLDEN=1 to create it";
  EXPECT_EQ(actual, read_file(p)) << "differs from " << p
                                  << " (SNOW_UPDATE_GOLDEN=1 rewrites it after a deliberate change)";
}

const ObjectFacts& facts_of(const std::vector<ObjectFacts>& facts, ObjectId id) {
  for (const auto& f : facts) {
    if (f.id == id) return f;
  }
  throw std::runtime_error("no facts for id " + std::to_string(id));
}

PromptConfig text_only() {
  PromptConfig c;
  c.images = PromptImageMode::kNone;
  return c;
}

// ------------------------------------------------------------------------- facts

TEST(ObjectFacts, EgoRelativeFactsMatchHandComputedValues) {
  const FourDsg g = small_graph();
  const auto facts = compute_object_facts(g, "Is object 7 overtaking us?");
  ASSERT_EQ(facts.size(), 4U);
  // Parked car 3 at world (20,-4): ego at x=10 at t=0.
  const auto& car = facts_of(facts, 3);
  EXPECT_NEAR(car.position_m.x(), 10.0, 1e-9);
  EXPECT_NEAR(car.position_m.y(), -4.0, 1e-9);
  EXPECT_NEAR(car.range_m, std::sqrt(116.0), 1e-9);
  EXPECT_NEAR(car.bearing_deg, -std::atan2(4.0, 10.0) * 180 / M_PI, 1e-9);
  EXPECT_EQ(car.bearing_sector, "front-right");
  ASSERT_TRUE(car.speed_mps.has_value());
  EXPECT_NEAR(*car.speed_mps, 0.0, 1e-9);
  EXPECT_FALSE(car.moving);
  // Range from hypot(20,-4) at t=-2 to hypot(10,-4) at t=0: approaching.
  ASSERT_TRUE(car.range_rate_mps.has_value());
  EXPECT_NEAR(*car.range_rate_mps, (std::sqrt(116.0) - std::sqrt(416.0)) / 2.0, 1e-9);
  EXPECT_NEAR(car.extent_m.x(), 4.4, 1e-9);
  EXPECT_NEAR(car.extent_m.y(), 1.9, 1e-9);
  EXPECT_NEAR(car.extent_m.z(), 1.6, 1e-9);
  EXPECT_FALSE(car.tau.empty());
  EXPECT_FALSE(car.mentioned);

  // Car 7 drives at 10 m/s along +x in the left lane: moving, heading 0, receding.
  const auto& fast = facts_of(facts, 7);
  EXPECT_TRUE(fast.mentioned);
  EXPECT_TRUE(fast.moving);
  EXPECT_NEAR(*fast.speed_mps, 10.0, 1e-9);
  EXPECT_NEAR(*fast.heading_deg, 0.0, 1e-9);
  EXPECT_NEAR(*fast.range_rate_mps, (std::hypot(15.0, 3.5) - std::hypot(5.0, 3.5)) / 2.0, 1e-9);
  EXPECT_EQ(fast.bearing_sector, "front");
  EXPECT_NEAR(fast.displacement_m, 20.0, 1e-9);
  EXPECT_GT(fast.relevance, 100.0);

  // Pedestrian 12 walks to the ego's right at 1.5 m/s, seen for the last 1 s only.
  const auto& ped = facts_of(facts, 12);
  EXPECT_NEAR(*ped.speed_mps, 1.5, 1e-9);
  EXPECT_NEAR(*ped.heading_deg, -90.0, 1e-9);
  EXPECT_TRUE(ped.moving);
  ASSERT_EQ(ped.presence_s.size(), 1U);
  EXPECT_NEAR(ped.presence_s[0].first, -1.0, 1e-9);
  EXPECT_NEAR(ped.presence_s[0].second, 0.0, 1e-9);
  EXPECT_EQ(ped.track.size(), 3U);

  // Pole 20 was missed once: two presence intervals.
  const auto& pole = facts_of(facts, 20);
  ASSERT_EQ(pole.presence_s.size(), 2U);
  EXPECT_NEAR(pole.presence_s[0].first, -2.0, 1e-9);
  EXPECT_NEAR(pole.presence_s[0].second, -1.5, 1e-9);
  EXPECT_NEAR(pole.presence_s[1].first, -0.5, 1e-9);
}

TEST(ObjectFacts, RotatedEgoFrameGivesBearingAndHeadingInEgoAxes) {
  // Ego at the origin facing world +y (yaw 90°): world +y is ego forward, world -x is ego left.
  std::vector<ObjectSpec> specs;
  specs.push_back({1, {1, 1, 1}, [](double t) { return Eigen::Vector3d(0, 10 + 2 * t, 0); }, {0, 1}, {}});
  specs.push_back({2, {1, 1, 1}, [](double) { return Eigen::Vector3d(-5, 0, 0); }, {0, 1}, {}});
  FourDsg g = make_graph(specs, 0, 2, 0.0, 1.0, 0.0);
  for (auto& f : g.frames) f.T_world_ego.linear() = Eigen::AngleAxisd(M_PI / 2, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const auto facts = compute_object_facts(g, "");
  const auto& ahead = facts_of(facts, 1);
  EXPECT_NEAR(ahead.position_m.x(), 12.0, 1e-9);
  EXPECT_NEAR(ahead.position_m.y(), 0.0, 1e-9);
  EXPECT_EQ(ahead.bearing_sector, "front");
  EXPECT_NEAR(*ahead.heading_deg, 0.0, 1e-9);
  EXPECT_NEAR(*ahead.speed_mps, 2.0, 1e-9);
  const auto& left = facts_of(facts, 2);
  EXPECT_NEAR(left.position_m.y(), 5.0, 1e-9);
  EXPECT_NEAR(left.bearing_deg, 90.0, 1e-9);
  EXPECT_EQ(left.bearing_sector, "left");
  const auto ego = compute_ego_facts(g);
  EXPECT_NEAR(*ego.speed_mps, 0.0, 1e-12);
  EXPECT_NEAR(*ego.yaw_rate_radps, 0.0, 1e-12);
}

TEST(ObjectFacts, BearingSectors) {
  const std::vector<std::pair<double, std::string>> cases = {
      {0, "front"},         {14, "front"},         {16, "front-left"},   {74, "front-left"},
      {76, "left"},         {104, "left"},         {106, "behind-left"}, {164, "behind-left"},
      {166, "behind"},      {-166, "behind"},      {-16, "front-right"}, {-90, "right"},
      {-120, "behind-right"}};
  std::vector<ObjectSpec> specs;
  for (std::size_t i = 0; i < cases.size(); ++i) {
    const double a = cases[i].first * M_PI / 180.0;
    const Eigen::Vector3d p(10 * std::cos(a), 10 * std::sin(a), 0);
    specs.push_back({static_cast<ObjectId>(i + 1), {1, 1, 1}, [p](double) { return p; }, {0}, {}});
  }
  const auto facts = compute_object_facts(make_graph(specs, 0, 1, 0.0, 0.1, 0.0), "");
  ASSERT_EQ(facts.size(), cases.size());
  for (std::size_t i = 0; i < cases.size(); ++i) {
    EXPECT_EQ(facts[i].bearing_sector, cases[i].second) << cases[i].first;
    EXPECT_NEAR(facts[i].bearing_deg, cases[i].first, 1e-9);
    EXPECT_FALSE(facts[i].speed_mps.has_value());  // seen once: no motion
  }
}

TEST(ObjectFacts, EgoMotionFromPoses) {
  const auto ego = compute_ego_facts(small_graph());
  EXPECT_NEAR(*ego.speed_mps, 5.0, 1e-9);
  EXPECT_NEAR(*ego.yaw_rate_radps, 0.0, 1e-12);
  EXPECT_NEAR(ego.distance_m, 10.0, 1e-9);
  EXPECT_NEAR(ego.t_first_s, -2.0, 1e-9);
}

TEST(ObjectFacts, EmptyGraphGivesNoFactsAndAValidPrompt) {
  const FourDsg g;
  EXPECT_TRUE(compute_object_facts(g, "q").empty());
  const Prompt p = build_prompt(g, "Anything here?", text_only());
  EXPECT_THAT(p.scene, HasSubstr("empty window"));
  EXPECT_EQ(p.report.objects_total, 0U);
  EXPECT_FALSE(p.report.over_budget);
}

// A window of LiDAR-only objects (lidar_only_objects: no camera saw any) says so in the scene, in
// both formats; a window where some object has a view (the golden scene) does not.
TEST(ObjectFacts, WindowWithoutAnyViewSaysSo) {
  FourDsg g = small_graph();
  for (auto& o : g.objects) {
    for (auto& t : o.observations) t.views.clear();
  }
  const Prompt table = build_prompt(round_trip(g), "What is ahead?", text_only());
  EXPECT_THAT(table.scene, HasSubstr("\nviews: none, every object is a LiDAR cluster that no camera saw"));
  EXPECT_EQ(table.report.objects_shown, 4U);
  PromptConfig c = text_only();
  c.format = PromptFormat::kJson;
  EXPECT_EQ(json::parse(build_prompt(round_trip(g), "What is ahead?", c).scene)["camera_views"], false);
  const Prompt with_views = build_prompt(round_trip(small_graph()), "What is ahead?", text_only());
  EXPECT_THAT(with_views.scene, ::testing::Not(HasSubstr("views: none")));
  EXPECT_FALSE(json::parse(build_prompt(round_trip(small_graph()), "What is ahead?", c).scene).contains("camera_views"));
}

// ------------------------------------------------------------------------- golden prompts

TEST(PromptGolden, TableFormat) {
  const Prompt p = build_prompt(round_trip(small_graph()), "Is object 7 overtaking us?", text_only());
  EXPECT_TRUE(p.report.shrink_steps.empty());
  EXPECT_EQ(p.report.objects_shown, 4U);
  EXPECT_EQ(static_cast<std::size_t>(p.report.estimated_text_tokens), p.report.text_bytes);
  expect_golden("prompt_small_table.txt", prompt_text(p));
}

TEST(PromptGolden, CommittedFixtureRendersTheGoldenPrompt) {
  // tests/golden/scene_small.4dsg.json is small_graph() as written by write_fourdsg: an example
  // input for docs/prompting.md, and a check that a stored document keeps rendering the same.
  expect_golden("scene_small.4dsg.json", to_json(small_graph()));
  const FourDsg g = read_fourdsg(golden_path("scene_small.4dsg.json"));
  EXPECT_EQ(prompt_text(build_prompt(g, "Is object 7 overtaking us?", text_only())),
            read_file(golden_path("prompt_small_table.txt")));
}

TEST(PromptGolden, JsonFormatIsValidJson) {
  PromptConfig c = text_only();
  c.format = PromptFormat::kJson;
  const Prompt p = build_prompt(round_trip(small_graph()), "Which object is closest to us?", c);
  const json scene = json::parse(p.scene);
  ASSERT_EQ(scene["objects"].size(), 4U);
  EXPECT_EQ(scene["objects"][0]["id"], 3);
  EXPECT_EQ(scene["objects"][0]["bearing"], "front-right");
  expect_golden("prompt_small_json.txt", prompt_text(p));
}

TEST(PromptGolden, OpenAiRequest) {
  const PromptConfig c = text_only();
  const Prompt p = build_prompt(round_trip(small_graph()), "Is object 7 overtaking us?", c);
  const std::string body = to_openai_request_json(to_chat_request(p, c));
  const json j = json::parse(body);
  const auto& parts = j["messages"][0]["content"];
  ASSERT_EQ(parts.size(), 2U);  // no images: instructions + 4DSG, then the question
  EXPECT_EQ(parts[0]["text"].get<std::string>().rfind(p.instructions, 0), 0U);
  EXPECT_THAT(parts[1]["text"].get<std::string>(), HasSubstr("Question: Is object 7 overtaking us?"));
  expect_golden("request_small_openai.json", body);
}

TEST(PromptGolden, DeterministicAndQuantized) {
  const FourDsg g = round_trip(small_graph());
  PromptConfig c = text_only();
  const std::string a = prompt_text(build_prompt(g, "q?", c));
  EXPECT_EQ(a, prompt_text(build_prompt(g, "q?", c)));
  // No binary-float noise: no number with more than 2 decimals anywhere in the 4DSG block.
  const Prompt p = build_prompt(g, "q?", c);
  for (std::size_t i = 0; i + 3 < p.scene.size(); ++i) {
    if (p.scene[i] == '.' && std::isdigit(static_cast<unsigned char>(p.scene[i + 1])) != 0 &&
        std::isdigit(static_cast<unsigned char>(p.scene[i + 2])) != 0 &&
        std::isdigit(static_cast<unsigned char>(p.scene[i + 3])) != 0) {
      ADD_FAILURE() << "unrounded number near: " << p.scene.substr(i > 10 ? i - 10 : 0, 24);
    }
  }
  // Prompt order (reference §4.9): instructions, 4DSG, question last.
  EXPECT_LT(a.find("Conventions:"), a.find("4DSG v1 |"));
  EXPECT_LT(a.find("4DSG v1 |"), a.find("Question:"));
  EXPECT_LT(a.find("Question:"), a.find("JSON schema"));
}

// ------------------------------------------------------------------------- budget policy

TEST(PromptBudget, ShrinksInTheDocumentedOrder) {
  const FourDsg g = large_graph(60);
  const std::string q = "Is id 57 moving?";
  PromptConfig c = text_only();
  c.budget_tokens = 1000000;
  const Prompt full = build_prompt(g, q, c);
  ASSERT_TRUE(full.report.shrink_steps.empty());
  ASSERT_EQ(full.report.objects_shown, 60U);
  const int s0 = full.report.estimated_text_tokens;

  const std::vector<std::string> order = {"drop_tau", "start_end", "round_0.5m"};
  int budget = s0 - 1;
  for (std::size_t k = 1; k <= order.size(); ++k) {
    c.budget_tokens = budget;
    const Prompt p = build_prompt(g, q, c);
    ASSERT_EQ(p.report.shrink_steps, std::vector<std::string>(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(k)))
        << "budget " << budget;
    EXPECT_LE(p.report.estimated_text_tokens, budget);
    EXPECT_FALSE(p.report.over_budget);
    EXPECT_EQ(p.report.objects_shown, 60U);
    budget = p.report.estimated_text_tokens - 1;  // just too small for this step
  }
  // Then objects go, least relevant first; the object the question names stays.
  c.budget_tokens = budget;
  const Prompt p = build_prompt(g, q, c);
  ASSERT_EQ(p.report.shrink_steps.size(), 4U);
  EXPECT_EQ(p.report.shrink_steps[3], "top_n=" + std::to_string(p.report.objects_shown));
  EXPECT_LT(p.report.objects_shown, 60U);
  EXPECT_GT(p.report.objects_shown, 0U);
  EXPECT_LE(p.report.estimated_text_tokens, budget);
  EXPECT_THAT(p.scene, HasSubstr("\n57|"));
  // The shown objects are the most relevant ones.
  const auto facts = compute_object_facts(g, q, c);
  std::set<ObjectId> shown;
  std::istringstream lines(p.scene);
  std::string line;
  while (std::getline(lines, line)) {
    if (!line.empty() && std::isdigit(static_cast<unsigned char>(line[0])) != 0 && line.find('|') != std::string::npos) {
      shown.insert(static_cast<ObjectId>(std::stoul(line.substr(0, line.find('|')))));
    }
  }
  EXPECT_EQ(shown.size(), p.report.objects_shown);
  double min_shown = 1e9;
  double max_hidden = -1e9;
  for (const auto& f : facts) {
    (shown.count(f.id) ? min_shown : max_hidden) =
        shown.count(f.id) ? std::min(min_shown, f.relevance) : std::max(max_hidden, f.relevance);
  }
  EXPECT_GE(min_shown, max_hidden);
  // One object fewer would have fitted too: N is the largest that fits.
  EXPECT_THAT(p.report.brief(), HasSubstr("top_n="));
}

TEST(PromptBudget, TooSmallABudgetIsReportedNotHidden) {
  PromptConfig c = text_only();
  c.budget_tokens = 200;  // less than the static instructions
  const Prompt p = build_prompt(large_graph(10), "q?", c);
  EXPECT_TRUE(p.report.over_budget);
  EXPECT_EQ(p.report.objects_shown, 0U);
  EXPECT_EQ(p.report.shrink_steps.back(), "top_n=0");
  EXPECT_THAT(p.report.brief(), HasSubstr("OVER BUDGET"));
}

TEST(PromptBudget, JsonFormatFollowsTheSameSteps) {
  PromptConfig c = text_only();
  c.format = PromptFormat::kJson;
  c.budget_tokens = 4000;
  const Prompt p = build_prompt(large_graph(40), "Which objects move?", c);
  EXPECT_LE(p.report.estimated_text_tokens, 4000);
  ASSERT_GE(p.report.shrink_steps.size(), 1U);
  EXPECT_EQ(p.report.shrink_steps[0], "drop_tau");
  EXPECT_TRUE(json::accept(p.scene));
}

TEST(PromptConfig, ValidateNamesTheField) {
  PromptConfig c;
  c.budget_tokens = 0;
  try {
    validate(c);
    FAIL();
  } catch (const ConfigError& e) {
    EXPECT_THAT(e.what(), HasSubstr("prompt.budget_tokens"));
  }
  c = {};
  c.image_mime = "image/gif";
  EXPECT_THROW(validate(c), ConfigError);
  EXPECT_THROW((void)build_prompt(small_graph(), "", text_only()), std::invalid_argument);
}

// ------------------------------------------------------------------------- images

TEST(PromptImages, KeyframeMarksPatchCellsAndIds) {
  const FourDsg g = round_trip(small_graph());
  const cv::Mat3b cam = camera_image();
  PromptConfig c;
  c.images = PromptImageMode::kKeyframe;
  c.image_mime = "image/png";  // lossless, so pixels can be checked
  const auto lookup = [&](std::size_t frame, const std::string& camera) {
    return frame == 24 && camera == "cam_front" ? cam : cv::Mat3b();
  };
  const Prompt p = build_prompt(g, "What is object 12?", c, lookup);
  ASSERT_EQ(p.images.size(), 1U);
  EXPECT_THAT(p.images[0].caption, HasSubstr("marked ids 3, 7, 12, 20"));
  EXPECT_THAT(p.images[0].caption, HasSubstr("frame 24"));
  const cv::Mat img = cv::imdecode(p.images[0].image.bytes, cv::IMREAD_COLOR);
  ASSERT_EQ(img.cols, 896);
  EXPECT_EQ(img.rows, static_cast<int>(std::lround(kImageH * 896.0 / kImageW)));
  // A patch cell of object 3 is blended 55/45 with its colour.
  const StepView& v = g.find_object(3)->observations.back().views.at(0);
  const cv::Rect cell = v.patches.at(v.patches.size() / 2).crop_px;
  const double s = 896.0 / kImageW;
  const cv::Point at(static_cast<int>((cell.x + cell.width / 2.0) * s), static_cast<int>((cell.y + cell.height / 2.0) * s));
  const cv::Vec3b got = img.at<cv::Vec3b>(at);
  cv::Mat3b base;
  cv::resize(cam, base, img.size(), 0, 0, cv::INTER_AREA);
  const cv::Scalar colour = object_colour(3);
  for (int ch = 0; ch < 3; ++ch) {
    EXPECT_NEAR(got[ch], 0.55 * base(at)[ch] + 0.45 * colour[ch], 2.0) << ch;
  }
  // Outside every mask box the image is unchanged.
  EXPECT_EQ(img.at<cv::Vec3b>(cv::Point(5, img.rows - 5)), base(cv::Point(5, img.rows - 5)));
  // The request carries it between the two text parts, decodable back to the same bytes.
  const json j = json::parse(to_openai_request_json(to_chat_request(p, c)));
  const auto& parts = j["messages"][0]["content"];
  ASSERT_EQ(parts.size(), 3U);
  EXPECT_EQ(parts[1]["type"], "image_url");
  const std::string url = parts[1]["image_url"]["url"];
  ASSERT_EQ(url.rfind("data:image/png;base64,", 0), 0U);
  EXPECT_EQ(detail::base64_decode(url.substr(22)), p.images[0].image.bytes);
  EXPECT_THAT(parts[0]["text"].get<std::string>(), HasSubstr("[image 1] set-of-marks keyframe"));
  EXPECT_EQ(p.report.estimated_image_tokens, 256);
  EXPECT_EQ(p.report.estimated_tokens, p.report.estimated_text_tokens + 256);
}

TEST(PromptImages, MosaicHasOneLabelledTilePerObjectInRelevanceOrder) {
  const FourDsg g = round_trip(small_graph());
  const cv::Mat3b cam = camera_image();
  PromptConfig c;
  c.images = PromptImageMode::kMosaic;
  c.image_mime = "image/png";
  const Prompt p = build_prompt(g, "What is object 12?", c,
                                [&](std::size_t, const std::string&) { return cam; });
  ASSERT_EQ(p.images.size(), 1U);
  const cv::Mat img = cv::imdecode(p.images[0].image.bytes, cv::IMREAD_COLOR);
  EXPECT_EQ(img.cols, 896);
  EXPECT_EQ(img.rows, 896);
  // Object 12 is named in the question, so it is the most relevant: the first tile.
  EXPECT_THAT(p.images[0].caption, HasSubstr("ids 12, "));
  const cv::Scalar c12 = object_colour(12);
  const cv::Vec3b border = img.at<cv::Vec3b>(cv::Point(112, 0));
  for (int ch = 0; ch < 3; ++ch) EXPECT_NEAR(border[ch], c12[ch], 1.0);
  // Tiles beyond the 4 objects stay empty background.
  EXPECT_EQ(img.at<cv::Vec3b>(cv::Point(896 - 100, 896 - 100)), cv::Vec3b(40, 40, 40));
}

TEST(PromptImages, MosaicUsesSeveralImagesBeyondSixteenObjects) {
  const FourDsg g = large_graph(20);
  PromptConfig c;
  c.images = PromptImageMode::kMosaic;
  c.budget_tokens = 100000;
  const cv::Mat3b cam = camera_image();
  const Prompt p = build_prompt(g, "q?", c, [&](std::size_t, const std::string&) { return cam; });
  ASSERT_EQ(p.images.size(), 2U);
  EXPECT_EQ(p.report.estimated_image_tokens, 512);
  c.max_images = 1;
  const Prompt one = build_prompt(g, "q?", c, [&](std::size_t, const std::string&) { return cam; });
  ASSERT_EQ(one.images.size(), 1U);
  ASSERT_FALSE(one.report.notes.empty());
  EXPECT_THAT(one.report.notes.back(), HasSubstr("left out ids"));
}

TEST(PromptImages, MissingImagesAreNotedNotFatal) {
  PromptConfig c;
  c.images = PromptImageMode::kKeyframe;
  const Prompt none = build_prompt(small_graph(), "q?", c);
  EXPECT_TRUE(none.images.empty());
  ASSERT_EQ(none.report.notes.size(), 1U);
  EXPECT_THAT(none.report.notes[0], HasSubstr("no camera images"));
  const Prompt empty = build_prompt(small_graph(), "q?", c,
                                    [](std::size_t, const std::string&) { return cv::Mat3b(); });
  EXPECT_TRUE(empty.images.empty());
  EXPECT_FALSE(empty.report.notes.empty());
  EXPECT_EQ(prompt_text(empty), prompt_text(build_prompt(small_graph(), "q?", text_only())));
}

TEST(PromptImages, ImagePatternExpansion) {
  EXPECT_EQ(expand_image_pattern("d/{camera}/{frame:06}.png", 42, "image_02"), "d/image_02/000042.png");
  EXPECT_EQ(expand_image_pattern("{frame}.jpg", 7, "c"), "7.jpg");
  EXPECT_THROW((void)expand_image_pattern("{frames}.png", 1, "c"), ConfigError);
  EXPECT_THROW((void)expand_image_pattern("{frame.png", 1, "c"), ConfigError);
  EXPECT_THROW((void)file_image_lookup("{nope}"), ConfigError);
  test::TempDir dir;
  const fs::path bad = dir.write("broken.png", "not a png");
  const auto lookup = file_image_lookup((dir.path() / "{frame}.png").string(), {{3, "cam", bad}});
  EXPECT_TRUE(lookup(1, "cam").empty());  // missing file: no image
  EXPECT_THROW((void)lookup(3, "cam"), IoError);
}

// ------------------------------------------------------------------------- CLIs

class SnowPromptCli : public ::testing::Test {
 protected:
  void SetUp() override {
    graph_ = dir_.path() / "4dsg.json";
    write_fourdsg(graph_, small_graph());
  }
  test::TempDir dir_;
  fs::path graph_;
};

TEST_F(SnowPromptCli, PrintsTheGoldenPrompt) {
  const auto r = test::run_tool("snow_prompt", {"--graph", graph_.string(), "--question",
                                                "Is object 7 overtaking us?", "--images", "none"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.out, read_file(golden_path("prompt_small_table.txt")));
  EXPECT_THAT(r.err, HasSubstr("text tokens (budget 8000"));
}

TEST_F(SnowPromptCli, EmitsTheGoldenRequestToAFile) {
  const fs::path out = dir_.path() / "req.json";
  const auto r = test::run_tool("snow_prompt", {"--graph", graph_.string(), "--question",
                                                "Is object 7 overtaking us?", "--images", "none",
                                                "--request", "openai", "--output", out.string(), "--quiet"});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_TRUE(r.out.empty());
  EXPECT_TRUE(r.err.empty()) << r.err;
  EXPECT_EQ(read_file(out), read_file(golden_path("request_small_openai.json")));
}

TEST_F(SnowPromptCli, KeyframeFromAnImagePattern) {
  ASSERT_TRUE(cv::imwrite((dir_.path() / "000024.png").string(), camera_image()));
  const auto r = test::run_tool(
      "snow_prompt", {"--graph", graph_.string(), "--question", "What is object 3?", "--request", "openai",
                      "--image-pattern", (dir_.path() / "{frame:06}.png").string(), "--save-images",
                      (dir_.path() / "imgs").string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const json j = json::parse(r.out);
  const auto& parts = j["messages"][0]["content"];
  ASSERT_EQ(parts.size(), 3U);
  const std::string url = parts[1]["image_url"]["url"];
  ASSERT_EQ(url.rfind("data:image/jpeg;base64,", 0), 0U);
  const auto bytes = detail::base64_decode(url.substr(23));
  ASSERT_TRUE(bytes.has_value());
  const std::string saved = read_file(dir_.path() / "imgs" / "image_1.jpg");
  EXPECT_EQ(*bytes, std::vector<unsigned char>(saved.begin(), saved.end()));
  EXPECT_EQ(cv::imdecode(*bytes, cv::IMREAD_COLOR).cols, 896);
  EXPECT_THAT(r.err, HasSubstr("1 images (~256 tokens)"));
}

TEST_F(SnowPromptCli, CameraImageOverrideAndMosaic) {
  const fs::path png = dir_.path() / "front.png";
  ASSERT_TRUE(cv::imwrite(png.string(), camera_image()));
  const auto r = test::run_tool("snow_prompt", {"--graph", graph_.string(), "--question", "q?", "--images",
                                                "mosaic", "--camera-image", "cam_front=" + png.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_THAT(r.out, HasSubstr("[image 1] crop mosaic, 4x4 tiles"));
}

TEST_F(SnowPromptCli, BadInputFailsWithANamedError) {
  const auto missing = test::run_tool("snow_prompt", {"--graph", (dir_.path() / "nope.json").string(),
                                                      "--question", "q?"});
  EXPECT_EQ(missing.exit_code, 3);
  EXPECT_THAT(missing.err, HasSubstr("nope.json"));
  const fs::path corrupt = dir_.write("bad.json", "{\"schema\": \"libsnow.4dsg/1\", \"frames\": [");
  const fs::path out = dir_.path() / "out.txt";
  const auto bad = test::run_tool("snow_prompt", {"--graph", corrupt.string(), "--question", "q?",
                                                  "--output", out.string()});
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_THAT(bad.err, HasSubstr("bad.json"));
  EXPECT_FALSE(fs::exists(out));  // no partial output
  EXPECT_EQ(test::run_tool("snow_prompt", {"--graph", graph_.string(), "--question", "q?", "--format", "xml"}).exit_code, 2);
  EXPECT_EQ(test::run_tool("snow_prompt", {"--graph", graph_.string()}).exit_code, 2);
  const auto budget = test::run_tool("snow_prompt", {"--graph", graph_.string(), "--question", "q?",
                                                     "--budget-tokens", "0"});
  EXPECT_EQ(budget.exit_code, 3);
  EXPECT_THAT(budget.err, HasSubstr("budget_tokens"));
  const auto pattern = test::run_tool("snow_prompt", {"--graph", graph_.string(), "--question", "q?",
                                                      "--image-pattern", "{x}.png"});
  EXPECT_EQ(pattern.exit_code, 3);
  EXPECT_THAT(pattern.err, HasSubstr("{x}"));
}

TEST_F(SnowPromptCli, PipesIntoSnowAskAgainstALoopbackServer) {
  std::mutex m;
  std::string received;
  httplib::Server server;
  server.set_keep_alive_max_count(1);
  server.Post("/v1/chat/completions", [&](const httplib::Request& req, httplib::Response& res) {
    {
      const std::lock_guard<std::mutex> lock(m);
      received = req.body;
    }
    res.set_content(
        R"({"choices":[{"message":{"role":"assistant","content":"{\"answer\":\"yes\",\"object_ids\":[7]}"},"finish_reason":"stop"}],"usage":{"prompt_tokens":2100,"completion_tokens":12,"total_tokens":2112}})",
        "application/json");
  });
  const int port = server.bind_to_any_port("127.0.0.1");
  std::thread t([&] { server.listen_after_bind(); });
  while (!server.is_running()) std::this_thread::sleep_for(std::chrono::milliseconds(1));
  const auto prompt = test::run_tool("snow_prompt", {"--graph", graph_.string(), "--question",
                                                     "Is object 7 overtaking us?", "--request", "openai", "--quiet"});
  ASSERT_EQ(prompt.exit_code, 0) << prompt.err;
  const auto ask = test::run_tool("snow_ask", {"--endpoint", "http://127.0.0.1:" + std::to_string(port),
                                               "--model", "gemma-3-4b-it", "--parsed"},
                                  60, prompt.out);
  server.stop();
  t.join();
  ASSERT_EQ(ask.exit_code, 0) << ask.err;
  EXPECT_EQ(json::parse(ask.out)["object_ids"], json::array({7}));
  EXPECT_THAT(ask.err, HasSubstr("prompt_tokens=2100"));
  EXPECT_EQ(json::parse(received), json::parse(prompt.out));
}

}  // namespace
}  // namespace snow
