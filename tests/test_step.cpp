// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/step.hpp"

#include <cmath>
#include <set>

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>
#include <random>

#include "detail/mask_util.hpp"
#include "snow/error.hpp"

namespace snow {
namespace {

TEST(GridCellRect, TilesTheImageExactly) {
  // 100 x 37 is divisible by neither 16 nor 16: cells must still cover every pixel once.
  cv::Mat1i hits(37, 100, 0);
  for (int r = 0; r < 16; ++r) {
    for (int c = 0; c < 16; ++c) {
      const cv::Rect rect = grid_cell_rect(100, 37, 16, 16, r, c);
      hits(rect) += 1;
    }
  }
  for (int y = 0; y < hits.rows; ++y) {
    for (int x = 0; x < hits.cols; ++x) ASSERT_EQ(hits(y, x), 1) << x << "," << y;
  }
  EXPECT_EQ(grid_cell_rect(160, 160, 16, 16, 2, 3), cv::Rect(30, 20, 10, 10));
}

TEST(MaskBoundingRect, MatchesOpenCvOnRandomMasks) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 200; ++trial) {
    const int w = 1 + static_cast<int>(rng() % 70);
    const int h = 1 + static_cast<int>(rng() % 40);
    cv::Mat1b mask(h, w, std::uint8_t{0});
    const int n = static_cast<int>(rng() % 4);  // 0 .. 3 set pixels or blobs
    for (int k = 0; k < n; ++k) {
      const cv::Point p(static_cast<int>(rng() % static_cast<unsigned>(w)), static_cast<int>(rng() % static_cast<unsigned>(h)));
      if (k % 2 == 0) {
        mask(p) = 255;
      } else {
        cv::circle(mask, p, static_cast<int>(rng() % 5), cv::Scalar(1), cv::FILLED);
      }
    }
    EXPECT_EQ(detail::nonzero_bounding_rect(mask), cv::boundingRect(mask)) << w << "x" << h << " trial " << trial;
    // Read only inside bounds that hold every non-zero pixel: the same box.
    const cv::Rect box = cv::boundingRect(mask);
    if (box.area() > 0) {
      const cv::Rect bounds = (box + cv::Size(6, 4) - cv::Point(3, 1)) & cv::Rect(0, 0, w, h);
      EXPECT_EQ(detail::nonzero_bounding_rect(mask, bounds), box) << w << "x" << h << " trial " << trial;
      EXPECT_EQ(detail::nonzero_bounding_rect(mask, box + cv::Size(100, 100)), box);  // clipped to the mask
    }
  }
  EXPECT_EQ(detail::nonzero_bounding_rect(cv::Mat1b()), cv::Rect());
}

TEST(EncodeView, BoundsOnlyLimitWhatIsRead) {
  cv::Mat1b mask(90, 160, std::uint8_t{0});
  cv::circle(mask, cv::Point(70, 40), 17, cv::Scalar(255), cv::FILLED);
  mask(cv::Rect(60, 10, 30, 5)).setTo(255);
  const cv::Mat3b bgr(mask.size(), cv::Vec3b(10, 200, 90));
  const cv::Rect bounds(40, 5, 60, 60);
  for (const cv::Rect& b : {bounds, cv::Rect(0, 0, 160, 90), cv::Rect()}) {
    const StepView v = encode_view(mask, "cam", 0.5F, {}, b);
    const StepView ref = encode_view(mask, "cam", 0.5F);
    EXPECT_EQ(v.mask_area_px, ref.mask_area_px);
    EXPECT_EQ(v.mask_bbox_px, ref.mask_bbox_px);
    ASSERT_EQ(v.patches.size(), ref.patches.size());
    for (std::size_t k = 0; k < v.patches.size(); ++k) {
      EXPECT_EQ(v.patches[k].cell, ref.patches[k].cell);
      EXPECT_EQ(v.patches[k].overlap, ref.patches[k].overlap);
    }
    std::vector<double> h;
    std::vector<double> h_ref;
    accumulate_colour_histogram(bgr, mask, h, b);
    accumulate_colour_histogram(bgr, mask, h_ref);
    EXPECT_EQ(h, h_ref);
  }
}

TEST(EncodeView, MaskCoveringExactlyKnownCellsYieldsExactlyThoseTokens) {
  // 320 x 160 image: cells are 20 x 10 pixels.
  cv::Mat1b mask(160, 320, static_cast<unsigned char>(0));
  const std::set<std::pair<int, int>> cells{{0, 0}, {5, 3}, {5, 4}, {6, 3}, {15, 15}};
  for (const auto& [r, c] : cells) mask(grid_cell_rect(320, 160, 16, 16, r, c)).setTo(255);
  // Partial coverage that must stay below the threshold: exactly half of cell (9, 9) (not > 0.5)
  // and a quarter of cell (10, 2).
  const cv::Rect half = grid_cell_rect(320, 160, 16, 16, 9, 9);
  mask(cv::Rect(half.x, half.y, half.width / 2, half.height)).setTo(255);
  const cv::Rect quarter = grid_cell_rect(320, 160, 16, 16, 10, 2);
  mask(cv::Rect(quarter.x, quarter.y, quarter.width / 2, quarter.height / 2)).setTo(255);

  const StepView v = encode_view(mask, "cam", 0.9F);
  ASSERT_EQ(v.patches.size(), cells.size());
  std::set<std::pair<int, int>> got;
  for (const auto& p : v.patches) {
    got.insert({p.row, p.col});
    EXPECT_EQ(p.cell, p.row * 16 + p.col);
    EXPECT_FLOAT_EQ(p.overlap, 1.0F);
    EXPECT_EQ(p.crop_px, grid_cell_rect(320, 160, 16, 16, p.row, p.col));
  }
  EXPECT_EQ(got, cells);
  for (std::size_t i = 1; i < v.patches.size(); ++i) EXPECT_LT(v.patches[i - 1].cell, v.patches[i].cell);
  EXPECT_EQ(v.mask_area_px, 5 * 200 + 100 + 50);
  EXPECT_EQ(v.mask_bbox_px, cv::Rect(0, 0, 320, 160));
  EXPECT_EQ(v.camera, "cam");
  EXPECT_EQ(v.image_width_px, 320);

  // Slightly more than half of cell (9, 9) makes it a token.
  mask(cv::Rect(half.x + half.width / 2, half.y, 1, half.height)).setTo(255);
  const StepView v2 = encode_view(mask, "cam", 0.9F);
  ASSERT_EQ(v2.patches.size(), cells.size() + 1);
}

TEST(EncodeView, IouRuleAndThresholdAreConfigurable) {
  cv::Mat1b mask(160, 160, static_cast<unsigned char>(0));
  mask(grid_cell_rect(160, 160, 16, 16, 3, 3)).setTo(255);
  mask(grid_cell_rect(160, 160, 16, 16, 3, 4)).setTo(255);
  StepConfig iou;
  iou.rule = PatchOverlapRule::kIou;
  // IoU of a fully covered cell = 100 / 200 = 0.5: not > 0.5.
  EXPECT_TRUE(encode_view(mask, "c", 1.F, iou).patches.empty());
  iou.threshold = 0.4;
  const StepView v = encode_view(mask, "c", 1.F, iou);
  ASSERT_EQ(v.patches.size(), 2U);
  EXPECT_FLOAT_EQ(v.patches[0].overlap, 0.5F);
  StepConfig bad;
  bad.grid_rows = 0;
  EXPECT_THROW(validate(bad), ConfigError);
}

TEST(ShapeToken, MatchesNumpyHandComputation) {
  const std::vector<Eigen::Vector3d> p{{1, 2, 3}, {2, 4, 3}, {4, 8, 3}, {5, 2, 7}};
  const ShapeToken s = shape_token(p);
  // numpy: p.mean(0) = [3, 4, 4]; p.std(0) (ddof=0) = [sqrt(2.5), sqrt(6), sqrt(3)].
  EXPECT_DOUBLE_EQ(s.mean_m.x(), 3.0);
  EXPECT_DOUBLE_EQ(s.mean_m.y(), 4.0);
  EXPECT_DOUBLE_EQ(s.mean_m.z(), 4.0);
  EXPECT_NEAR(s.std_m.x(), std::sqrt(2.5), 1e-12);
  EXPECT_NEAR(s.std_m.y(), std::sqrt(6.0), 1e-12);
  EXPECT_NEAR(s.std_m.z(), std::sqrt(3.0), 1e-12);
  EXPECT_EQ(s.min_m, Eigen::Vector3d(1, 2, 3));
  EXPECT_EQ(s.max_m, Eigen::Vector3d(5, 8, 7));
  EXPECT_EQ(s.extent_m(), Eigen::Vector3d(4, 6, 4));
  const ShapeToken empty = shape_token({});
  EXPECT_EQ(empty.mean_m, Eigen::Vector3d::Zero());
}

TEST(EncodeStep, MapsPointsToWorldAndBuildsHistogram) {
  PointCloud cloud;
  cloud.xyz = {{1, 0, 0}, {3, 0, 0}, {100, 100, 100}, {2, 2, 0}};
  Eigen::Isometry3d T_world_lidar = Eigen::Isometry3d::Identity();
  T_world_lidar.translation() = Eigen::Vector3d(10, 0, 1);
  ObjectObservation obs;
  obs.point_indices = {3, 0, 1, 0};
  ObjectView view;
  view.camera = "b";
  view.mask = cv::Mat1b(32, 32, static_cast<unsigned char>(0));
  view.mask(cv::Rect(0, 0, 4, 4)).setTo(255);
  view.bgr = cv::Mat3b(32, 32, cv::Vec3b(255, 0, 0));
  view.score = 0.5F;
  ObjectView view_a = view;
  view_a.camera = "a";
  view_a.bgr = cv::Mat3b(32, 32, cv::Vec3b(0, 0, 255));
  obs.views = {view, view_a};
  const StepToken t = encode_step(4, 0.4, cloud, T_world_lidar, obs);
  EXPECT_EQ(t.point_indices, (std::vector<std::uint32_t>{0, 1, 3}));
  EXPECT_EQ(t.num_points, 3);
  EXPECT_TRUE(t.centroid_world_m.isApprox(Eigen::Vector3d(12, 2.0 / 3.0, 1)));
  EXPECT_EQ(t.shape.min_m, Eigen::Vector3d(11, 0, 1));
  ASSERT_EQ(t.views.size(), 2U);
  EXPECT_EQ(t.views[0].camera, "a");
  EXPECT_EQ(t.views[0].patches.size(), 2U * 2U);  // 4x4 px mask, 2x2 px cells
  ASSERT_EQ(t.colour_histogram.size(), static_cast<std::size_t>(kColourHistogramBins));
  EXPECT_FLOAT_EQ(t.colour_histogram[3 * 16], 0.5F);  // pure blue (B = 255)
  EXPECT_FLOAT_EQ(t.colour_histogram[3], 0.5F);       // pure red
  EXPECT_DOUBLE_EQ(t.t_start_s, 0.4);
  EXPECT_DOUBLE_EQ(t.t_end_s, 0.4);
  EXPECT_THROW(
      {
        ObjectObservation o;
        o.point_indices = {9};
        (void)encode_step(0, 0, cloud, T_world_lidar, o);
      },
      std::invalid_argument);
}

// Points of a synthetic frame: two cars 4 m long, 1 m apart along x.
struct TwoCars {
  std::vector<Eigen::Vector3d> p;
  TwoCars() {
    for (int car = 0; car < 2; ++car) {
      for (int i = 0; i < 40; ++i) {
        p.emplace_back(car * 30.0 + 0.1 * i, 0.05 * (i % 20), 0.04 * (i % 10));
      }
    }
  }
};

StepToken token_of(const std::vector<Eigen::Vector3d>& p, std::vector<std::uint32_t> idx) {
  StepToken t;
  std::vector<Eigen::Vector3d> sel;
  for (auto i : idx) sel.push_back(p[i]);
  t.shape = shape_token(sel);
  t.centroid_world_m = t.shape.mean_m;
  t.num_points = static_cast<std::int64_t>(idx.size());
  t.point_indices = std::move(idx);
  return t;
}

TEST(CheckPlausibility, FlagsLongThinAndSparseObjects) {
  const TwoCars cars;
  std::vector<std::uint32_t> all(cars.p.size());
  for (std::uint32_t i = 0; i < all.size(); ++i) all[i] = i;
  std::vector<StepToken> tokens{token_of(cars.p, {0, 1, 2, 3, 4, 5}), token_of(cars.p, all),
                                token_of(cars.p, {0, 1})};
  const auto r = check_plausibility(tokens);
  ASSERT_EQ(r.size(), 2U);
  EXPECT_EQ(r[0].index, 1U);
  EXPECT_NE(r[0].reason.find("horizontal extent 33.9 m > 20.0 m"), std::string::npos) << r[0].reason;
  EXPECT_EQ(r[1].index, 2U);
  PlausibilityLimits off;
  off.max_extent_m = 0;
  off.max_aspect = 0;
  off.max_std_m = 0;
  off.min_points = 0;
  EXPECT_TRUE(check_plausibility(tokens, off).empty());
}

TEST(Refine, ImplausiblyLongClusterIsReleasedAndReclustered) {
  const TwoCars cars;
  // Fake clusterer: with all points available it merges everything into one 34 m cluster
  // (under-segmentation); on a residual set it splits by a 5 m gap along x.
  std::vector<std::size_t> calls;
  const ProposeObjects propose = [&](const std::vector<std::uint32_t>& idx) {
    calls.push_back(idx.size());
    std::vector<StepToken> out;
    if (calls.size() == 1) {
      out.push_back(token_of(cars.p, idx));
      return out;
    }
    std::vector<std::uint32_t> left, right;
    for (auto i : idx) (cars.p[i].x() < 15 ? left : right).push_back(i);
    if (!left.empty()) out.push_back(token_of(cars.p, left));
    if (!right.empty()) out.push_back(token_of(cars.p, right));
    return out;
  };
  const RefineResult r = refine(cars.p.size(), propose);
  ASSERT_EQ(calls.size(), 2U);
  EXPECT_EQ(calls[1], cars.p.size());  // every released point went back to U^t
  EXPECT_EQ(r.rounds, 1);
  ASSERT_EQ(r.released.size(), 1U);
  ASSERT_EQ(r.objects.size(), 2U);
  EXPECT_EQ(r.objects[0].num_points, 40);
  EXPECT_EQ(r.objects[1].num_points, 40);
  EXPECT_LT(r.objects[0].shape.extent_m().x(), 5.0);
  EXPECT_TRUE(r.unassigned.empty());

  // With N_iter = 0 the released points stay unassigned.
  RefineConfig no_iter;
  no_iter.max_iterations = 0;
  calls.clear();
  const RefineResult r0 = refine(cars.p.size(), propose, no_iter);
  EXPECT_TRUE(r0.objects.empty());
  EXPECT_EQ(r0.unassigned.size(), cars.p.size());
}

TEST(Refine, StopsWhenResidualIsEmptyOrYieldsNothing) {
  const TwoCars cars;
  int calls = 0;
  const ProposeObjects good = [&](const std::vector<std::uint32_t>& idx) {
    ++calls;
    std::vector<StepToken> out;
    std::vector<std::uint32_t> left;
    for (auto i : idx) {
      if (cars.p[i].x() < 15) left.push_back(i);
    }
    if (!left.empty()) out.push_back(token_of(cars.p, left));
    return out;
  };
  RefineConfig cfg;
  cfg.max_iterations = 5;
  const RefineResult r = refine(cars.p.size(), good, cfg);
  EXPECT_EQ(calls, 2);  // second call yields nothing new (right car is never proposed)
  EXPECT_EQ(r.objects.size(), 1U);
  EXPECT_EQ(r.unassigned.size(), 40U);
  EXPECT_EQ(refine(0, good, cfg).rounds, 0);
}

TEST(InstanceLabels, HighSixteenBitsCarryTheId) {
  StepToken a;
  a.point_indices = {0, 2};
  StepToken b;
  b.point_indices = {3};
  const std::vector<ObjectId> ids{7, 65535};
  const std::vector<StepToken> toks{a, b};
  const auto labels = instance_labels(5, ids, toks);
  EXPECT_EQ(labels, (std::vector<std::uint32_t>{7U << 16, 0, 7U << 16, 65535U << 16, 0}));
}

}  // namespace
}  // namespace snow
