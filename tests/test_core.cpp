// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "snow/atomic_file.hpp"
#include "snow/camera.hpp"
#include "snow/error.hpp"
#include "snow/log.hpp"
#include "snow/types.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {

PinholeCamera kitti_like_camera() {
  PinholeCamera c;
  c.name = "cam";
  c.width_px = 1242;
  c.height_px = 375;
  c.fx = c.fy = 721.5377;
  c.cx = 609.5593;
  c.cy = 172.854;
  return c;
}

TEST(Project, PointOnOpticalAxisLandsAtPrincipalPoint) {
  const auto cam = kitti_like_camera();
  const auto uv = project(cam, {0, 0, 12.5});
  ASSERT_TRUE(uv.has_value());
  EXPECT_DOUBLE_EQ(uv->x(), cam.cx);
  EXPECT_DOUBLE_EQ(uv->y(), cam.cy);
}

TEST(Project, RejectsPointsBehindCamera) {
  EXPECT_FALSE(project(kitti_like_camera(), {1, 2, -3}).has_value());
  EXPECT_FALSE(project(kitti_like_camera(), {1, 2, 0}).has_value());
}

TEST(Project, UnprojectInvertsProjectWithDistortion) {
  auto cam = kitti_like_camera();
  cam.distortion = {-0.37, 0.2, 0.001, -0.0005, -0.07};
  for (const Eigen::Vector3d& p : {Eigen::Vector3d(0.3, -0.1, 4.0), Eigen::Vector3d(-2, 0.5, 10)}) {
    const auto uv = project(cam, p);
    ASSERT_TRUE(uv.has_value());
    const Eigen::Vector3d back = unproject(cam, *uv, p.z());
    EXPECT_NEAR((back - p).norm(), 0.0, 1e-7);
  }
}

TEST(PointCloud, SelectKeepsChannelsAligned) {
  PointCloud c;
  c.xyz = {{0, 0, 0}, {1, 1, 1}, {2, 2, 2}};
  c.intensity = {0.1F, 0.2F, 0.3F};
  const PointCloud s = c.select({2, 0});
  ASSERT_EQ(s.size(), 2U);
  EXPECT_EQ(s.xyz[0].x(), 2.F);
  EXPECT_FLOAT_EQ(s.intensity[1], 0.1F);
  EXPECT_TRUE(s.valid());
  EXPECT_FALSE(s.has_time());
  EXPECT_THROW((void)c.select({3}), std::invalid_argument);
}

TEST(SequenceInfo, CamerasWithImagesSkipsMissingEmptyAndUncalibrated) {
  snow::SequenceInfo info;
  for (const char* name : {"front", "left", "right"}) {
    snow::PinholeCamera c;
    c.name = name;
    info.cameras.push_back(c);
  }
  snow::Frame frame;
  EXPECT_TRUE(snow::cameras_with_images(info, frame).empty());
  frame.images.push_back({"right", cv::Mat3b(4, 6, cv::Vec3b(1, 2, 3)), 0.0});
  frame.images.push_back({"left", cv::Mat3b(), 0.0});                          // empty image
  frame.images.push_back({"rear", cv::Mat3b(4, 6, cv::Vec3b(0, 0, 0)), 0.0});  // no calibration
  frame.images.push_back({"front", cv::Mat3b(4, 6, cv::Vec3b(0, 0, 0)), 0.0});
  EXPECT_EQ(snow::cameras_with_images(info, frame), (std::vector<std::size_t>{0, 2}));
}

TEST(AtomicFile, WritesAndReplacesWithoutLeftovers) {
  test::TempDir dir;
  const auto p = dir.path() / "sub" / "out.txt";
  write_file_atomic(p, std::string_view("first"));
  write_file_atomic(p, std::string_view("second"));
  EXPECT_EQ(read_file(p), "second");
  int files = 0;
  for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(p.parent_path())) ++files;
  EXPECT_EQ(files, 1);
}

TEST(AtomicFile, ReadNamesMissingFileAndDirectory) {
  test::TempDir dir;
  try {
    (void)read_file(dir.path() / "nope.bin");
    FAIL();
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("nope.bin"), std::string::npos);
  }
  EXPECT_THROW((void)read_file(dir.path()), IoError);
  EXPECT_THROW(write_file_atomic(dir.path(), std::string_view("x")), IoError);
}

TEST(Log, SilentWithoutSinkAndDeliversWithSink) {
  EXPECT_FALSE(log_enabled());
  log(LogLevel::kInfo, "nobody hears this");
  std::string got;
  set_log_sink([&](LogLevel, std::string_view m) { got = m; });
  log(LogLevel::kWarning, "hello");
  set_log_sink({});
  EXPECT_EQ(got, "hello");
  EXPECT_FALSE(log_enabled());
}

TEST(Check, ThrowsInvalidArgumentWithLocation) {
  try {
    SNOW_CHECK(1 + 1 == 3, "arithmetic");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("test_core.cpp"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("arithmetic"), std::string::npos);
  }
}

}  // namespace
}  // namespace snow
