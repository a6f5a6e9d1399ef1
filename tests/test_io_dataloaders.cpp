// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Dataloaders and PCD/PLY readers on small files the tests write themselves: round trips and
// every bad input of issues 2 and 11 (error names the file and the problem).
#include <cmath>
#include <cstring>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "snow/atomic_file.hpp"
#include "snow/error.hpp"
#include "snow/io.hpp"
#include "support/test_support.hpp"

namespace snow {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;
using test::TempDir;

template <typename E = IoError, typename Fn>
void expect_error(Fn&& fn, const std::vector<std::string>& fragments) {
  try {
    fn();
    ADD_FAILURE() << "nothing thrown";
  } catch (const E& e) {
    for (const auto& f : fragments) EXPECT_THAT(e.what(), HasSubstr(f));
  }
}

std::string floats_bytes(const std::vector<float>& v) {
  std::string s(v.size() * 4, '\0');
  std::memcpy(s.data(), v.data(), s.size());
  return s;
}

void write_png(const fs::path& path, const cv::Mat3b& image) {
  fs::create_directories(path.parent_path());
  ASSERT_TRUE(cv::imwrite(path.string(), image)) << path;
}

const char* const kOdometryCalib =
    "P0: 700 0 600 0 0 700 180 0 0 0 1 0\n"
    "P1: 700 0 600 -378 0 700 180 0 0 0 1 0\n"
    "P2: 700 0 600 42 0 700 180 0 0 0 1 0\n"
    "P3: 700 0 600 -336 0 700 180 0 0 0 1 0\n"
    "Tr: 0 -1 0 0 0 0 -1 -0.08 1 0 0 -0.27\n";

// A 2-frame KITTI odometry tree under dir/sequences/00 (+ poses/00.txt).
void write_odometry(const TempDir& dir) {
  dir.write("sequences/00/velodyne/000000.bin", floats_bytes({1, 2, 3, 0.5F, 10, 0, 0, 0.1F}));
  dir.write("sequences/00/velodyne/000001.bin", floats_bytes({4, 5, 6, 0.25F}));
  dir.write("sequences/00/calib.txt", kOdometryCalib);
  dir.write("sequences/00/times.txt", "0.0\n0.1\n");
  dir.write("poses/00.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 1\n");
}

TEST(OpenDataloader, UnknownNameListsKnownOnes) {
  TempDir dir;
  expect_error<ConfigError>([&] { (void)open_dataloader("kity", dir.path()); },
                            {"unknown dataloader 'kity'", "kitti", "kitti_tracking", "nuscenes_info",
                             "native", "cloud"});
  EXPECT_EQ(dataloader_names().size(), 5U);
  expect_error([&] { (void)open_dataloader("kitti", dir.path() / "nope"); }, {"nope", "not found"});
}

TEST(KittiOdometryFiles, ReadsSmallTreeWithGroundTruthInLidarFrame) {
  TempDir dir;
  write_odometry(dir);
  auto loader = open_dataloader("kitti", dir.path(), "00");
  ASSERT_EQ(loader->size(), 2U);
  EXPECT_EQ(loader->info().cameras.size(), 4U);
  EXPECT_EQ(loader->info().cameras[0].width_px, 0);  // unknown calibration day, no images
  EXPECT_TRUE(loader->info().motion_compensated);  // the odometry release is deskewed already
  const Frame f1 = loader->load(1);
  EXPECT_EQ(f1.cloud.size(), 1U);
  EXPECT_DOUBLE_EQ(f1.stamp_s, 0.1);
  ASSERT_TRUE(f1.T_world_lidar_gt);
  // Camera z forward 1 m = LiDAR x forward 1 m.
  EXPECT_TRUE(f1.T_world_lidar_gt->translation().isApprox(Eigen::Vector3d(1, 0, 0), 1e-12));
  // PATH may be the sequence folder itself.
  auto again = open_dataloader("kitti", dir.path() / "sequences" / "00");
  EXPECT_EQ(again->size(), 2U);
  EXPECT_TRUE(again->info().has_ground_truth_poses);
}

TEST(KittiOdometryFiles, SequenceNotFoundListsSequences) {
  TempDir dir;
  write_odometry(dir);
  expect_error([&] { (void)open_dataloader("kitti", dir.path(), "07"); },
               {"sequence 07 not found", "sequences found: 00"});
}

TEST(KittiOdometryFiles, MissingCalibKeyNamesKeyAndFile) {
  TempDir dir;
  write_odometry(dir);
  dir.write("sequences/00/calib.txt", "P0: 700 0 600 0 0 700 180 0 0 0 1 0\n");
  expect_error([&] { (void)open_dataloader("kitti", dir.path(), "00"); },
               {"calib.txt", "missing calibration key Tr"});
}

TEST(KittiOdometryFiles, MalformedCalibNumberNamesLine) {
  TempDir dir;
  write_odometry(dir);
  dir.write("sequences/00/calib.txt", "P0: 700 0 600 0 0 700 180 0 0 0 1 0\nTr: 0 -1 0 0 0 0 -1 O.1 1 0 0 0\n");
  expect_error([&] { (void)open_dataloader("kitti", dir.path(), "00"); },
               {"calib.txt:2", "malformed number 'O.1'"});
}

TEST(KittiOdometryFiles, NonMonotonicTimesNameLine) {
  TempDir dir;
  write_odometry(dir);
  dir.write("sequences/00/times.txt", "0.0\n0.2\n0.1\n");
  expect_error([&] { (void)open_dataloader("kitti", dir.path(), "00"); },
               {"times.txt:3", "not strictly increasing"});
  dir.write("sequences/00/times.txt", "0.0\n");
  expect_error([&] { (void)open_dataloader("kitti", dir.path(), "00"); },
               {"times.txt", "1 timestamps for 2 scans"});
}

TEST(KittiOdometryFiles, MissingImageNamesFile) {
  TempDir dir;
  write_odometry(dir);
  write_png(dir.path() / "sequences/00/image_2/000000.png",
              cv::Mat3b(20, 30, cv::Vec3b(10, 20, 30)));
  auto loader = open_dataloader("kitti", dir.path(), "00");
  EXPECT_EQ(loader->info().find_camera("image_2")->width_px, 30);
  const Frame f0 = loader->load(0);
  ASSERT_EQ(f0.images.size(), 1U);
  EXPECT_EQ(f0.images[0].bgr(0, 0), cv::Vec3b(10, 20, 30));
  expect_error([&] { (void)loader->load(1); }, {"image_2/000001.png", "missing image for frame 1"});
}

TEST(KittiOdometryFiles, DirectoryWhereCalibExpected) {
  TempDir dir;
  write_odometry(dir);
  fs::remove(dir.path() / "sequences/00/calib.txt");
  fs::create_directories(dir.path() / "sequences/00/calib.txt");
  expect_error([&] { (void)open_dataloader("kitti", dir.path(), "00"); }, {"calib.txt", "is a directory"});
}

TEST(KittiOdometryFiles, TruncatedScanNamesFile) {
  TempDir dir;
  write_odometry(dir);
  dir.write("sequences/00/velodyne/000001.bin", std::string(20, '\0'));
  auto loader = open_dataloader("kitti", dir.path(), "00");
  expect_error([&] { (void)loader->load(1); }, {"000001.bin", "multiple of 16"});
}

// Tracking layout with the raw-tracking key spellings (no colon).
void write_tracking(const TempDir& dir, const std::string& calib) {
  dir.write("training/velodyne/0003/000000.bin", floats_bytes({10, 0, 0, 0.5F, -10, 0, 0, 0.5F}));
  dir.write("training/velodyne/0003/000001.bin", "");
  dir.write("training/calib/0003.txt", calib);
}

TEST(KittiTrackingFiles, BothSpellingsAndProjection) {
  const std::string colon =
      "P2: 700 0 600 42 0 700 180 0 0 0 1 0\nR0_rect: 1 0 0 0 1 0 0 0 1\n"
      "Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\n";
  const std::string bare =
      "P2 700 0 600 42 0 700 180 0 0 0 1 0\nR_rect 1 0 0 0 1 0 0 0 1\n"
      "Tr_velo_cam 0 -1 0 0 0 0 -1 0 1 0 0 0\n";
  for (const auto& calib : {colon, bare}) {
    TempDir dir;
    write_tracking(dir, calib);
    auto loader = open_dataloader("kitti_tracking", dir.path(), "3");  // padded to 0003
    ASSERT_EQ(loader->size(), 2U);
    EXPECT_FALSE(loader->info().motion_compensated);  // raw sweeps: odometry deskews them
    const PinholeCamera* cam = loader->info().find_camera("image_02");
    ASSERT_NE(cam, nullptr);
    // Point 10 m ahead: camera 2 is 6 cm left (t = 42 / 700), so it projects 42/10 px right of cx.
    const Eigen::Vector3d p = cam->T_camera_lidar() * Eigen::Vector3d(10, 0, 0);
    EXPECT_NEAR(p.z(), 10.0, 1e-12);
    EXPECT_NEAR(700 * p.x() / p.z() + 600, 604.2, 1e-9);
    EXPECT_TRUE(loader->load(1).cloud.empty());  // an empty scan is valid
  }
}

TEST(KittiTrackingFiles, MissingKeysAndSequence) {
  TempDir dir;
  write_tracking(dir, "P2: 700 0 600 42 0 700 180 0 0 0 1 0\nR0_rect: 1 0 0 0 1 0 0 0 1\n");
  expect_error([&] { (void)open_dataloader("kitti_tracking", dir.path(), "0003"); },
               {"0003.txt", "missing calibration key Tr_velo_to_cam / Tr_velo_cam"});
  dir.write("training/calib/0003.txt", "R0_rect: 1 0 0 0 1 0 0 0 1\nTr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\n");
  expect_error([&] { (void)open_dataloader("kitti_tracking", dir.path(), "0003"); },
               {"0003.txt", "missing calibration key P2"});
  expect_error([&] { (void)open_dataloader("kitti_tracking", dir.path(), "0001"); },
               {"sequence 0001 not found", "training: 0003", "testing: none"});
}

TEST(KittiTrackingFiles, MissingImageNamesFile) {
  TempDir dir;
  write_tracking(dir, "P2: 700 0 600 42 0 700 180 0 0 0 1 0\nR0_rect: 1 0 0 0 1 0 0 0 1\n"
                      "Tr_velo_to_cam: 0 -1 0 0 0 0 -1 0 1 0 0 0\n");
  write_png(dir.path() / "training/image_02/0003/000000.png", cv::Mat3b(4, 6, cv::Vec3b(0, 0, 0)));
  auto loader = open_dataloader("kitti_tracking", dir.path(), "0003");
  EXPECT_EQ(loader->load(0).images.size(), 1U);
  expect_error([&] { (void)loader->load(1); }, {"image_02/0003/000001.png", "missing image"});
}

// ---- native manifest ----
std::string manifest(const std::string& frames, const std::string& extra = "") {
  return R"({"schema": "libsnow.sequence/1", "name": "t", "frame_period_s": 0.1,
  "lidar": {"name": "lidar", "point_layout": "xyzitr"},
  "cameras": [{"name": "cam", "width_px": 6, "height_px": 4, "fx": 5, "fy": 5, "cx": 3, "cy": 2,
               "T_lidar_camera": [[0,0,1,0],[-1,0,0,0],[0,-1,0,0],[0,0,0,1]]}],
  "frames": )" + frames + extra + "}";
}

TEST(NativeManifest, ReadsCloudsTimesRingsImagesAndPoses) {
  TempDir dir;
  const float nan = std::numeric_limits<float>::quiet_NaN();
  dir.write("lidar/0.bin", floats_bytes({1, 2, 3, 0.5F, -0.05F, 7, nan, 0, 0, 0, 0, 1}));
  dir.write("lidar/1.bin", floats_bytes({4, 5, 6, 0.25F, 0.04F, 15}));
  write_png(dir.path() / "cam/0.png", cv::Mat3b(4, 6, cv::Vec3b(1, 2, 3)));
  dir.write("gt/poses.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 2 0 1 0 0 0 0 1 0\n");
  dir.write("sequence.json",
            manifest(R"([{"stamp_s": 0.0, "cloud": "lidar/0.bin", "images": {"cam": "cam/0.png"}},
                         {"stamp_s": 0.1, "cloud": "lidar/1.bin"}])",
                     R"(, "ground_truth": {"poses_kitti": "gt/poses.txt"}, "metadata": {"x": 1})"));
  auto loader = open_dataloader("native", dir.path());
  const SequenceInfo& info = loader->info();
  ASSERT_EQ(info.num_frames, 2U);
  EXPECT_TRUE(info.has_point_times);
  EXPECT_TRUE(info.has_ground_truth_poses);
  ASSERT_EQ(info.cameras.size(), 1U);
  const Frame f0 = loader->load(0);
  ASSERT_EQ(f0.cloud.size(), 1U);
  EXPECT_EQ(f0.dropped_nonfinite, 1U);
  EXPECT_FLOAT_EQ(f0.cloud.time_s[0], -0.05F);
  EXPECT_EQ(f0.cloud.ring[0], 7);
  ASSERT_EQ(f0.images.size(), 1U);
  const Frame f1 = loader->load(1);
  EXPECT_EQ(f1.cloud.ring[0], 15);
  EXPECT_TRUE(f1.images.empty());
  EXPECT_DOUBLE_EQ(f1.T_world_lidar_gt->translation().x(), 2.0);
  // PATH may name the manifest file.
  EXPECT_EQ(open_dataloader("native", dir.path() / "sequence.json")->size(), 2U);
}

TEST(NativeManifest, StampsAreRelativeToTheFirstFrame) {
  TempDir dir;
  dir.write("lidar/0.bin", floats_bytes({1, 2, 3, 0.5F, 0, 7}));
  dir.write("lidar/1.bin", floats_bytes({4, 5, 6, 0.25F, 0, 15}));
  write_png(dir.path() / "cam/1.png", cv::Mat3b(4, 6, cv::Vec3b(1, 2, 3)));
  // Absolute (UNIX-time) stamps: frame 0 is at 0 and the spacing is kept, as for every reader.
  dir.write("sequence.json", manifest(R"([{"stamp_s": 1700000000.25, "cloud": "lidar/0.bin"},
                         {"stamp_s": 1700000000.35, "cloud": "lidar/1.bin", "images": {"cam": "cam/1.png"}}])"));
  auto loader = open_dataloader("native", dir.path());
  EXPECT_EQ(loader->load(0).stamp_s, 0.0);
  const Frame f1 = loader->load(1);
  EXPECT_NEAR(f1.stamp_s, 0.1, 1e-6);
  ASSERT_EQ(f1.images.size(), 1U);
  EXPECT_EQ(f1.images[0].stamp_s, f1.stamp_s);
}

TEST(NativeManifest, RejectsPathsEscapingTheFolder) {
  TempDir dir;
  dir.write("m/sequence.json", manifest(R"([{"stamp_s": 0, "cloud": "../../etc/passwd"}])"));
  expect_error([&] { (void)open_dataloader("native", dir.path() / "m"); },
               {"sequence.json", "frames[0].cloud", "escapes"});
  dir.write("m/sequence.json", manifest(R"([{"stamp_s": 0, "cloud": "/etc/passwd"}])"));
  expect_error([&] { (void)open_dataloader("native", dir.path() / "m"); }, {"frames[0].cloud", "absolute"});
  dir.write("m/sequence.json", manifest(R"([{"stamp_s": 0, "cloud": "a/../../x.bin"}])"));
  expect_error([&] { (void)open_dataloader("native", dir.path() / "m"); }, {"escapes"});
}

TEST(NativeManifest, RejectsBadManifests) {
  TempDir dir;
  const auto open = [&] { (void)open_dataloader("native", dir.path()); };
  dir.write("sequence.json", manifest(R"([{"stamp_s": 0.2, "cloud": "a.bin"}, {"stamp_s": 0.1, "cloud": "b.bin"}])"));
  expect_error(open, {"frames[1].stamp_s", "not strictly increasing"});
  dir.write("sequence.json", manifest(R"([{"stamp_s": 0, "cloud": "a.bin", "images": {"cam9": "x.png"}}])"));
  expect_error(open, {"frames[0].images.cam9", "not in cameras"});
  dir.write("sequence.json", manifest(R"([{"stamp_s": 0, "clod": "a.bin"}])"));
  expect_error(open, {"frames[0].clod", "unknown key"});
  dir.write("sequence.json", R"({"schema": "libsnow.sequence/2", "lidar": {}, "frames": []})");
  expect_error(open, {"sequence.json", "unsupported schema 'libsnow.sequence/2'"});
  dir.write("sequence.json", "{\"schema\": ");
  expect_error(open, {"sequence.json", "invalid JSON"});
  dir.write("sequence.json", manifest(R"([{"stamp_s": "zero", "cloud": "a.bin"}])"));
  expect_error(open, {"frames[0].stamp_s", "expected a number"});
}

TEST(NativeManifest, MissingFilesNamedWhenLoading) {
  TempDir dir;
  dir.write("sequence.json", manifest(R"([{"stamp_s": 0, "cloud": "a.bin", "images": {"cam": "c.png"}}])"));
  auto loader = open_dataloader("native", dir.path());
  expect_error([&] { (void)loader->load(0); }, {"a.bin", "not found"});
  dir.write("a.bin", floats_bytes({1, 2, 3, 0, 0, 0}));
  expect_error([&] { (void)loader->load(0); }, {"c.png", "missing image for frame 0"});
  dir.write("c.png", "not a png");
  expect_error([&] { (void)loader->load(0); }, {"c.png", "cannot decode"});
}

// ---- cloud loader ----
TEST(CloudFolder, SortedFilesNoCameras) {
  TempDir dir;
  dir.write("b.bin", floats_bytes({1, 1, 1, 0, 2, 2, 2, 0}));
  dir.write("a.txt", "1 2 3\n");
  dir.write("notes.md", "ignored");
  auto loader = open_dataloader("cloud", dir.path());
  ASSERT_EQ(loader->size(), 2U);
  EXPECT_EQ(loader->load(0).cloud.size(), 1U);  // a.txt first
  EXPECT_EQ(loader->load(1).cloud.size(), 2U);
  EXPECT_DOUBLE_EQ(loader->load(1).stamp_s, 0.1);
  EXPECT_TRUE(loader->info().cameras.empty());
  expect_error<ConfigError>([&] { (void)open_dataloader("cloud", dir.path(), "00"); }, {"no sequence"});
  TempDir empty;
  expect_error([&] { (void)open_dataloader("cloud", empty.path()); }, {"no cloud files"});
}

// ---- PCD ----
std::string pcd_header(const std::string& fields, const std::string& size, const std::string& type,
                       std::size_t points, const std::string& data) {
  std::string count;
  for (std::size_t i = 0; i < size.size(); i += 2) count += " 1";  // one per SIZE entry
  return "# .PCD v0.7\nVERSION 0.7\nFIELDS " + fields + "\nSIZE " + size + "\nTYPE " + type +
         "\nCOUNT" + count + "\nWIDTH " + std::to_string(points) +
         "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(points) + "\nDATA " + data +
         "\n";
}

TEST(Pcd, AsciiAndBinaryWithIntensityRingAndNan) {
  TempDir dir;
  const auto a = dir.write("a.pcd", pcd_header("x y z intensity", "4 4 4 4", "F F F F", 3, "ascii") +
                                        "1 2 3 0.5\nnan nan nan 0\n4 5 6 0.25\n");
  const auto ra = read_cloud(a);
  ASSERT_EQ(ra.cloud.size(), 2U);
  EXPECT_EQ(ra.dropped_nonfinite, 1U);
  EXPECT_FLOAT_EQ(ra.cloud.intensity[1], 0.25F);

  // binary: float x y z, double time, uint16 ring, uint8 tag (ignored)
  std::string body;
  const auto put = [&](const void* p, std::size_t n) { body.append(static_cast<const char*>(p), n); };
  for (int i = 0; i < 2; ++i) {
    const float xyz[3] = {1.0F + static_cast<float>(i), 2, 3};
    const double t = -0.01 * i;
    const std::uint16_t ring = static_cast<std::uint16_t>(5 + i);
    const std::uint8_t tag = 9;
    put(xyz, 12);
    put(&t, 8);
    put(&ring, 2);
    put(&tag, 1);
  }
  const auto b = dir.write("b.pcd", pcd_header("x y z time ring tag", "4 4 4 8 2 1", "F F F F U U", 2, "binary") + body);
  const auto rb = read_cloud(b);
  ASSERT_EQ(rb.cloud.size(), 2U);
  EXPECT_EQ(rb.cloud.xyz[1], Eigen::Vector3f(2, 2, 3));
  EXPECT_FLOAT_EQ(rb.cloud.time_s[1], -0.01F);
  EXPECT_EQ(rb.cloud.ring[1], 6);
  EXPECT_FALSE(rb.cloud.has_intensity());
  const auto e = dir.write("e.pcd", pcd_header("x y z", "4 4 4", "F F F", 0, "binary"));
  EXPECT_TRUE(read_cloud(e).cloud.empty());
}

TEST(Pcd, BinaryCompressedLzf) {
  TempDir dir;
  // Two points, field-major: x x y y z z. LZF stream: one literal run of 12 bytes (x, y of both),
  // then a back-reference copying the 8 y bytes again as z.
  const float xy[4] = {1, 4, 2, 5};
  std::string lzf;
  lzf.push_back(static_cast<char>(15));  // literal run of 16 bytes
  lzf.append(reinterpret_cast<const char*>(xy), 16);
  // back-reference: len 8 -> ctrl len field 6 (8 - 2), distance 8 -> offset 7
  lzf.push_back(static_cast<char>((6 << 5) | 0));
  lzf.push_back(static_cast<char>(7));
  std::string sizes(8, '\0');
  const std::uint32_t comp = static_cast<std::uint32_t>(lzf.size());
  const std::uint32_t raw = 24;
  std::memcpy(sizes.data(), &comp, 4);
  std::memcpy(sizes.data() + 4, &raw, 4);
  const auto f = dir.write("c.pcd", pcd_header("x y z", "4 4 4", "F F F", 2, "binary_compressed") + sizes + lzf);
  const auto r = read_cloud(f);
  ASSERT_EQ(r.cloud.size(), 2U);
  EXPECT_EQ(r.cloud.xyz[0], Eigen::Vector3f(1, 2, 2));
  EXPECT_EQ(r.cloud.xyz[1], Eigen::Vector3f(4, 5, 5));
  // Corrupt: the back-reference points before the start.
  lzf[lzf.size() - 1] = static_cast<char>(100);
  const auto g = dir.write("d.pcd", pcd_header("x y z", "4 4 4", "F F F", 2, "binary_compressed") + sizes + lzf);
  expect_error([&] { (void)read_cloud(g); }, {"d.pcd", "corrupt binary_compressed"});
}

TEST(Pcd, BadHeadersAndTruncatedData) {
  TempDir dir;
  const auto garbage = dir.write("g.pcd", "hello world\n");
  expect_error([&] { (void)read_cloud(garbage); }, {"g.pcd", "unreadable PCD header"});
  const auto nodata = dir.write("n.pcd", "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 1\n");
  expect_error([&] { (void)read_cloud(nodata); }, {"n.pcd", "unreadable PCD header", "no DATA"});
  const auto promise = dir.write("p.pcd", pcd_header("x y z", "4 4 4", "F F F", 10, "binary") + std::string(24, '\0'));
  expect_error([&] { (void)read_cloud(promise); },
               {"p.pcd", "header promises 10 points (120 bytes)", "data holds 24 bytes"});
  const auto promise_a = dir.write("q.pcd", pcd_header("x y z", "4 4 4", "F F F", 3, "ascii") + "1 2 3\n4 5 6\n");
  expect_error([&] { (void)read_cloud(promise_a); }, {"q.pcd", "header promises 3 points", "only 2"});
  const auto absurd = dir.write("h.pcd", pcd_header("x y z", "4 4 4", "F F F", 0, "binary"));
  std::string huge = read_file(absurd);
  huge.replace(huge.find("WIDTH 0"), 7, "WIDTH 4000000000000");
  huge.replace(huge.find("POINTS 0"), 8, "POINTS 4000000000000");
  dir.write("h.pcd", huge);
  expect_error([&] { (void)read_cloud(absurd); }, {"h.pcd", "4000000000000 points", "over the limit"});
  const auto type = dir.write("t.pcd", pcd_header("x y z", "4 4 4", "F F Q", 1, "binary") + std::string(12, '\0'));
  expect_error([&] { (void)read_cloud(type); }, {"t.pcd", "unknown PCD field type 'Q'", "field 'z'"});
  const auto size = dir.write("s.pcd", pcd_header("x y z", "4 4 3", "F F F", 1, "binary") + std::string(12, '\0'));
  expect_error([&] { (void)read_cloud(size); }, {"s.pcd", "type 'F' of size 3"});
  const auto noxyz = dir.write("x.pcd", pcd_header("a b c", "4 4 4", "F F F", 1, "ascii") + "1 2 3\n");
  expect_error([&] { (void)read_cloud(noxyz); }, {"x.pcd", "no x, y, z"});
  const auto mode = dir.write("m.pcd", pcd_header("x y z", "4 4 4", "F F F", 1, "zip"));
  expect_error([&] { (void)read_cloud(mode); }, {"m.pcd", "unknown DATA mode 'zip'"});
  const auto bad = dir.write("b.pcd", pcd_header("x y z", "4 4 4", "F F F", 1, "ascii") + "1 2 x\n");
  expect_error([&] { (void)read_cloud(bad); }, {"b.pcd:", "malformed number 'x'"});
}

// ---- PLY ----
TEST(Ply, AsciiAndBinaryLittleEndian) {
  TempDir dir;
  const auto a = dir.write("a.ply",
                           "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 2\n"
                           "property float x\nproperty float y\nproperty float z\nproperty uchar intensity\n"
                           "element face 0\nproperty list uchar int vertex_indices\nend_header\n"
                           "1 2 3 200\n4 5 6 100\n");
  const auto ra = read_cloud(a);
  ASSERT_EQ(ra.cloud.size(), 2U);
  EXPECT_FLOAT_EQ(ra.cloud.intensity[0], 200.F);
  std::string body;
  for (int i = 0; i < 3; ++i) {
    const double xyz[3] = {0.5 * i, 1, 2};
    body.append(reinterpret_cast<const char*>(xyz), 24);
  }
  const auto b = dir.write("b.ply",
                           "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\n"
                           "property double y\nproperty double z\nend_header\n" + body);
  const auto rb = read_cloud(b);
  ASSERT_EQ(rb.cloud.size(), 3U);
  EXPECT_FLOAT_EQ(rb.cloud.xyz[2].x(), 1.0F);
  const auto t = dir.write("t.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty double x\n"
                                    "property double y\nproperty double z\nend_header\n" + body.substr(0, 50));
  expect_error([&] { (void)read_cloud(t); }, {"t.ply", "header promises 3 vertices"});
  const auto be = dir.write("be.ply", "ply\nformat binary_big_endian 1.0\nelement vertex 0\nproperty float x\n"
                                      "property float y\nproperty float z\nend_header\n");
  expect_error([&] { (void)read_cloud(be); }, {"be.ply", "big_endian is not supported"});
  const auto np = dir.write("np.ply", "solid cube\n");
  expect_error([&] { (void)read_cloud(np); }, {"np.ply", "not a PLY file"});
  const auto hdr = dir.write("h.ply", "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\n");
  expect_error([&] { (void)read_cloud(hdr); }, {"h.ply", "no end_header"});
}

}  // namespace
}  // namespace snow

namespace snow {
namespace {

TEST(SnowInfo, PrintsSummaryAndFailsCleanlyOnBadInput) {
  TempDir dir;
  write_odometry(dir);
  const auto ok = test::run_tool("snow_info", {"--dataloader", "kitti", "--sequence", "00", dir.path().string()});
  EXPECT_EQ(ok.exit_code, 0) << ok.err;
  EXPECT_THAT(ok.out, HasSubstr("frames: 2"));
  EXPECT_THAT(ok.out, HasSubstr("cameras: 4"));
  EXPECT_THAT(ok.out, HasSubstr("frame 0: stamp_s=0.000000 points=2"));
  const auto all = test::run_tool("snow_info", {"--dataloader", "kitti", "--all", dir.path().string()});
  EXPECT_EQ(all.exit_code, 0) << all.err;
  EXPECT_THAT(all.out, HasSubstr("total: points=3"));

  const auto unknown = test::run_tool("snow_info", {"--dataloader", "kity", dir.path().string()});
  EXPECT_FALSE(unknown.signaled);
  EXPECT_NE(unknown.exit_code, 0);
  EXPECT_THAT(unknown.err, HasSubstr("unknown dataloader 'kity'"));

  dir.write("sequences/00/velodyne/000001.bin", std::string(7, '\0'));
  const auto bad = test::run_tool("snow_info", {"--dataloader", "kitti", "--all", dir.path().string()});
  EXPECT_FALSE(bad.signaled);
  EXPECT_EQ(bad.exit_code, 3);
  EXPECT_THAT(bad.err, HasSubstr("000001.bin"));
  EXPECT_THAT(bad.err, HasSubstr("multiple of 16"));
}

}  // namespace
}  // namespace snow

#include <nlohmann/json.hpp>

namespace snow {
namespace {

// A minimal mmdetection3d-style info with one sample: six 8x6 JPEG cameras, a 2-point LiDAR.
nlohmann::json nuscenes_info(const TempDir& dir) {
  const auto mat4 = [](double tx) {
    return nlohmann::json::array({{1, 0, 0, tx}, {0, 1, 0, 0}, {0, 0, 1, 0}, {0, 0, 0, 1}});
  };
  dir.write("lidar.pcd.bin", floats_bytes({1, 2, 3, 100, 7, 4, 5, 6, 50, 31}));
  nlohmann::json images = nlohmann::json::object();
  for (const char* cam : {"CAM_FRONT", "CAM_FRONT_RIGHT", "CAM_FRONT_LEFT", "CAM_BACK", "CAM_BACK_LEFT",
                          "CAM_BACK_RIGHT"}) {
    const fs::path img = dir.path() / "samples" / cam / (std::string(cam) + ".jpg");
    fs::create_directories(img.parent_path());
    cv::imwrite(img.string(), cv::Mat3b(6, 8, cv::Vec3b(0, 0, 0)));
    // Bare file names: resolved below samples/<camera>/ as mmdetection3d writes them.
    images[cam] = {{"img_path", std::string(cam) + ".jpg"},
                   {"cam2img", {{10, 0, 4}, {0, 10, 3}, {0, 0, 1}}},
                   {"lidar2cam", mat4(0.5)},
                   {"timestamp", 100.95}};
  }
  nlohmann::json sample = {{"timestamp", 101.0},
                           {"ego2global", mat4(400)},
                           {"lidar_points", {{"lidar_path", "lidar.pcd.bin"}, {"num_pts_feats", 5},
                                             {"lidar2ego", mat4(1)}}},
                           {"images", images}};
  return {{"data_list", {sample}}};
}

TEST(NuscenesInfoFiles, ReadsMinimalInfo) {
  TempDir dir;
  nlohmann::json info = nuscenes_info(dir);
  info["data_list"].push_back(info["data_list"][0]);
  info["data_list"][1]["timestamp"] = 101.5;
  info["data_list"][1]["ego2global"][0][3] = 402.0;
  dir.write("info.json", info.dump());
  auto loader = open_dataloader("nuscenes_info", dir.path());
  ASSERT_EQ(loader->size(), 2U);
  EXPECT_DOUBLE_EQ(loader->info().frame_period_s, 0.5);
  ASSERT_EQ(loader->info().cameras.size(), 6U);
  EXPECT_EQ(loader->info().cameras[0].width_px, 8);
  EXPECT_DOUBLE_EQ(loader->info().cameras[0].T_lidar_camera.translation().x(), -0.5);
  const Frame f = loader->load(1);
  EXPECT_DOUBLE_EQ(f.stamp_s, 0.5);
  EXPECT_EQ(f.cloud.ring, (std::vector<std::uint16_t>{7, 31}));
  EXPECT_EQ(f.images.size(), 6U);
  EXPECT_NEAR(loader->load(0).images[0].stamp_s, -0.05, 1e-9);  // exposure before the LiDAR time
  EXPECT_NEAR(f.T_world_lidar_gt->translation().x(), 2.0, 1e-9);
}

TEST(NuscenesInfoFiles, BadInputsNameFieldAndFile) {
  TempDir dir;
  const auto open = [&] { (void)open_dataloader("nuscenes_info", dir.path() / "info.json"); };
  nlohmann::json info = nuscenes_info(dir);
  nlohmann::json bad = info;
  bad["data_list"][0]["images"].erase("CAM_BACK");
  dir.write("info.json", bad.dump());
  expect_error(open, {"info.json", "data_list[0].images", "missing key 'CAM_BACK'"});
  bad = info;
  bad["data_list"][0]["images"]["CAM_FRONT"]["lidar2cam"][0][0] = 2.0;
  dir.write("info.json", bad.dump());
  expect_error(open, {"data_list[0].images.CAM_FRONT.lidar2cam", "not orthonormal"});
  bad = info;
  bad["data_list"][0]["images"]["CAM_FRONT"]["cam2img"] = {{1, 2}, {3, 4}};
  dir.write("info.json", bad.dump());
  expect_error(open, {"cam2img", "3x3"});
  bad = info;
  bad["data_list"].push_back(info["data_list"][0]);
  dir.write("info.json", bad.dump());
  expect_error(open, {"data_list[1].timestamp", "not strictly increasing"});
  dir.write("info.json", info.dump());
  dir.write("lidar.pcd.bin", std::string(30, '\0'));
  auto loader = open_dataloader("nuscenes_info", dir.path() / "info.json");
  expect_error([&] { (void)loader->load(0); }, {"lidar.pcd.bin", "multiple of 20"});
  fs::remove(dir.path() / "samples" / "CAM_BACK" / "CAM_BACK.jpg");
  dir.write("lidar.pcd.bin", "");
  expect_error([&] { (void)loader->load(0); }, {"CAM_BACK.jpg", "missing image for frame 0"});
}

TEST(Ply, AbsurdVertexCountIsRejectedBeforeAllocating) {
  TempDir dir;
  const auto f = dir.write("a.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\n"
                                    "property float x\nproperty float y\nproperty float z\nend_header\n");
  expect_error([&] { (void)read_cloud(f); }, {"a.ply", "99999999999 points", "over the limit"});
}

}  // namespace
}  // namespace snow
