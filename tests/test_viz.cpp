// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/viz.hpp"

#include <cmath>
#include <limits>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "snow/prompt.hpp"

namespace {

using snow::CloudBevOptions;
using snow::render_cloud_bev;

bool is_black(const cv::Vec3b& c) { return c == cv::Vec3b(0, 0, 0); }

TEST(CloudBev, PlacesEachPointInItsPixelAndColoursByTheHighestPoint) {
  // 10 m x 4 m extent at 0.5 m per pixel, no margin: 20 x 8 pixels, y up the picture.
  CloudBevOptions o;
  o.metres_per_px = 0.5;
  o.margin_m = 0.0;
  o.z_low_m = 0.0;
  o.z_high_m = 10.0;
  const std::vector<Eigen::Vector3d> pts = {
      {0.0, 0.0, 0.0}, {10.0, 4.0, 10.0},    // corners: fix the extent
      {2.1, 1.1, 1.0}, {2.2, 1.2, 9.0},      // one pixel, two heights: the higher one counts
      {7.3, 3.3, 0.0},                       // low point
  };
  const cv::Mat3b img = render_cloud_bev(pts, {}, o);
  ASSERT_EQ(img.cols, 20);
  ASSERT_EQ(img.rows, 8);
  // (2.1, 1.1): u = floor(2.1 / 0.5) = 4, v = floor((4 - 1.1) / 0.5) = 5.
  const cv::Vec3b high = img(5, 4);
  const cv::Vec3b low = img(static_cast<int>(std::floor((4 - 3.3) / 0.5)), static_cast<int>(std::floor(7.3 / 0.5)));
  EXPECT_FALSE(is_black(high));
  EXPECT_FALSE(is_black(low));
  // Yellow-ish (red channel high, blue low) for z = 9 of 10; dark blue for z = 0.
  EXPECT_GT(high[2], 200);
  EXPECT_LT(high[0], 40);
  EXPECT_EQ(low[2], 0);
  EXPECT_EQ(low[0], 200);
  // Exactly the occupied pixels are coloured: 4 distinct pixels (the corner at y = 4 lands in row 0
  // after clamping, x = 10 in the last column).
  int coloured = 0;
  for (int v = 0; v < img.rows; ++v)
    for (int u = 0; u < img.cols; ++u) coloured += is_black(img(v, u)) ? 0 : 1;
  EXPECT_EQ(coloured, 4);
}

TEST(CloudBev, DrawsTheTrajectoryAndSkipsNonFinitePoints) {
  CloudBevOptions o;
  o.metres_per_px = 0.1;
  o.margin_m = 1.0;
  std::vector<Eigen::Vector3d> pts = {{0, -5, 0}, {0, 5, 1},
                                      {std::numeric_limits<double>::quiet_NaN(), 0, 0},
                                      {0, std::numeric_limits<double>::infinity(), 0}};
  std::vector<Eigen::Isometry3d> traj(3, Eigen::Isometry3d::Identity());
  traj[1].translation() = Eigen::Vector3d(10, 0, 0);
  traj[2].translation() = Eigen::Vector3d(20, 0, 0);
  const cv::Mat3b img = render_cloud_bev(pts, traj, o);
  // Extent x -1..21, y -6..6 (the non-finite points did not stretch it).
  EXPECT_EQ(img.cols, 220);
  EXPECT_EQ(img.rows, 120);
  // A trajectory pixel half way (x = 15 m, y = 0) is white.
  const int u = static_cast<int>(std::floor((15.0 + 1.0) / 0.1));
  const int v = static_cast<int>(std::floor((6.0 - 0.0) / 0.1));
  EXPECT_EQ(img(v, u), cv::Vec3b(255, 255, 255));
  // The start is marked red.
  const int u0 = static_cast<int>(std::floor(1.0 / 0.1));
  EXPECT_EQ(img(v, u0), cv::Vec3b(0, 0, 255));
  // Same input, same picture.
  const cv::Mat3b again = render_cloud_bev(pts, traj, o);
  EXPECT_EQ(cv::norm(img, again, cv::NORM_INF), 0.0);
}

TEST(CloudBev, CapsThePictureSideAndRejectsABadScale) {
  CloudBevOptions o;
  o.metres_per_px = 0.01;
  o.max_side_px = 500;
  o.margin_m = 0.0;
  const std::vector<Eigen::Vector3d> pts = {{0, 0, 0}, {1000, 200, 0}};
  const cv::Mat3b img = render_cloud_bev(pts, {}, o);
  EXPECT_EQ(img.cols, 500);  // 1000 m at the capped 2 m per pixel
  EXPECT_EQ(img.rows, 100);
  o.metres_per_px = 0.0;
  EXPECT_THROW(render_cloud_bev(pts, {}, o), std::invalid_argument);
  o.metres_per_px = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THROW(render_cloud_bev(pts, {}, o), std::invalid_argument);
  // Nothing at all still gives a (black) picture.
  const cv::Mat3b empty = render_cloud_bev({}, {}, CloudBevOptions{});
  EXPECT_GT(empty.rows, 0);
  EXPECT_EQ(cv::countNonZero(empty.reshape(1)), 0);
}

// The overlay drawn with whole-image passes (tint, contours of the whole mask, cv::moments), as
// render_overlay did before it read only each mask's box.
cv::Mat3b overlay_by_whole_image_passes(const cv::Mat3b& bgr, const std::vector<snow::OverlayObject>& objects) {
  cv::Mat3b out = bgr.clone();
  for (const auto& o : objects) {
    const cv::Scalar c = snow::object_colour(o.id);
    for (int y = 0; y < out.rows; ++y) {
      for (int x = 0; x < out.cols; ++x) {
        if (o.mask(y, x) == 0) continue;
        for (int ch = 0; ch < 3; ++ch) {
          out(y, x)[ch] = static_cast<unsigned char>((out(y, x)[ch] + static_cast<int>(c[ch])) / 2);
        }
      }
    }
  }
  for (const auto& o : objects) {
    const cv::Scalar colour = snow::object_colour(o.id);
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(o.mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(out, contours, -1, colour, 2, cv::LINE_AA);
    const cv::Moments mo = cv::moments(o.mask, true);
    if (mo.m00 > 0) {
      const cv::Point c(static_cast<int>(mo.m10 / mo.m00), static_cast<int>(mo.m01 / mo.m00));
      const std::string text = std::to_string(o.id);
      cv::putText(out, text, c, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(0, 0, 0), 3, cv::LINE_AA);
      cv::putText(out, text, c, cv::FONT_HERSHEY_SIMPLEX, 0.6, cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
    }
  }
  return out;
}

int differing_bytes(const cv::Mat3b& a, const cv::Mat3b& b) {
  cv::Mat diff;
  cv::compare(a.reshape(1), b.reshape(1), diff, cv::CMP_NE);
  return cv::countNonZero(diff);
}

TEST(Overlay, BoxedDrawingEqualsWholeImagePasses) {
  cv::Mat3b bgr(120, 160);
  cv::randu(bgr, cv::Scalar::all(0), cv::Scalar::all(255));
  std::vector<snow::OverlayObject> objects;
  const auto add = [&](snow::ObjectId id, const auto& draw) {
    snow::OverlayObject o;
    o.id = id;
    o.mask = cv::Mat1b(bgr.size(), std::uint8_t{0});
    draw(o.mask);
    objects.push_back(o);
  };
  // Inside, touching each border, with a hole, two components, a single pixel, empty.
  add(3, [](cv::Mat1b& m) { cv::circle(m, cv::Point(60, 50), 20, cv::Scalar(255), cv::FILLED); });
  add(7, [](cv::Mat1b& m) { cv::rectangle(m, cv::Rect(0, 0, 30, 25), cv::Scalar(255), cv::FILLED); });
  add(12, [](cv::Mat1b& m) {
    cv::rectangle(m, cv::Rect(120, 80, 40, 40), cv::Scalar(255), cv::FILLED);
    cv::circle(m, cv::Point(140, 100), 6, cv::Scalar(0), cv::FILLED);
  });
  add(20, [](cv::Mat1b& m) {
    cv::ellipse(m, cv::Point(20, 100), cv::Size(15, 8), 30, 0, 360, cv::Scalar(255), cv::FILLED);
    cv::rectangle(m, cv::Rect(70, 110, 10, 10), cv::Scalar(255), cv::FILLED);
  });
  add(33, [](cv::Mat1b& m) { m(5, 150) = 255; });
  add(41, [](cv::Mat1b&) {});
  const cv::Mat3b expected = overlay_by_whole_image_passes(bgr, objects);
  // Unknown boxes (found by scanning), then the exact boxes and loose ones, as the pipeline gives.
  EXPECT_EQ(differing_bytes(snow::render_overlay(bgr, objects), expected), 0);
  for (auto& o : objects) o.bounds_px = cv::boundingRect(o.mask);
  EXPECT_EQ(differing_bytes(snow::render_overlay(bgr, objects), expected), 0);
  for (auto& o : objects) {
    if (!o.bounds_px.empty()) o.bounds_px = (o.bounds_px + cv::Size(10, 6) - cv::Point(5, 3)) & cv::Rect(0, 0, 160, 120);
  }
  EXPECT_EQ(differing_bytes(snow::render_overlay(bgr, objects), expected), 0);
}

}  // namespace
