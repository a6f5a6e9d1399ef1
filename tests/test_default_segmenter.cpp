// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "detail/disk_morphology.hpp"
#include "detail/zeroed_mask.hpp"
#include "snow/atomic_file.hpp"
#include "snow/default_segmenter.hpp"
#include "snow/error.hpp"
#include "snow/segmenter_factory.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {

// Disk morphology through the exact Euclidean distance transform (OpenCV), the reference the
// O(pixels) sweep in detail/disk_morphology.hpp must reproduce bit for bit.
cv::Mat1b dilate_by_distance_transform(const cv::Mat1b& mask, int r) {
  cv::Mat1f dist;
  cv::distanceTransform(mask == 0, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  cv::Mat1b out;
  out = dist <= static_cast<float>(r);
  return out;
}

cv::Mat1b erode_by_distance_transform(const cv::Mat1b& mask, int r) {
  cv::Mat1b padded;
  cv::copyMakeBorder(mask, padded, 1, 1, 1, 1, cv::BORDER_CONSTANT, cv::Scalar(0));
  cv::Mat1f dist;
  cv::distanceTransform(padded, dist, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  cv::Mat1b out;
  out = dist(cv::Rect(1, 1, mask.cols, mask.rows)) > static_cast<float>(r);
  return out;
}

TEST(DiskMorphology, EqualsThresholdedEuclideanDistanceTransform) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 300; ++trial) {
    const int w = std::uniform_int_distribution<int>(1, 90)(rng);
    const int h = std::uniform_int_distribution<int>(1, 90)(rng);
    const int r = std::uniform_int_distribution<int>(0, trial % 3 == 0 ? 70 : 12)(rng);
    cv::Mat1b mask(h, w, std::uint8_t{0});
    // Blobs (disks and boxes) plus sparse single pixels: borders, holes and thin parts.
    const int blobs = std::uniform_int_distribution<int>(0, 4)(rng);
    for (int b = 0; b < blobs; ++b) {
      const cv::Point c(std::uniform_int_distribution<int>(-5, w + 5)(rng), std::uniform_int_distribution<int>(-5, h + 5)(rng));
      const int s = std::uniform_int_distribution<int>(1, 30)(rng);
      if (b % 2 == 0) {
        cv::circle(mask, c, s, cv::Scalar(255), cv::FILLED);
      } else {
        cv::rectangle(mask, cv::Rect(c.x, c.y, s, s / 2 + 1), cv::Scalar(255), cv::FILLED);
      }
    }
    const int dots = std::uniform_int_distribution<int>(0, 20)(rng);
    for (int d = 0; d < dots; ++d) {
      const int x = std::uniform_int_distribution<int>(0, w - 1)(rng);
      const int y = std::uniform_int_distribution<int>(0, h - 1)(rng);
      mask(y, x) = trial % 2 == 0 ? 255 : 0;
    }
    const cv::Mat1b dilated = detail::dilate_disk(mask, r);
    const cv::Mat1b eroded = detail::erode_disk(mask, r);
    if (cv::countNonZero(mask) > 0) {  // OpenCV's transform has no reference distance without features
      EXPECT_EQ(cv::countNonZero(dilated != dilate_by_distance_transform(mask, r)), 0)
          << w << "x" << h << " r " << r << " trial " << trial;
    }
    EXPECT_EQ(cv::countNonZero(eroded != erode_by_distance_transform(mask, r)), 0)
        << w << "x" << h << " r " << r << " trial " << trial;
  }
  EXPECT_EQ(cv::countNonZero(detail::dilate_disk(cv::Mat1b(7, 5, std::uint8_t{0}), 3)), 0);
  EXPECT_EQ(cv::countNonZero(detail::erode_disk(cv::Mat1b(7, 5, std::uint8_t{255}), 3)), 0);
  EXPECT_EQ(cv::countNonZero(detail::erode_disk(cv::Mat1b(9, 9, std::uint8_t{255}), 3)), 9);  // 3 x 3 core
}

double iou(const cv::Mat1b& a, const cv::Mat1b& b) {
  const double inter = cv::countNonZero(a & b);
  const double uni = cv::countNonZero(a | b);
  return uni > 0 ? inter / uni : 0.0;
}

// A textured street-like background with two objects: a red car-like shape (rounded box with a
// darker window band) and a blue pole. Returns the image and fills the ground-truth masks.
cv::Mat3b synthetic_image(cv::Mat1b& car, cv::Mat1b& pole) {
  cv::Mat3b img(375, 600);
  std::mt19937 rng(5);
  std::normal_distribution<float> noise(0.F, 6.F);
  for (int r = 0; r < img.rows; ++r) {
    for (int c = 0; c < img.cols; ++c) {
      const float g = 90.F + 0.15F * static_cast<float>(r) + 10.F * std::sin(static_cast<float>(c) * 0.05F);
      img(r, c) = cv::Vec3b(cv::saturate_cast<uchar>(g + noise(rng)), cv::saturate_cast<uchar>(g + 5 + noise(rng)),
                            cv::saturate_cast<uchar>(g + noise(rng)));
    }
  }
  car = cv::Mat1b(img.size(), std::uint8_t{0});
  cv::rectangle(car, cv::Rect(180, 170, 220, 90), cv::Scalar(255), cv::FILLED);
  cv::ellipse(car, cv::Point(290, 170), cv::Size(70, 35), 0, 180, 360, cv::Scalar(255), cv::FILLED);
  pole = cv::Mat1b(img.size(), std::uint8_t{0});
  cv::rectangle(pole, cv::Rect(470, 60, 14, 250), cv::Scalar(255), cv::FILLED);
  for (int r = 0; r < img.rows; ++r) {
    for (int c = 0; c < img.cols; ++c) {
      if (car(r, c) != 0) {
        const bool window = r < 165 && r > 145;
        img(r, c) = window ? cv::Vec3b(60, 50, 40) : cv::Vec3b(cv::saturate_cast<uchar>(40 + noise(rng)), 30,
                                                                cv::saturate_cast<uchar>(190 + noise(rng)));
      } else if (pole(r, c) != 0) {
        img(r, c) = cv::Vec3b(170, cv::saturate_cast<uchar>(80 + noise(rng)), 40);
      }
    }
  }
  return img;
}

// LiDAR-like support on a mask: scan lines `ring_px` apart, a point every `step_px` on each, all at
// `depth_m`, shifted by `shift` (calibration error), skipping points with probability `drop`.
ObjectPrompt support_prompt(const cv::Mat1b& mask, float depth_m, int ring_px, int step_px, cv::Point shift,
                            double drop = 0.0) {
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> uni(0, 1);
  ObjectPrompt p;
  for (int r = ring_px / 2; r < mask.rows; r += ring_px) {
    for (int c = 0; c < mask.cols; c += step_px) {
      if (mask(r, c) == 0 || uni(rng) < drop) continue;
      p.support_px.emplace_back(static_cast<float>(c + shift.x), static_cast<float>(r + shift.y));
      p.support_depth_m.push_back(depth_m);
    }
  }
  for (std::size_t k = 0; k < 4 && k < p.support_px.size(); ++k) {
    p.points_px.push_back(p.support_px[(k * 2 + 1) * p.support_px.size() / 8]);
    p.labels.push_back(1);
  }
  p.focal_px = 720.F;
  return p;
}

constexpr ImageRefinement kMethods[] = {ImageRefinement::kWatershed, ImageRefinement::kGrabCut,
                                        ImageRefinement::kGrabCutOpenCv};

DefaultSegmenterConfig with_refinement(ImageRefinement method) {
  DefaultSegmenterConfig c;
  c.refinement = method;
  return c;
}

const char* method_name(ImageRefinement method) {
  switch (method) {
    case ImageRefinement::kWatershed: return "watershed";
    case ImageRefinement::kGrabCut: return "grabcut";
    case ImageRefinement::kGrabCutOpenCv: return "grabcut_opencv";
  }
  return "?";
}

TEST(DefaultSegmenter, MaskFromSupportMatchesObjectWithImageRefinement) {
  cv::Mat1b car, pole;
  const cv::Mat3b img = synthetic_image(car, pole);
  const std::vector<ObjectPrompt> prompts{support_prompt(car, 12.F, 5, 2, {2, -1}),
                                          support_prompt(pole, 20.F, 5, 2, {0, 0})};
  for (const ImageRefinement method : kMethods) {
    SCOPED_TRACE(method_name(method));
    const auto seg = make_default_segmenter(with_refinement(method));
    EXPECT_EQ(seg->name(), "default");
    const std::vector<MaskResult> out = seg->segment(img, prompts);
    ASSERT_EQ(out.size(), 2U);
    EXPECT_EQ(out[0].mask.size(), img.size());
    EXPECT_GT(iou(out[0].mask, car), 0.9);
    EXPECT_GT(iou(out[1].mask, pole), 0.8);
    EXPECT_EQ(cv::countNonZero(out[0].mask & out[1].mask), 0);
    for (const auto& r : out) {
      EXPECT_GT(r.score, 0.5F);
      EXPECT_LE(r.score, 1.F);
    }
  }
}

TEST(DefaultSegmenter, RefinementImprovesOnSparseShiftedSupport) {
  cv::Mat1b car, pole;
  const cv::Mat3b img = synthetic_image(car, pole);
  // Far, sparse rings with dropouts and a 3 px calibration shift.
  const std::vector<ObjectPrompt> prompts{support_prompt(car, 35.F, 7, 3, {3, 2}, 0.3)};
  DefaultSegmenterConfig geometry_only;
  geometry_only.refine_with_image = false;
  const double iou_geometry = iou(make_default_segmenter(geometry_only)->segment(img, prompts)[0].mask, car);
  EXPECT_GT(iou_geometry, 0.75);  // densification alone already closes the scan pattern
  for (const ImageRefinement method : kMethods) {
    SCOPED_TRACE(method_name(method));
    const double iou_refined =
        iou(make_default_segmenter(with_refinement(method))->segment(img, prompts)[0].mask, car);
    EXPECT_GT(iou_refined, 0.9);
    EXPECT_GT(iou_refined, iou_geometry);
  }
}

// Six prompts alternating between the car and the pole, with varied disk radii, point counts,
// offsets and depths.
std::vector<ObjectPrompt> alternating_prompts(const cv::Mat1b& car, const cv::Mat1b& pole) {
  std::vector<ObjectPrompt> prompts;
  for (int k = 0; k < 6; ++k) {
    prompts.push_back(support_prompt(k % 2 == 0 ? car : pole, 12.F + 4.F * static_cast<float>(k), 5 + k % 3, 2,
                                     {k - 2, 1 - k % 2}, 0.1 * k));
  }
  return prompts;
}

TEST(DefaultSegmenter, MasksDoNotDependOnTheThreadCount) {
  cv::Mat1b car, pole;
  const cv::Mat3b img = synthetic_image(car, pole);
  const std::vector<ObjectPrompt> prompts = alternating_prompts(car, pole);
  for (const ImageRefinement method : kMethods) {
    SCOPED_TRACE(method_name(method));
    DefaultSegmenterConfig one = with_refinement(method);
    one.num_threads = 1;
    DefaultSegmenterConfig four = with_refinement(method);
    four.num_threads = 4;
    const auto a = make_default_segmenter(one)->segment(img, prompts);
    const auto b = make_default_segmenter(four)->segment(img, prompts);
    ASSERT_EQ(a.size(), prompts.size());
    ASSERT_EQ(b.size(), prompts.size());
    for (std::size_t i = 0; i < a.size(); ++i) {
      EXPECT_EQ(cv::countNonZero(a[i].mask != b[i].mask), 0) << "object " << i;
      EXPECT_EQ(a[i].score, b[i].score) << "object " << i;
      EXPECT_GT(cv::countNonZero(a[i].mask), 0) << "object " << i;
      EXPECT_EQ(a[i].bounds_px, b[i].bounds_px) << "object " << i;
    }
  }
}

TEST(DefaultSegmenter, BoundsHoldEveryMaskPixel) {
  cv::Mat1b car, pole;
  const cv::Mat3b img = synthetic_image(car, pole);
  const std::vector<ObjectPrompt> prompts = alternating_prompts(car, pole);
  for (const ImageRefinement method : kMethods) {
    SCOPED_TRACE(method_name(method));
    for (const MaskResult& m : make_default_segmenter(with_refinement(method))->segment(img, prompts)) {
      ASSERT_EQ(m.mask.size(), img.size());
      ASSERT_FALSE(m.bounds_px.empty());
      const cv::Rect box = cv::boundingRect(m.mask);
      EXPECT_GT(box.area(), 0);
      EXPECT_EQ(box & m.bounds_px, box);  // every non-zero pixel lies inside
      cv::Mat1b outside = m.mask.clone();
      outside(m.bounds_px).setTo(0);
      EXPECT_EQ(cv::countNonZero(outside), 0);
    }
  }
}

TEST(ZeroedMask, IsAnAllZeroWritableImageSizedMask) {
  cv::Mat1b m = detail::zeroed_mask(cv::Size(1600, 900));
  ASSERT_EQ(m.size(), cv::Size(1600, 900));
  EXPECT_TRUE(m.isContinuous());
  EXPECT_EQ(cv::countNonZero(m), 0);
  m(cv::Rect(10, 20, 30, 40)).setTo(255);
  const cv::Mat1b copy = m.clone();  // a normal cv::Mat from here on
  m.release();
  EXPECT_EQ(cv::countNonZero(copy), 30 * 40);
  EXPECT_EQ(cv::boundingRect(copy), cv::Rect(10, 20, 30, 40));
  EXPECT_EQ(cv::countNonZero(detail::zeroed_mask(cv::Size(3, 2))), 0);
  EXPECT_TRUE(detail::zeroed_mask(cv::Size(0, 0)).empty());
}

TEST(DefaultSegmenter, PromptPointsOnlyUseImageEvidence) {
  cv::Mat1b car, pole;
  const cv::Mat3b img = synthetic_image(car, pole);
  ObjectPrompt p;
  p.points_px = {{250.F, 220.F}, {330.F, 200.F}, {300.F, 240.F}};
  p.labels = {1, 1, 1};
  const std::vector<MaskResult> out = make_default_segmenter()->segment(img, std::vector{p});
  EXPECT_GT(iou(out[0].mask, car), 0.6);
  ObjectPrompt box;
  box.box_px = Eigen::AlignedBox2f(Eigen::Vector2f(462, 50), Eigen::Vector2f(492, 318));
  EXPECT_GT(iou(make_default_segmenter()->segment(img, std::vector{box})[0].mask, pole), 0.7);
}

TEST(DefaultSegmenter, NegativePointsStayOutside) {
  cv::Mat1b car, pole;
  const cv::Mat3b img = synthetic_image(car, pole);
  ObjectPrompt p = support_prompt(car, 12.F, 5, 2, {0, 0});
  p.points_px.emplace_back(180.F + 5.F, 170.F + 5.F);
  p.labels.push_back(0);
  const MaskResult r = make_default_segmenter()->segment(img, std::vector{p})[0];
  EXPECT_EQ(r.mask(175, 185), 0);
}

TEST(DefaultSegmenter, EmptyAndDegeneratePrompts) {
  const cv::Mat3b flat(100, 120, cv::Vec3b(80, 80, 80));
  const auto seg = make_default_segmenter();
  EXPECT_TRUE(seg->segment(flat, {}).empty());
  ObjectPrompt none;
  const MaskResult r = seg->segment(flat, std::vector{none})[0];
  EXPECT_EQ(r.mask.size(), flat.size());
  EXPECT_EQ(cv::countNonZero(r.mask), 0);
  EXPECT_EQ(r.score, 0.F);
  // A flat image gives GrabCut no colour evidence: the support mask is kept.
  ObjectPrompt p;
  for (int v = 40; v < 60; v += 4) {
    for (int u = 30; u < 60; u += 2) p.support_px.emplace_back(static_cast<float>(u), static_cast<float>(v));
  }
  p.points_px = {{45.F, 50.F}};
  p.labels = {1};
  const MaskResult s = seg->segment(flat, std::vector{p})[0];
  EXPECT_GT(cv::countNonZero(s.mask), 500);
  EXPECT_EQ(s.mask(50, 45), 255);
  EXPECT_EQ(s.mask(90, 110), 0);
  ObjectPrompt bad;
  bad.points_px = {{1.F, 2.F}};
  EXPECT_THROW(seg->segment(flat, std::vector{bad}), std::invalid_argument);
}

TEST(DefaultSegmenter, IsDeterministic) {
  cv::Mat1b car, pole;
  const cv::Mat3b img = synthetic_image(car, pole);
  const std::vector<ObjectPrompt> prompts{support_prompt(car, 35.F, 7, 3, {3, 2}, 0.3)};
  const cv::Mat1b a = make_default_segmenter()->segment(img, prompts)[0].mask;
  const cv::Mat1b b = make_default_segmenter()->segment(img, prompts)[0].mask;
  EXPECT_EQ(cv::countNonZero(a != b), 0);
}

TEST(DefaultSegmenter, ConfigValidationNamesTheField) {
  DefaultSegmenterConfig c;
  c.grabcut_iterations = 0;
  try {
    make_default_segmenter(c);
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("default_segmenter.grabcut_iterations"), std::string::npos);
  }
}

TEST(SegmenterFactory, MakesBackendsByNameAndRejectsUnknownNames) {
  SegmenterConfig c;
  EXPECT_EQ(make_segmenter(c)->name(), "default");
  c.backend = "nope";
  try {
    make_segmenter(c);
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("default, sam2"), std::string::npos);
  }
  EXPECT_EQ(segmenter_names(), (std::vector<std::string>{"default", "sam2"}));
  c.backend = "sam2";  // no model paths: always an error (missing ORT or missing models)
  EXPECT_THROW(make_segmenter(c), Error);
}

// --- snow_segment CLI ---

class SnowSegmentCli : public ::testing::Test {
 protected:
  void SetUp() override {
    cv::Mat1b pole;
    image_ = synthetic_image(car_, pole);
    std::vector<unsigned char> png;
    cv::imencode(".png", image_, png);
    std::ofstream(dir_.path() / "img.png", std::ios::binary)
        .write(reinterpret_cast<const char*>(png.data()), static_cast<std::streamsize>(png.size()));
  }
  test::TempDir dir_;
  cv::Mat3b image_;
  cv::Mat1b car_;
};

TEST_F(SnowSegmentCli, WritesOneMaskPerPromptInOrderAndMasksJson) {
  const auto prompts = dir_.write("prompts.json", R"([
    {"points": [[250, 220], [330, 200], [300, 240]], "labels": [1, 1, 1]},
    {"points": [[477, 150], [477, 250]], "labels": [1, 1], "box": [462, 50, 492, 318]}
  ])");
  const auto out = dir_.path() / "out";
  const test::CommandResult r = test::run_tool(
      "snow_segment", {"--image", (dir_.path() / "img.png").string(), "--prompts", prompts.string(), "--output",
                       out.string()});
  ASSERT_EQ(r.exit_code, 0) << r.err;
  const cv::Mat m0 = cv::imread((out / "mask_000.png").string(), cv::IMREAD_UNCHANGED);
  const cv::Mat m1 = cv::imread((out / "mask_001.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(m0.empty());
  ASSERT_FALSE(m1.empty());
  EXPECT_EQ(m0.type(), CV_8UC1);
  EXPECT_EQ(m0.size(), image_.size());
  double lo = 0, hi = 0;
  cv::minMaxLoc(m0, &lo, &hi);
  EXPECT_EQ(lo, 0);
  EXPECT_EQ(hi, 255);
  EXPECT_EQ(cv::countNonZero((m0 != 0) & (m0 != 255)), 0);
  EXPECT_GT(iou(cv::Mat1b(m0), car_), 0.6);  // the first prompt is the car
  EXPECT_EQ(m1.at<uchar>(150, 477), 255);    // the second is the pole
  const auto doc = nlohmann::json::parse(snow::read_file(out / "masks.json"));
  EXPECT_EQ(doc.at("schema"), "libsnow.masks/1");
  EXPECT_EQ(doc.at("segmenter"), "default");
  EXPECT_EQ(doc.at("width_px"), 600);
  ASSERT_EQ(doc.at("masks").size(), 2U);
  EXPECT_EQ(doc["masks"][1]["file"], "mask_001.png");
  EXPECT_EQ(doc["masks"][0]["area_px"], cv::countNonZero(m0));
  // Same input, same bytes; masks an earlier run with more prompts left are removed, other files kept.
  const std::string first = snow::read_file(out / "masks.json");
  for (const char* name : {"mask_002.png", "mask_7.png", "mask_00x.png", "notes.txt"}) {
    snow::write_file_atomic(out / name, "x");
  }
  ASSERT_EQ(test::run_tool("snow_segment", {"--image", (dir_.path() / "img.png").string(), "--prompts",
                                            prompts.string(), "--output", out.string()})
                .exit_code,
            0);
  EXPECT_EQ(snow::read_file(out / "masks.json"), first);
  EXPECT_FALSE(std::filesystem::exists(out / "mask_002.png"));
  EXPECT_TRUE(std::filesystem::exists(out / "mask_001.png"));
  EXPECT_TRUE(std::filesystem::exists(out / "mask_7.png"));
  EXPECT_TRUE(std::filesystem::exists(out / "mask_00x.png"));
  EXPECT_TRUE(std::filesystem::exists(out / "notes.txt"));
}

TEST_F(SnowSegmentCli, BadInputsFailWithTheFileAndFieldNamed) {
  const auto img = (dir_.path() / "img.png").string();
  const auto out = (dir_.path() / "out").string();
  const auto run = [&](const std::string& json) {
    const auto p = dir_.write("p.json", json);
    return test::run_tool("snow_segment", {"--image", img, "--prompts", p.string(), "--output", out});
  };
  auto r = run(R"([{"points": [[1, 2], [3, 4]], "labels": [1]}])");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("p.json"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("[0].labels"), std::string::npos) << r.err;
  r = run(R"([{"points": [[1, "x"]], "labels": [1]}])");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("[0].points[0]"), std::string::npos) << r.err;
  r = run(R"([{"points": [[1, 2]], "labels": [2]}])");
  EXPECT_NE(r.err.find("[0].labels[0]"), std::string::npos) << r.err;
  r = run(R"([{"points": [[1, 2]], "labels": [1], "colour": 3}])");
  EXPECT_NE(r.err.find("[0].colour"), std::string::npos) << r.err;
  r = run("[{");
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("not valid JSON"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(dir_.path() / "out" / "masks.json"));
  const auto ok = dir_.write("ok.json", R"([{"points": [[10, 20]], "labels": [1]}])");
  r = test::run_tool("snow_segment", {"--image", (dir_.path() / "missing.png").string(), "--prompts", ok.string(),
                                      "--output", out});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("missing.png"), std::string::npos) << r.err;
  r = test::run_tool("snow_segment", {"--image", ok.string(), "--prompts", ok.string(), "--output", out});
  EXPECT_EQ(r.exit_code, 3);
  EXPECT_NE(r.err.find("cannot decode image"), std::string::npos) << r.err;
  r = test::run_tool("snow_segment", {"--image", img, "--prompts", ok.string(), "--output", out, "--segmenter",
                                      "bogus"});
  EXPECT_EQ(r.exit_code, 2);
  r = test::run_tool("snow_segment", {"--image", img});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_FALSE(std::filesystem::exists(dir_.path() / "out" / "masks.json"));
}

}  // namespace
}  // namespace snow
