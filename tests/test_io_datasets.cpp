// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Dataloaders on the real shared data (KITTI odometry 00, a KITTI raw drive in the tracking
// layout, one nuScenes keyframe; see ../shared/data/README.md). Skipped when the data is absent.
// Data credits: KITTI (Geiger et al., CC BY-NC-SA 3.0), SemanticKITTI (Behley et al.,
// CC BY-NC-SA 4.0), nuScenes (Caesar et al., CC BY-NC-SA 4.0); see docs/datasets.md.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <string>

#include <gtest/gtest.h>

#include "snow/camera.hpp"
#include "snow/deskew.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {
namespace fs = std::filesystem;

fs::path odometry_root() { return test::data_root() / "kitti-odometry"; }
fs::path tracking_root() { return test::data_root() / "kitti-tracking-2011_09_26"; }
fs::path nuscenes_root() { return test::data_root() / "nuscenes-sample"; }

// Points of `cloud` in front of `cam` (depth > 1 mm) that land inside its image.
std::size_t count_in_image(const PointCloud& cloud, const PinholeCamera& cam) {
  const Eigen::Isometry3d T_camera_lidar = cam.T_camera_lidar();
  std::size_t n = 0;
  for (const auto& p : cloud.xyz) {
    const auto uv = project(cam, T_camera_lidar * p.cast<double>());
    if (uv && in_image(cam, *uv)) ++n;
  }
  return n;
}

TEST(KittiOdometry, FrameCountsPointCountsAndTimes) {
  SNOW_REQUIRE_PATH(odometry_root() / "sequences" / "00" / "velodyne");
  auto loader = open_dataloader("kitti", odometry_root(), "00");
  const SequenceInfo& info = loader->info();
  EXPECT_EQ(info.num_frames, 50U);
  EXPECT_EQ(info.name, "kitti/00");
  EXPECT_TRUE(info.has_ground_truth_poses);
  EXPECT_NEAR(info.frame_period_s, 0.1036, 2e-3);
  EXPECT_DOUBLE_EQ(info.sweep_period_s, info.frame_period_s);  // one HDL-64 revolution per frame
  EXPECT_DOUBLE_EQ(info.azimuth_zero_time_s, 0.0);  // stamped as the sensor faces forward (+x)
  EXPECT_DOUBLE_EQ(info.vertical_correction_deg, 0.205);  // the KITTI HDL-64's elevation correction
  const std::size_t expected[] = {124668, 124605, 124478};
  for (std::size_t i = 0; i < 3; ++i) {
    const Frame f = loader->load(i);
    EXPECT_EQ(f.index, i);
    EXPECT_EQ(f.cloud.size(), expected[i]) << "frame " << i;
    EXPECT_EQ(f.dropped_nonfinite, 0U);
    EXPECT_TRUE(f.cloud.has_intensity());
    EXPECT_TRUE(f.images.empty());  // no image_2 folder in the excerpt
  }
  EXPECT_DOUBLE_EQ(loader->load(0).stamp_s, 0.0);
  EXPECT_NEAR(loader->load(1).stamp_s, 0.1037359, 1e-9);
  // Streaming: the last frame can be read first.
  EXPECT_GT(loader->load(49).cloud.size(), 100000U);
}

TEST(KittiOdometry, GroundTruthInLidarFrame) {
  SNOW_REQUIRE_PATH(odometry_root() / "poses" / "00.txt");
  auto loader = open_dataloader("kitti", odometry_root(), "0");  // "0" is padded to "00"
  const auto gt = loader->ground_truth_poses();
  ASSERT_EQ(gt.size(), 50U);
  EXPECT_TRUE(gt[0].isApprox(Eigen::Isometry3d::Identity(), 1e-6));
  double length_m = 0;
  for (std::size_t i = 1; i < gt.size(); ++i) {
    length_m += (gt[i].translation() - gt[i - 1].translation()).norm();
  }
  EXPECT_NEAR(length_m, 45.7, 0.1);
  // LiDAR x points forward: the car drives along +x at the start.
  const Eigen::Vector3d step = gt[1].translation() - gt[0].translation();
  EXPECT_NEAR(step.norm(), 0.86, 0.01);
  EXPECT_GT(step.x(), 0.85);
  const Frame f = loader->load(10);
  ASSERT_TRUE(f.T_world_lidar_gt.has_value());
  EXPECT_TRUE(f.T_world_lidar_gt->isApprox(gt[10]));

  const auto raw = read_kitti_ground_truth(odometry_root() / "poses" / "00.txt",
                                           odometry_root() / "sequences" / "00" / "calib.txt");
  ASSERT_EQ(raw.T_world_cam0.size(), 50U);
  EXPECT_TRUE(raw.T_world_lidar[10].isApprox(gt[10]));
  // Camera frame: z forward.
  EXPECT_GT((raw.T_world_cam0[1].translation() - raw.T_world_cam0[0].translation()).z(), 0.85);
}

TEST(KittiOdometry, CamerasMatchProjectionMatrices) {
  SNOW_REQUIRE_PATH(odometry_root() / "sequences" / "00" / "calib.txt");
  auto loader = open_dataloader("kitti", odometry_root(), "00");
  const SequenceInfo& info = loader->info();
  ASSERT_EQ(info.cameras.size(), 4U);
  const KittiCalib calib = read_kitti_calib(odometry_root() / "sequences" / "00" / "calib.txt");
  Eigen::Matrix4d Tr = Eigen::Matrix4d::Identity();
  const auto tr = calib.at({"Tr"}, 12);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 4; ++c) Tr(r, c) = tr[static_cast<std::size_t>(r * 4 + c)];
  }
  const Frame f = loader->load(0);
  const char* const names[] = {"image_0", "image_1", "image_2", "image_3"};
  const char* const keys[] = {"P0", "P1", "P2", "P3"};
  for (int k = 0; k < 4; ++k) {
    const PinholeCamera* cam = info.find_camera(names[k]);
    ASSERT_NE(cam, nullptr);
    EXPECT_EQ(cam->width_px, 1241);  // 2011_10_03 calibration day
    EXPECT_EQ(cam->height_px, 376);
    Eigen::Matrix<double, 3, 4> P;
    const auto p = calib.at({keys[k]}, 12);
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 4; ++c) P(r, c) = p[static_cast<std::size_t>(r * 4 + c)];
    }
    // Oracle: uv = P_k * Tr * [x 1] for real scan points in front of the camera (to 1e-4 px: the
    // published Tr is orthonormal only to ~1e-7, and the camera pose is inverted as a rigid motion).
    int checked = 0;
    for (std::size_t i = 0; i < f.cloud.size() && checked < 200; i += 97) {
      const Eigen::Vector4d x(f.cloud.xyz[i].x(), f.cloud.xyz[i].y(), f.cloud.xyz[i].z(), 1.0);
      const Eigen::Vector3d h = P * Tr * x;
      const auto uv = project(*cam, cam->T_camera_lidar() * x.head<3>());
      if (h.z() < 1.0 || !uv) continue;
      EXPECT_NEAR(uv->x(), h.x() / h.z(), 1e-4 + 1e-7 * std::abs(uv->x()));
      EXPECT_NEAR(uv->y(), h.y() / h.z(), 1e-4 + 1e-7 * std::abs(uv->y()));
      ++checked;
    }
    EXPECT_GT(checked, 50);
  }
  // Camera 2 (left colour) is 6 cm left of camera 0 (-x in camera axes): K^-1 * P2[:,3] with
  // P2[:,3] = (45.38225, -0.1130887, 0.003779761) and P2's K gives t_x = 0.05994 m.
  const Eigen::Isometry3d T_cam0_cam2 =
      info.find_camera("image_0")->T_camera_lidar() * info.find_camera("image_2")->T_lidar_camera;
  EXPECT_NEAR(T_cam0_cam2.translation().x(), -0.05994, 2e-5);
}

TEST(KittiOdometry, SemanticKittiLabelsMatchScan) {
  const fs::path label = odometry_root() / "sequences" / "00" / "labels" / "000000.label";
  SNOW_REQUIRE_PATH(label);
  const auto labels = read_labels(label);
  ASSERT_EQ(labels.size(), 124668U);
  std::size_t cars = 0;
  for (auto l : labels) cars += (l & 0xFFFFU) == 10U ? 1 : 0;
  EXPECT_EQ(cars, 4234U);
}

TEST(KittiTracking, FramesCameraAndProjection) {
  SNOW_REQUIRE_PATH(tracking_root() / "training" / "velodyne" / "0000");
  auto loader = open_dataloader("kitti_tracking", tracking_root(), "0000");
  const SequenceInfo& info = loader->info();
  EXPECT_GE(info.num_frames, 20U);
  EXPECT_EQ(info.name, "kitti_tracking/training/0000");
  EXPECT_FALSE(info.has_ground_truth_poses);
  const PinholeCamera* cam = info.find_camera("image_02");
  ASSERT_NE(cam, nullptr);
  EXPECT_EQ(cam->width_px, 1242);
  EXPECT_EQ(cam->height_px, 375);
  EXPECT_NEAR(cam->fx, 721.5377, 1e-6);
  const Frame f = loader->load(0);
  const Frame f1 = loader->load(1);
  EXPECT_DOUBLE_EQ(f1.stamp_s, 0.1);  // 10 Hz without timestamps
  EXPECT_GT(f.cloud.size(), 111000U);
  EXPECT_LT(f.cloud.size(), 115000U);
  ASSERT_EQ(f.images.size(), 1U);
  EXPECT_EQ(f.images[0].camera, "image_02");
  EXPECT_EQ(f.images[0].bgr.cols, 1242);
  // The data README: 16,333 points of scan 0 fall inside image 0 (P2 * R0_rect * Tr, depth > 0).
  const std::size_t n = count_in_image(f.cloud, *cam);
  EXPECT_NEAR(static_cast<double>(n), 16333.0, 5.0);
}

TEST(KittiTracking, SequenceNotFoundListsWhatExists) {
  SNOW_REQUIRE_PATH(tracking_root() / "training" / "velodyne" / "0000");
  try {
    (void)open_dataloader("kitti_tracking", tracking_root(), "0007");
    ADD_FAILURE() << "no error";
  } catch (const IoError& e) {
    EXPECT_NE(std::string(e.what()).find("sequence 0007 not found"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("training: 0000"), std::string::npos) << e.what();
  }
}

TEST(NuscenesInfo, CamerasPointsAndProjection) {
  SNOW_REQUIRE_PATH(nuscenes_root() / "info.json");
  // PATH may be the folder or the info file.
  for (const fs::path& p : {nuscenes_root(), nuscenes_root() / "info.json"}) {
    auto loader = open_dataloader("nuscenes_info", p);
    EXPECT_EQ(loader->size(), 1U);
  }
  auto loader = open_dataloader("nuscenes_info", nuscenes_root());
  const SequenceInfo& info = loader->info();
  ASSERT_EQ(info.cameras.size(), 6U);
  EXPECT_TRUE(info.has_ground_truth_poses);
  // Keyframes every 0.5 s of a LiDAR spinning at 20 Hz: deskew spans 0.05 s, not the frame period.
  EXPECT_DOUBLE_EQ(info.sweep_period_s, 0.05);
  // T_vehicle_lidar = lidar2ego: LIDAR_TOP sits ~0.94 m ahead of and 1.84 m above the ego origin.
  EXPECT_NEAR(info.T_vehicle_lidar.translation().x(), 0.9437, 1e-3);
  EXPECT_NEAR(info.T_vehicle_lidar.translation().z(), 1.8402, 1e-3);
  const Frame f = loader->load(0);
  EXPECT_EQ(f.cloud.size(), 34688U);
  EXPECT_TRUE(f.cloud.has_ring());
  EXPECT_TRUE(f.cloud.has_intensity());
  EXPECT_DOUBLE_EQ(f.stamp_s, 0.0);
  ASSERT_TRUE(f.T_world_lidar_gt.has_value());
  EXPECT_LT((f.T_world_lidar_gt->matrix() - Eigen::Matrix4d::Identity()).cwiseAbs().maxCoeff(), 1e-9)
      << f.T_world_lidar_gt->matrix();
  ASSERT_EQ(f.images.size(), 6U);
  const std::map<std::string, double> expected = {
      {"CAM_FRONT", 3067},     {"CAM_FRONT_RIGHT", 3079}, {"CAM_FRONT_LEFT", 3704},
      {"CAM_BACK", 4826},      {"CAM_BACK_LEFT", 4097},   {"CAM_BACK_RIGHT", 3379}};
  for (const auto& cam : info.cameras) {
    SCOPED_TRACE(cam.name);
    EXPECT_EQ(cam.width_px, 1600);
    EXPECT_EQ(cam.height_px, 900);
    EXPECT_GT(cam.fx, 800);
    const CameraImage* im = f.find_image(cam.name);
    ASSERT_NE(im, nullptr);
    EXPECT_EQ(im->bgr.cols, 1600);
    EXPECT_LE(im->stamp_s, 0.0);  // exposures precede the LiDAR time
    EXPECT_GT(im->stamp_s, -0.05);
    const double n = static_cast<double>(count_in_image(f.cloud, cam));
    EXPECT_NEAR(n, expected.at(cam.name), 3.0);
  }
  EXPECT_EQ(loader->cameras_for_frame(0).size(), 6U);
}

// nuScenes triggers each camera as the LIDAR_TOP laser crosses the centre of its field of view,
// so a point on a camera's optical axis must get (camera stamp - LiDAR stamp) as its azimuth
// time. Measured residuals: -2.04 ms for all six cameras with the reader's phase (-T/2: the stamp
// is the sweep's end); +22.96 ms with phase 0 (the stamp taken as mid-sweep).
TEST(NuscenesInfo, AzimuthTimesMatchTheCameraTriggers) {
  SNOW_REQUIRE_PATH(nuscenes_root() / "info.json");
  auto loader = open_dataloader("nuscenes_info", nuscenes_root());
  const SequenceInfo& info = loader->info();
  EXPECT_DOUBLE_EQ(info.azimuth_zero_time_s, -0.5 * info.sweep_period_s);
  EXPECT_DOUBLE_EQ(info.vertical_correction_deg, 0.0);
  const Frame f = loader->load(0);
  ASSERT_EQ(info.cameras.size(), 6U);
  double min_residual_s = 1;
  double max_residual_s = -1;
  for (const auto& cam : info.cameras) {
    SCOPED_TRACE(cam.name);
    const CameraImage* im = f.find_image(cam.name);
    ASSERT_NE(im, nullptr);
    const double trigger_s = im->stamp_s - f.stamp_s;
    const std::vector<Eigen::Vector3d> axis_lidar = {10.0 * (cam.T_lidar_camera.linear() * Eigen::Vector3d::UnitZ())};
    const double t_s = azimuth_point_times(axis_lidar, info.sweep_period_s, SpinDirection::kClockwise,
                                           info.azimuth_zero_time_s)[0];
    const double t_old_s = azimuth_point_times(axis_lidar, info.sweep_period_s)[0];
    EXPECT_NEAR(t_s, trigger_s, 0.003);
    EXPECT_GT(std::abs(t_old_s - trigger_s), 0.02);  // the mid-sweep model is T/2 late
    min_residual_s = std::min(min_residual_s, t_s - trigger_s);
    max_residual_s = std::max(max_residual_s, t_s - trigger_s);
  }
  // One common offset for all six: the period and the spin sense are right as well.
  EXPECT_LT(max_residual_s - min_residual_s, 0.0005);
}

TEST(CloudLoader, SingleFileAndFolder) {
  SNOW_REQUIRE_PATH(nuscenes_root() / "info.json");
  const fs::path bin = nuscenes_root() / "n015-2018-07-24-11-22-45+0800__LIDAR_TOP__1532402927647951.pcd.bin";
  auto one = open_dataloader("cloud", bin);
  ASSERT_EQ(one->size(), 1U);
  EXPECT_EQ(one->load(0).cloud.size(), 34688U);
  EXPECT_TRUE(one->info().cameras.empty());
  SNOW_REQUIRE_PATH(odometry_root() / "sequences" / "00" / "velodyne");
  auto folder = open_dataloader("cloud", odometry_root() / "sequences" / "00" / "velodyne");
  ASSERT_EQ(folder->size(), 50U);
  EXPECT_EQ(folder->load(2).cloud.size(), 124478U);
}

}  // namespace
}  // namespace snow
