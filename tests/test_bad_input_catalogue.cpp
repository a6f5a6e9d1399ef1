// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// The bad-input catalogue (issue 11): every CLI is fed malformed inputs, one table row each, and
// must exit nonzero with a message naming the offending file / field / line, without a signal,
// without leaving partial output, within a time and memory bound. docs/robustness.md lists the rows.
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "support/test_support.hpp"

namespace snow {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

// ------------------------------------------------------------------------------- input makers

void write_bytes(const fs::path& p, const std::string& bytes) {
  fs::create_directories(p.parent_path());
  std::ofstream out(p, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

std::string floats(const std::vector<float>& v) {
  std::string s(v.size() * sizeof(float), '\0');
  std::memcpy(s.data(), v.data(), s.size());
  return s;
}

/// A KITTI-like scan: a ground plane and a few boxes (x y z intensity, 16 B per point).
std::string scan_bin(unsigned seed, std::size_t n = 1500) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0F, 1.0F);
  std::vector<float> v;
  v.reserve(n * 4);
  for (std::size_t i = 0; i < n; ++i) {
    float x = 20.0F * u(rng);
    float y = 20.0F * u(rng);
    float z = -1.7F + 0.02F * u(rng);
    if (i % 3 == 0) {  // boxes of 1.6 m at four places
      const float cx = (i % 4 < 2) ? 8.0F : -6.0F;
      const float cy = (i % 2 == 0) ? 4.0F : -5.0F;
      x = cx + 0.8F * u(rng);
      y = cy + 0.8F * u(rng);
      z = -1.7F + 0.8F * (u(rng) + 1.0F);
    }
    v.insert(v.end(), {x, y, z, 0.5F});
  }
  return floats(v);
}

constexpr const char* kP = "7.188560e+02 0 6.071928e+02 0 0 7.188560e+02 1.852157e+02 0 0 0 1 0";
constexpr const char* kTr = "0 -1 0 0 0 0 -1 0 1 0 0 0";

std::string odometry_calib() {
  std::string s;
  for (const char* key : {"P0: ", "P1: ", "P2: ", "P3: "}) s.append(key).append(kP).append("\n");
  return s.append("Tr: ").append(kTr).append("\n");
}

/// A valid KITTI odometry root `root` with sequence 00 of three scans; returns the sequence folder.
fs::path kitti_odometry(const fs::path& root) {
  const fs::path seq = root / "sequences" / "00";
  for (unsigned i = 0; i < 3; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "%06u.bin", i);
    write_bytes(seq / "velodyne" / name, scan_bin(i));
  }
  write_bytes(seq / "calib.txt", odometry_calib());
  write_bytes(seq / "times.txt", "0.0\n0.1\n0.2\n");
  return seq;
}

/// A valid KITTI tracking root with sequence 0000 (one scan); returns the calib file.
fs::path kitti_tracking(const fs::path& root) {
  write_bytes(root / "training" / "velodyne" / "0000" / "000000.bin", scan_bin(7));
  const fs::path calib = root / "training" / "calib" / "0000.txt";
  write_bytes(calib, std::string("P0: ") + kP + "\nP1: " + kP + "\nP2: " + kP + "\nP3: " + kP +
                         "\nR_rect 1 0 0 0 1 0 0 0 1\nTr_velo_cam " + kTr + "\n");
  return calib;
}

/// A native sequence folder whose manifest has `frames` (JSON array text) and extra top-level
/// members `extra`; lidar/00000N.bin exist for three frames.
fs::path native_sequence(const fs::path& dir, const std::string& frames, const std::string& extra = "",
                         const std::string& schema = "libsnow.sequence/1") {
  for (unsigned i = 0; i < 3; ++i) {
    char name[32];
    std::snprintf(name, sizeof name, "lidar/%06u.bin", i);
    write_bytes(dir / name, scan_bin(10 + i, 600));
  }
  write_bytes(dir / "sequence.json", R"({"schema": ")" + schema +
                                         R"(", "name": "bad", "frame_period_s": 0.1,
 "lidar": {"name": "lidar", "point_layout": "xyzi"}, "cameras": [], "frames": )" +
                                         frames + extra + "}");
  return dir;
}

const std::string kThreeFrames =
    R"([{"stamp_s": 0.0, "cloud": "lidar/000000.bin"}, {"stamp_s": 0.1, "cloud": "lidar/000001.bin"},
 {"stamp_s": 0.2, "cloud": "lidar/000002.bin"}])";

std::string pcd_header(const std::string& fields_size_type_count, std::uint64_t points, const char* data) {
  return "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n" + fields_size_type_count +
         "WIDTH " + std::to_string(points) + "\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " +
         std::to_string(points) + "\nDATA " + data + "\n";
}
const std::string kXyzFields = "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n";

std::string kitti_poses(std::size_t n) {
  std::string s;
  for (std::size_t i = 0; i < n; ++i) s += "1 0 0 " + std::to_string(i) + " 0 1 0 0 0 0 1 0\n";
  return s;
}

fs::path golden_graph() { return test::source_dir() / "tests" / "golden" / "scene_small.4dsg.json"; }

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

void write_png(const fs::path& p, int w, int h) {
  fs::create_directories(p.parent_path());
  cv::Mat3b img(h, w, cv::Vec3b(90, 120, 150));
  ASSERT_TRUE(cv::imwrite(p.string(), img));
}

const std::string kRequest =
    R"({"model": "m", "messages": [{"role": "user", "content": "Which object is closest?"}]})";

fs::path sam2_model(const char* name) {
  return fs::path(SNOW_BINARY_DIR) / "tests" / "sam2_models" / (std::string(name) + ".onnx");
}

// --------------------------------------------------------------------------------- the table

/// What one row runs, built inside the row's scratch folder `dir`.
struct BadRun {
  BadRun(std::vector<std::string> a, std::vector<std::string> e) : args(std::move(a)), expect_in_err(std::move(e)) {}
  std::vector<std::string> args;
  std::vector<std::string> expect_in_err;  ///< every substring must appear on stderr
  std::vector<fs::path> must_not_exist;    ///< outputs a failed run must not leave behind
  int expect_exit = 3;                     ///< 3 = bad input (snow::Error), 2 = usage
  std::string stdin_data;
  std::string skip;                        ///< non-empty: skip the row with this reason
  bool drop_root = false;                  ///< run as nobody when root (permission rows)
};

struct Row {
  const char* name;  ///< gtest parameter name
  const char* tool;
  std::function<BadRun(const fs::path& dir)> make;
};

/// snow_run's outputs that must not exist after a failed run in `out`.
std::vector<fs::path> run_outputs(const fs::path& out) {
  return {out / "4dsg.json", out / "poses_kitti.txt", out / "run_report.json", out / "prompt.txt",
          out / "labels" / "000000.label", out / "viz" / "bev.png"};
}

/// Makes `p` unreadable (chmod 000) for the row's tool. Root ignores file permissions, so as root
/// the tool runs without root's capabilities, or as nobody (RunLimits::drop_root); otherwise a
/// user whose reads chmod 000 does not block (CAP_DAC_OVERRIDE) skips the row.
void make_unreadable(const fs::path& p, BadRun& run) {
  ::chmod(p.c_str(), 0);
  if (::geteuid() == 0) {
    // Only the file's own mode may stop the read: every folder above it must be searchable by
    // others (for the nobody fallback), or the row would pass for the wrong reason.
    for (fs::path dir = p.parent_path(); !dir.empty(); dir = dir.parent_path()) {
      struct stat st {};
      if (::stat(dir.c_str(), &st) != 0 || (st.st_mode & S_IXOTH) == 0) {
        run.skip = "running as root, and " + dir.string() + " is not searchable by nobody";
        return;
      }
      if (dir == dir.parent_path()) break;
    }
    run.drop_root = true;
    return;
  }
  std::ifstream probe(p);
  if (probe.good()) run.skip = "chmod 000 does not block reads for this user (CAP_DAC_OVERRIDE?)";
}

std::vector<Row> catalogue() {
  std::vector<Row> rows;
  const auto add = [&](const char* name, const char* tool, std::function<BadRun(const fs::path&)> make) {
    rows.push_back({name, tool, std::move(make)});
  };
  // The most common dataset shape for the dataloader rows: a KITTI odometry root, one file broken.
  const auto kitti_info = [](const fs::path& root) {
    return std::vector<std::string>{"--dataloader", "kitti", "--sequence", "00", root.string(), "--all"};
  };

  // ------------------------------------------------------------------- clouds (snow_info, cloud)
  add("EmptyPcd", "snow_info", [](const fs::path& d) {
    write_bytes(d / "empty.pcd", "");
    return BadRun{{"--dataloader", "cloud", (d / "empty.pcd").string()}, {"empty.pcd", "no DATA line"}};
  });
  add("EmptyPly", "snow_info", [](const fs::path& d) {
    write_bytes(d / "empty.ply", "");
    return BadRun{{"--dataloader", "cloud", (d / "empty.ply").string()}, {"empty.ply"}};
  });
  add("TruncatedBinScan", "snow_info", [](const fs::path& d) {
    write_bytes(d / "scan.bin", scan_bin(1).substr(0, 100));
    return BadRun{{"--dataloader", "cloud", (d / "scan.bin").string()}, {"scan.bin", "not a multiple of 16"}};
  });
  add("TruncatedNuScenesScan", "snow_info", [](const fs::path& d) {
    write_bytes(d / "scan.pcd.bin", std::string(45, '\0'));
    return BadRun{{"--dataloader", "cloud", (d / "scan.pcd.bin").string()}, {"scan.pcd.bin", "multiple of 20"}};
  });
  add("PcdHeaderPromisesMorePoints", "snow_info", [](const fs::path& d) {
    write_bytes(d / "short.pcd", pcd_header(kXyzFields, 1000, "binary") + std::string(24, '\0'));
    return BadRun{{"--dataloader", "cloud", (d / "short.pcd").string()}, {"short.pcd", "header promises 1000 points"}};
  });
  add("PcdAsciiFewerLinesThanPoints", "snow_info", [](const fs::path& d) {
    write_bytes(d / "short.pcd", pcd_header(kXyzFields, 5, "ascii") + "1 2 3\n4 5 6\n");
    return BadRun{{"--dataloader", "cloud", (d / "short.pcd").string()}, {"short.pcd"}};
  });
  add("PcdAbsurdPointCount", "snow_info", [](const fs::path& d) {
    write_bytes(d / "huge.pcd", pcd_header(kXyzFields, 1000000000000ULL, "binary") + std::string(48, '\0'));
    return BadRun{{"--dataloader", "cloud", (d / "huge.pcd").string()}, {"huge.pcd", "over the limit"}};
  });
  add("PcdCompressedAbsurdSize", "snow_info", [](const fs::path& d) {
    // binary_compressed: claims a 4 GiB decompressed payload from 8 bytes.
    std::string body = pcd_header(kXyzFields, 3, "binary_compressed");
    const std::uint32_t sizes[2] = {8, 0xFFFFFFF0U};
    body.append(reinterpret_cast<const char*>(sizes), sizeof sizes);
    body.append(8, '\x01');
    write_bytes(d / "lzf.pcd", body);
    return BadRun{{"--dataloader", "cloud", (d / "lzf.pcd").string()}, {"lzf.pcd"}};
  });
  add("PcdUnknownFieldType", "snow_info", [](const fs::path& d) {
    write_bytes(d / "q.pcd", pcd_header("FIELDS x y z\nSIZE 4 4 4\nTYPE Q F F\nCOUNT 1 1 1\n", 1, "ascii") + "1 2 3\n");
    return BadRun{{"--dataloader", "cloud", (d / "q.pcd").string()}, {"q.pcd", "unknown PCD field type 'Q'", "'x'"}};
  });
  add("PcdMissingZField", "snow_info", [](const fs::path& d) {
    write_bytes(d / "xy.pcd", pcd_header("FIELDS x y\nSIZE 4 4\nTYPE F F\nCOUNT 1 1\n", 1, "ascii") + "1 2\n");
    return BadRun{{"--dataloader", "cloud", (d / "xy.pcd").string()}, {"xy.pcd", "z"}};
  });
  add("PlyAbsurdVertexCount", "snow_info", [](const fs::path& d) {
    write_bytes(d / "huge.ply", "ply\nformat binary_little_endian 1.0\nelement vertex 99999999999999\n"
                                "property float x\nproperty float y\nproperty float z\nend_header\n" +
                                    std::string(12, '\0'));
    return BadRun{{"--dataloader", "cloud", (d / "huge.ply").string()}, {"huge.ply", "over the limit"}};
  });
  add("PlyBigEndian", "snow_info", [](const fs::path& d) {
    write_bytes(d / "be.ply", "ply\nformat binary_big_endian 1.0\nelement vertex 1\nproperty float x\n"
                              "property float y\nproperty float z\nend_header\n" + std::string(12, '\0'));
    return BadRun{{"--dataloader", "cloud", (d / "be.ply").string()}, {"be.ply", "big"}};
  });
  add("TextCloudNonNumeric", "snow_info", [](const fs::path& d) {
    write_bytes(d / "pts.txt", "1 2 3\n4 five 6\n");
    return BadRun{{"--dataloader", "cloud", (d / "pts.txt").string()}, {"pts.txt:2", "five"}};
  });
  add("TextCloudRaggedColumns", "snow_info", [](const fs::path& d) {
    write_bytes(d / "pts.txt", "1 2 3\n4 5 6 7\n");
    return BadRun{{"--dataloader", "cloud", (d / "pts.txt").string()}, {"pts.txt:2"}};
  });
  add("UnknownCloudExtension", "snow_info", [](const fs::path& d) {
    write_bytes(d / "scan.las", "LASF");
    return BadRun{{"--dataloader", "cloud", (d / "scan.las").string()}, {"scan.las", "unknown cloud format"}};
  });
  add("CloudPathIsADirectory", "snow_info", [](const fs::path& d) {
    fs::create_directories(d / "scan.bin");
    return BadRun{{"--dataloader", "cloud", (d / "scan.bin").string()}, {"scan.bin"}};
  });

  // ------------------------------------------------------------------ KITTI odometry / tracking
  add("KittiTruncatedScan", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "velodyne" / "000001.bin", scan_bin(1).substr(0, 1000));
    return BadRun{kitti_info(d), {"000001.bin", "not a multiple of 16"}};
  });
  add("KittiCalibMissingTr", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "calib.txt", std::string("P0: ") + kP + "\nP2: " + kP + "\n");
    return BadRun{kitti_info(d), {"calib.txt", "Tr"}};
  });
  add("KittiCalibNonNumeric", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "calib.txt", std::string("P0: ") + kP + "\nTr: 0 -1 0 0 0 0 -l 0 1 0 0 0\n");
    return BadRun{kitti_info(d), {"calib.txt:2", "'-l'"}};
  });
  add("KittiCalibNaN", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "calib.txt", std::string("P0: ") + kP + "\nTr: 0 -1 0 0 0 0 -1 0 1 0 nan 0\n");
    return BadRun{kitti_info(d), {"calib.txt:2", "non-finite"}};
  });
  add("KittiCalibTrNotRigid", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "calib.txt", std::string("P0: ") + kP + "\nTr: 2 0 0 0 0 2 0 0 0 0 2 0\n");
    return BadRun{kitti_info(d), {"calib.txt", "Tr", "rigid"}};
  });
  add("KittiCalibWrongCount", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "calib.txt", std::string("P0: ") + kP + "\nTr: 1 0 0 0 0 1 0 0 0 0 1\n");
    return BadRun{kitti_info(d), {"calib.txt", "Tr"}};
  });
  add("KittiCalibIsADirectory", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    fs::remove(seq / "calib.txt");
    fs::create_directories(seq / "calib.txt");
    return BadRun{kitti_info(d), {"calib.txt", "is a directory"}};
  });
  add("KittiCalibEmpty", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "calib.txt", "");
    return BadRun{kitti_info(d), {"calib.txt", "Tr"}};
  });
  add("KittiCalibUnreadable", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    BadRun r{kitti_info(d), {"calib.txt", "cannot open"}};
    make_unreadable(seq / "calib.txt", r);
    return r;
  });
  add("KittiTimesNonMonotonic", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "times.txt", "0.0\n0.2\n0.1\n");
    return BadRun{kitti_info(d), {"times.txt:3", "not strictly increasing"}};
  });
  add("KittiTimesTooFew", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "times.txt", "0.0\n0.1\n");
    return BadRun{kitti_info(d), {"times.txt", "2 timestamps for 3 scans"}};
  });
  add("KittiTimesInf", "snow_info", [kitti_info](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "times.txt", "0.0\ninf\n0.2\n");
    return BadRun{kitti_info(d), {"times.txt:2"}};
  });
  add("KittiPosesMalformed", "snow_info", [kitti_info](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "poses" / "00.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1\n1 0 0 0 0 1 0 0 0 0 1 0\n");
    return BadRun{kitti_info(d), {"00.txt:2", "12"}};
  });
  add("KittiPosesNotARotation", "snow_info", [kitti_info](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "poses" / "00.txt", "1 0 0 0 0 1 0 0 0 0 1 0\n3 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0 1 0\n");
    return BadRun{kitti_info(d), {"00.txt:2", "rotation"}};
  });
  add("KittiSequenceMissing", "snow_info", [](const fs::path& d) {
    kitti_odometry(d);
    return BadRun{{"--dataloader", "kitti", "--sequence", "07", d.string()}, {"sequence 07 not found"}};
  });
  add("KittiTrackingCalibMissingP2", "snow_info", [](const fs::path& d) {
    const fs::path calib = kitti_tracking(d);
    write_bytes(calib, std::string("P0: ") + kP + "\nR_rect 1 0 0 0 1 0 0 0 1\nTr_velo_cam " + kTr + "\n");
    return BadRun{{"--dataloader", "kitti_tracking", "--sequence", "0", d.string()}, {"0000.txt", "P2"}};
  });
  add("KittiTrackingCalibMissingTrVeloToCam", "snow_info", [](const fs::path& d) {
    const fs::path calib = kitti_tracking(d);
    write_bytes(calib, std::string("P2: ") + kP + "\nR0_rect: 1 0 0 0 1 0 0 0 1\n");
    return BadRun{{"--dataloader", "kitti_tracking", "--sequence", "0", d.string()},
               {"0000.txt", "Tr_velo_to_cam / Tr_velo_cam"}};
  });

  // ------------------------------------------------------------------ native manifest, nuScenes
  const auto native_info = [](const fs::path& seq) {
    return std::vector<std::string>{"--dataloader", "native", seq.string(), "--all"};
  };
  add("ManifestPathEscapesFolder", "snow_info", [native_info](const fs::path& d) {
    write_bytes(d / "secret.bin", scan_bin(3, 10));
    const fs::path seq = native_sequence(
        d / "seq", R"([{"stamp_s": 0.0, "cloud": "lidar/000000.bin"}, {"stamp_s": 0.1, "cloud": "lidar/../../secret.bin"}])");
    return BadRun{native_info(seq), {"frames[1].cloud", "escapes the manifest's folder"}};
  });
  add("ManifestAbsolutePath", "snow_info", [native_info](const fs::path& d) {
    write_bytes(d / "secret.bin", scan_bin(3, 10));
    const fs::path seq = native_sequence(
        d / "seq", R"([{"stamp_s": 0.0, "cloud": ")" + (d / "secret.bin").string() + R"("}])");
    return BadRun{native_info(seq), {"frames[0].cloud"}};
  });
  add("ManifestNonMonotonicStamps", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(
        d / "seq", R"([{"stamp_s": 0.0, "cloud": "lidar/000000.bin"}, {"stamp_s": 0.2, "cloud": "lidar/000001.bin"},
 {"stamp_s": 0.1, "cloud": "lidar/000002.bin"}])");
    return BadRun{native_info(seq), {"sequence.json", "frames[2].stamp_s", "not strictly increasing"}};
  });
  add("ManifestNewerSchema", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames, "", "libsnow.sequence/2");
    return BadRun{native_info(seq), {"sequence.json", "libsnow.sequence/2"}};
  });
  add("ManifestUnknownKey", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames, R"(, "frame_perid_s": 0.1)");
    return BadRun{native_info(seq), {"sequence.json", "frame_perid_s"}};
  });
  add("ManifestWrongType", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(
        d / "seq", R"([{"stamp_s": "zero", "cloud": "lidar/000000.bin"}])");
    return BadRun{native_info(seq), {"sequence.json", "frames[0].stamp_s"}};
  });
  add("ManifestInfiniteNumber", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(
        d / "seq", R"([{"stamp_s": 0.0, "cloud": "lidar/000000.bin"}, {"stamp_s": 1e999, "cloud": "lidar/000001.bin"}])");
    return BadRun{native_info(seq), {"sequence.json", "1e999"}};  // JSON cannot hold it: a parse error
  });
  add("ManifestNameNotUtf8", "snow_info", [native_info](const fs::path& d) {
    // JSON text must be UTF-8: a raw Latin-1 byte is a parse error naming the file (write \u00e9).
    const fs::path seq = native_sequence(d / "seq", kThreeFrames);
    std::string text = read_text(seq / "sequence.json");
    text.replace(text.find("\"bad\""), 5, "\"b\xE9" "d\"");
    write_bytes(seq / "sequence.json", text);
    return BadRun{native_info(seq), {"sequence.json"}};
  });
  add("ManifestEmptyFile", "snow_info", [native_info](const fs::path& d) {
    write_bytes(d / "seq" / "sequence.json", "");
    return BadRun{native_info(d / "seq"), {"sequence.json"}};
  });
  add("ManifestTruncated", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames);
    const std::string text = read_text(seq / "sequence.json");
    write_bytes(seq / "sequence.json", text.substr(0, text.size() / 2));
    return BadRun{native_info(seq), {"sequence.json"}};
  });
  add("ManifestCloudIsADirectory", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames);
    fs::remove(seq / "lidar" / "000001.bin");
    fs::create_directories(seq / "lidar" / "000001.bin");
    return BadRun{native_info(seq), {"000001.bin", "is a directory"}};
  });
  add("ManifestCloudMissing", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames);
    fs::remove(seq / "lidar" / "000002.bin");
    return BadRun{native_info(seq), {"000002.bin"}};
  });
  add("ManifestCloudTruncated", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames);
    write_bytes(seq / "lidar" / "000001.bin", std::string(17, '\0'));
    return BadRun{native_info(seq), {"000001.bin", "multiple of 16"}};
  });
  add("ManifestGroundTruthCountMismatch", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames, R"(, "ground_truth": {"poses_kitti": "gt.txt"})");
    write_bytes(seq / "gt.txt", kitti_poses(2));
    return BadRun{native_info(seq), {"gt.txt"}};
  });
  add("ManifestUnreadable", "snow_info", [native_info](const fs::path& d) {
    const fs::path seq = native_sequence(d / "seq", kThreeFrames);
    BadRun r{native_info(seq), {"sequence.json", "cannot open"}};
    make_unreadable(seq / "sequence.json", r);
    return r;
  });
  add("NuScenesInfoNotJson", "snow_info", [](const fs::path& d) {
    write_bytes(d / "info.json", "{\"data_list\": [");
    return BadRun{{"--dataloader", "nuscenes_info", (d / "info.json").string()}, {"info.json"}};
  });
  add("NuScenesInfoWrongShape", "snow_info", [](const fs::path& d) {
    write_bytes(d / "info.json", R"({"metainfo": {}, "data_list": [{"timestamp": "noon"}]})");
    return BadRun{{"--dataloader", "nuscenes_info", (d / "info.json").string()}, {"info.json", "data_list[0]"}};
  });
  add("UnknownDataloader", "snow_info", [](const fs::path& d) {
    return BadRun{{"--dataloader", "kittti", d.string()}, {"kittti"}};
  });
  add("DatasetPathMissing", "snow_info", [](const fs::path& d) {
    return BadRun{{"--dataloader", "kitti", "--sequence", "00", (d / "nowhere").string()}, {"nowhere"}};
  });

  // --------------------------------------------------------------------------- snow_odometry
  const auto odometry_args = [](const fs::path& d, const fs::path& out) {
    return std::vector<std::string>{"--dataloader", "kitti", "--sequence", "00", d.string(),
                                    "--output", out.string(), "--diagnostics", (d / "diag.tsv").string()};
  };
  add("OdometryTruncatedScan", "snow_odometry", [odometry_args](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "velodyne" / "000002.bin", scan_bin(2).substr(0, 4001));
    BadRun r{odometry_args(d, d / "poses.txt"), {"000002.bin"}};
    r.must_not_exist = {d / "poses.txt", d / "diag.tsv"};
    return r;
  });
  add("OdometryConfigUnknownKey", "snow_odometry", [odometry_args](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "odo.json", R"({"max_range_m": 80, "voxel_sise_m": 1.0})");
    BadRun r{odometry_args(d, d / "poses.txt"), {"odo.json", "voxel_sise_m"}};
    r.args.insert(r.args.end(), {"--config", (d / "odo.json").string()});
    r.must_not_exist = {d / "poses.txt", d / "diag.tsv"};
    return r;
  });
  add("OdometryConfigWrongType", "snow_odometry", [odometry_args](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "odo.json", R"({"max_range_m": "far"})");
    BadRun r{odometry_args(d, d / "poses.txt"), {"odo.json", "max_range_m"}};
    r.args.insert(r.args.end(), {"--config", (d / "odo.json").string()});
    r.must_not_exist = {d / "poses.txt"};
    return r;
  });
  add("OdometryConfigNotJson", "snow_odometry", [odometry_args](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "odo.json", "max_range_m = 80\n");
    BadRun r{odometry_args(d, d / "poses.txt"), {"odo.json"}};
    r.args.insert(r.args.end(), {"--config", (d / "odo.json").string()});
    r.must_not_exist = {d / "poses.txt"};
    return r;
  });
  add("OdometryConfigIsADirectory", "snow_odometry", [odometry_args](const fs::path& d) {
    kitti_odometry(d);
    fs::create_directories(d / "odo.json");
    BadRun r{odometry_args(d, d / "poses.txt"), {"odo.json", "is a directory"}};
    r.args.insert(r.args.end(), {"--config", (d / "odo.json").string()});
    r.must_not_exist = {d / "poses.txt"};
    return r;
  });
  add("OdometryTimesNonMonotonic", "snow_odometry", [odometry_args](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "times.txt", "0.0\n0.1\n0.1\n");
    BadRun r{odometry_args(d, d / "poses.txt"), {"times.txt:3"}};
    r.must_not_exist = {d / "poses.txt"};
    return r;
  });
  add("OdometryDiagnosticsIsADirectory", "snow_odometry", [odometry_args](const fs::path& d) {
    kitti_odometry(d);
    fs::create_directories(d / "diag.tsv");
    BadRun r{odometry_args(d, d / "poses.txt"), {"diag.tsv", "is a directory"}};
    r.must_not_exist = {d / "poses.txt"};  // poses and diagnostics appear together or not at all
    return r;
  });

  // -------------------------------------------------------------------------------- snow_run
  const auto run_args = [](const fs::path& d) {
    return std::vector<std::string>{"--dataloader", "kitti", "--sequence", "00", d.string(),
                                    "--output", (d / "out").string(), "--quiet"};
  };
  const auto run_row = [run_args](const fs::path& d, std::vector<std::string> expect,
                                  std::vector<std::string> extra = {}) {
    BadRun r{run_args(d), std::move(expect)};
    r.args.insert(r.args.end(), extra.begin(), extra.end());
    r.must_not_exist = run_outputs(d / "out");
    return r;
  };
  add("RunTruncatedScanMidSequence", "snow_run", [run_row](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "velodyne" / "000002.bin", scan_bin(2).substr(0, 999));
    return run_row(d, {"000002.bin"});
  });
  add("RunConfigUnknownKey", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "cfg.json", R"({"cluster": {"hdbscan": {"min_cluster_sise": 5}}})");
    return run_row(d, {"cfg.json", "min_cluster_sise"}, {"--config", (d / "cfg.json").string()});
  });
  add("RunConfigWrongType", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "cfg.json", R"({"tracker": {"window_size": "ten"}})");
    return run_row(d, {"cfg.json", "window_size"}, {"--config", (d / "cfg.json").string()});
  });
  add("RunConfigEmptyFile", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "cfg.json", "");
    return run_row(d, {"cfg.json"}, {"--config", (d / "cfg.json").string()});
  });
  add("RunConfigIsADirectory", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    fs::create_directories(d / "cfg.json");
    return run_row(d, {"cfg.json"}, {"--config", (d / "cfg.json").string()});
  });
  add("RunSetUnknownKey", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    return run_row(d, {"tracker.windw_size"}, {"--set", "tracker.windw_size=3"});
  });
  add("RunSetOutOfRange", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    return run_row(d, {"window_size"}, {"--set", "tracker.window_size=-3"});
  });
  add("RunSetMaxObjectsPerFrameZero", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    return run_row(d, {"max_objects_per_frame", "[1, 65535]", "got 0"}, {"--set", "max_objects_per_frame=0"});
  });
  add("RunConfigMaxObjectsPerFrameTooLarge", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "cfg.json", R"({"max_objects_per_frame": 70000})");
    return run_row(d, {"cfg.json", "max_objects_per_frame", "70000"}, {"--config", (d / "cfg.json").string()});
  });
  add("RunSetMaxObjectsPerFrameWrongType", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    return run_row(d, {"max_objects_per_frame", "integer"}, {"--set", "max_objects_per_frame=many"});
  });
  add("RunCalibMissingTr", "snow_run", [run_row](const fs::path& d) {
    const fs::path seq = kitti_odometry(d);
    write_bytes(seq / "calib.txt", std::string("P0: ") + kP + "\n");
    return run_row(d, {"calib.txt", "Tr"});
  });
  add("RunManifestEscapes", "snow_run", [](const fs::path& d) {
    write_bytes(d / "secret.bin", scan_bin(3, 10));
    const fs::path seq = native_sequence(d / "seq", R"([{"stamp_s": 0.0, "cloud": "../secret.bin"}])");
    BadRun r{{"--dataloader", "native", seq.string(), "--output", (d / "out").string(), "--quiet"},
          {"frames[0].cloud", "escapes"}};
    r.must_not_exist = run_outputs(d / "out");
    return r;
  });
  add("RunOutputIsAFile", "snow_run", [run_args](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "out", "not a folder");
    return BadRun{run_args(d), {"out", "not a folder"}};
  });
  add("RunOnnxFileIsNotOnnx", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    write_bytes(d / "enc.onnx", "this is not a protobuf");
    write_bytes(d / "dec.onnx", "neither is this");
    return run_row(d, {"enc.onnx"}, {"--segmenter", "sam2", "--sam2-encoder", (d / "enc.onnx").string(),
                                     "--sam2-decoder", (d / "dec.onnx").string()});
  });
  add("RunOnnxWrongContract", "snow_run", [run_row](const fs::path& d) {
    kitti_odometry(d);
    BadRun r = run_row(d, {"bad_renamed_decoder.onnx"},
                    {"--segmenter", "sam2", "--sam2-encoder", sam2_model("a_encoder").string(),
                     "--sam2-decoder", sam2_model("bad_renamed_decoder").string()});
    if (!fs::exists(sam2_model("bad_renamed_decoder"))) r.skip = "SAM2 stand-in models not built (no ONNX Runtime)";
    return r;
  });

  // ---------------------------------------------------------------------------- snow_segment
  const auto segment_row = [](const fs::path& d, const fs::path& image, const fs::path& prompts,
                              std::vector<std::string> expect, std::vector<std::string> extra = {}) {
    BadRun r{{"--image", image.string(), "--prompts", prompts.string(), "--output", (d / "masks").string()},
          std::move(expect)};
    r.args.insert(r.args.end(), extra.begin(), extra.end());
    r.must_not_exist = {d / "masks" / "masks.json", d / "masks" / "mask_000.png"};
    return r;
  };
  const auto good_prompts = [](const fs::path& d) {
    write_bytes(d / "prompts.json", R"([{"points": [[20, 16]], "labels": [1]}])");
    return d / "prompts.json";
  };
  add("SegmentImageNotAnImage", "snow_segment", [segment_row, good_prompts](const fs::path& d) {
    write_bytes(d / "img.png", std::string(200, 'x'));
    return segment_row(d, d / "img.png", good_prompts(d), {"img.png", "cannot decode"});
  });
  add("SegmentImageEmptyFile", "snow_segment", [segment_row, good_prompts](const fs::path& d) {
    write_bytes(d / "img.png", "");
    return segment_row(d, d / "img.png", good_prompts(d), {"img.png"});
  });
  add("SegmentImageIsADirectory", "snow_segment", [segment_row, good_prompts](const fs::path& d) {
    fs::create_directories(d / "img.png");
    return segment_row(d, d / "img.png", good_prompts(d), {"img.png"});
  });
  add("SegmentPromptsNotJson", "snow_segment", [segment_row](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    write_bytes(d / "prompts.json", "[{\"points\": [[20, 16]]");
    return segment_row(d, d / "img.png", d / "prompts.json", {"prompts.json"});
  });
  add("SegmentPromptsWrongType", "snow_segment", [segment_row](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    write_bytes(d / "prompts.json", R"([{"points": [[20, "y"]], "labels": [1]}])");
    return segment_row(d, d / "img.png", d / "prompts.json", {"prompts.json", "[0].points[0]"});
  });
  add("SegmentPromptsUnknownKey", "snow_segment", [segment_row](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    write_bytes(d / "prompts.json", R"([{"points": [[20, 16]], "labels": [1], "lables": [1]}])");
    return segment_row(d, d / "img.png", d / "prompts.json", {"prompts.json", "lables"});
  });
  add("SegmentPromptsNaNCoordinate", "snow_segment", [segment_row](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    write_bytes(d / "prompts.json", R"([{"points": [[1e999, 16]], "labels": [1]}])");
    return segment_row(d, d / "img.png", d / "prompts.json", {"prompts.json", "1e999"});
  });
  add("SegmentPromptsEmptyFile", "snow_segment", [segment_row](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    write_bytes(d / "prompts.json", "");
    return segment_row(d, d / "img.png", d / "prompts.json", {"prompts.json"});
  });
  add("SegmentOnnxFileIsNotOnnx", "snow_segment", [segment_row, good_prompts](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    write_bytes(d / "enc.onnx", "this is not a protobuf");
    write_bytes(d / "dec.onnx", "neither is this");
    return segment_row(d, d / "img.png", good_prompts(d), {"enc.onnx"},
                       {"--segmenter", "sam2", "--sam2-encoder", (d / "enc.onnx").string(),
                        "--sam2-decoder", (d / "dec.onnx").string()});
  });
  add("SegmentOnnxMissing", "snow_segment", [segment_row, good_prompts](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    return segment_row(d, d / "img.png", good_prompts(d), {"nothere.onnx"},
                       {"--segmenter", "sam2", "--sam2-encoder", (d / "nothere.onnx").string(),
                        "--sam2-decoder", (d / "nothere.onnx").string()});
  });
  add("SegmentOnnxWrongContract", "snow_segment", [segment_row, good_prompts](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    BadRun r = segment_row(d, d / "img.png", good_prompts(d), {"bad_dtype_decoder.onnx"},
                        {"--segmenter", "sam2", "--sam2-encoder", sam2_model("a_encoder").string(),
                         "--sam2-decoder", sam2_model("bad_dtype_decoder").string()});
    if (!fs::exists(sam2_model("bad_dtype_decoder"))) r.skip = "SAM2 stand-in models not built (no ONNX Runtime)";
    return r;
  });
  add("SegmentMasksJsonIsADirectory", "snow_segment", [segment_row, good_prompts](const fs::path& d) {
    write_png(d / "img.png", 40, 32);
    fs::create_directories(d / "masks" / "masks.json");
    BadRun r = segment_row(d, d / "img.png", good_prompts(d), {"masks.json", "is a directory"});
    r.must_not_exist = {d / "masks" / "mask_000.png"};  // the masks appear with masks.json or not at all
    return r;
  });

  // ---------------------------------------------------------------------------- snow_cluster
  const auto cluster_row = [](const fs::path& d, const fs::path& input, std::vector<std::string> expect) {
    BadRun r{{input.string(), "--output", (d / "labels.txt").string(), "--min-cluster-size", "5",
           "--min-samples", "5", "--probabilities", (d / "prob.txt").string()},
          std::move(expect)};
    r.must_not_exist = {d / "labels.txt", d / "prob.txt"};
    return r;
  };
  add("ClusterTruncatedScan", "snow_cluster", [cluster_row](const fs::path& d) {
    write_bytes(d / "scan.bin", scan_bin(4).substr(0, 1003));
    return cluster_row(d, d / "scan.bin", {"scan.bin", "multiple of 16"});
  });
  add("ClusterAbsurdPlyCount", "snow_cluster", [cluster_row](const fs::path& d) {
    write_bytes(d / "huge.ply", "ply\nformat ascii 1.0\nelement vertex 4000000000\nproperty float x\n"
                                "property float y\nproperty float z\nend_header\n1 2 3\n");
    return cluster_row(d, d / "huge.ply", {"huge.ply"});
  });
  add("ClusterInputIsADirectory", "snow_cluster", [cluster_row](const fs::path& d) {
    fs::create_directories(d / "scan.bin");
    return cluster_row(d, d / "scan.bin", {"scan.bin", "is a directory"});
  });
  add("ClusterInputMissing", "snow_cluster", [cluster_row](const fs::path& d) {
    return cluster_row(d, d / "scan.bin", {"scan.bin", "not found"});
  });
  add("ClusterProbabilitiesIsADirectory", "snow_cluster", [cluster_row](const fs::path& d) {
    write_bytes(d / "scan.bin", scan_bin(4));
    fs::create_directories(d / "prob.txt");
    BadRun r = cluster_row(d, d / "scan.bin", {"prob.txt", "is a directory"});
    r.must_not_exist = {d / "labels.txt"};  // labels and probabilities appear together or not at all
    return r;
  });

  // ------------------------------------------------------------------------------- snow_eval
  const auto eval_row = [](const fs::path& d, const std::string& gt, const std::string& est,
                           std::vector<std::string> expect, std::vector<std::string> extra = {}) {
    write_bytes(d / "gt.txt", gt);
    write_bytes(d / "est.txt", est);
    BadRun r{{"odometry", "--gt", (d / "gt.txt").string(), "--est", (d / "est.txt").string(), "--json",
           (d / "metrics.json").string()},
          std::move(expect)};
    r.args.insert(r.args.end(), extra.begin(), extra.end());
    r.must_not_exist = {d / "metrics.json"};
    return r;
  };
  add("EvalPosesNonNumeric", "snow_eval", [eval_row](const fs::path& d) {
    return eval_row(d, kitti_poses(3), "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 O 0 0 1 0\n", {"est.txt:2", "'O'"});
  });
  add("EvalPosesNaN", "snow_eval", [eval_row](const fs::path& d) {
    return eval_row(d, kitti_poses(3), "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 nan 0 1 0 0 0 0 1 0\n", {"est.txt:2", "non-finite"});
  });
  add("EvalPosesWrongColumnCount", "snow_eval", [eval_row](const fs::path& d) {
    return eval_row(d, kitti_poses(3), "1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 0 0 1 0 0 0 0\n", {"est.txt:2"});
  });
  add("EvalTumNonMonotonic", "snow_eval", [eval_row](const fs::path& d) {
    return eval_row(d, kitti_poses(3), "0.0 0 0 0 0 0 0 1\n0.2 1 0 0 0 0 0 1\n0.1 2 0 0 0 0 0 1\n",
                    {"est.txt:3", "not strictly increasing"});
  });
  add("EvalTumNotUnitQuaternion", "snow_eval", [eval_row](const fs::path& d) {
    return eval_row(d, kitti_poses(3), "0.0 0 0 0 0 0 0 1\n0.1 1 0 0 0 0 0 3\n", {"est.txt:2", "quaternion"});
  });
  add("EvalEmptyEstimate", "snow_eval", [eval_row](const fs::path& d) {
    return eval_row(d, kitti_poses(3), "", {"est.txt", "no poses"});
  });
  add("EvalEstimateLongerThanGroundTruth", "snow_eval", [eval_row](const fs::path& d) {
    return eval_row(d, kitti_poses(2), kitti_poses(4), {"est.txt", "4 poses", "gt.txt"});
  });
  add("EvalCalibMissingTr", "snow_eval", [eval_row](const fs::path& d) {
    write_bytes(d / "calib.txt", std::string("P0: ") + kP + "\n");
    return eval_row(d, kitti_poses(3), kitti_poses(3), {"calib.txt", "Tr"},
                    {"--gt-frame", "camera", "--calib", (d / "calib.txt").string()});
  });
  add("EvalCalibNonNumeric", "snow_eval", [eval_row](const fs::path& d) {
    write_bytes(d / "calib.txt", std::string("P0: ") + kP + "\nTr: 0 -1 0 0 0 0 -1 0 1 0 0 zero\n");
    return eval_row(d, kitti_poses(3), kitti_poses(3), {"calib.txt:2", "zero"},
                    {"--gt-frame", "camera", "--calib", (d / "calib.txt").string()});
  });
  add("EvalGroundTruthIsADirectory", "snow_eval", [](const fs::path& d) {
    fs::create_directories(d / "gt.txt");
    write_bytes(d / "est.txt", kitti_poses(3));
    BadRun r{{"odometry", "--gt", (d / "gt.txt").string(), "--est", (d / "est.txt").string(), "--json",
           (d / "metrics.json").string()},
          {"gt.txt", "is a directory"}};
    r.must_not_exist = {d / "metrics.json"};
    return r;
  });
  add("EvalPosesUnreadable", "snow_eval", [eval_row](const fs::path& d) {
    BadRun r = eval_row(d, kitti_poses(3), kitti_poses(3), {"est.txt", "cannot open"});
    make_unreadable(d / "est.txt", r);
    return r;
  });

  // `snow_eval segmentation` reads no dataset (it renders the synthetic scene), only a config,
  // the ONNX models and the overlay folder.
  const auto seg_eval_row = [](const fs::path& d, std::vector<std::string> expect, std::vector<std::string> extra) {
    BadRun r{{"segmentation", "--frames", "0", "--json", (d / "seg.json").string()}, std::move(expect)};
    r.args.insert(r.args.end(), extra.begin(), extra.end());
    r.must_not_exist = {d / "seg.json"};
    return r;
  };
  add("EvalSegmentationConfigUnknownKey", "snow_eval", [seg_eval_row](const fs::path& d) {
    write_bytes(d / "cfg.json", R"({"segmentation": {"promts": {}}})");
    return seg_eval_row(d, {"cfg.json", "promts"}, {"--config", (d / "cfg.json").string()});
  });
  add("EvalSegmentationOnnxFileIsNotOnnx", "snow_eval", [seg_eval_row](const fs::path& d) {
    write_bytes(d / "enc.onnx", "this is not a protobuf");
    write_bytes(d / "dec.onnx", "neither is this");
    return seg_eval_row(d, {"enc.onnx"}, {"--segmenter", "sam2", "--sam2-encoder", (d / "enc.onnx").string(),
                                          "--sam2-decoder", (d / "dec.onnx").string()});
  });
  add("EvalSegmentationOverlayIsAFile", "snow_eval", [seg_eval_row](const fs::path& d) {
    write_bytes(d / "pictures", "a file");
    return seg_eval_row(d, {"pictures", "not a folder"}, {"--overlay", (d / "pictures").string()});
  });
  add("EvalSegmentationJsonIsADirectory", "snow_eval", [seg_eval_row](const fs::path& d) {
    // The overlays are computed and staged first; the failing JSON must take them away again.
    fs::create_directories(d / "seg.json");
    BadRun r = seg_eval_row(d, {"seg.json", "is a directory"}, {"--overlay", (d / "pictures").string()});
    r.must_not_exist = {d / "pictures"};
    return r;
  });
  add("EvalSegmentationFrameOutOfRange", "snow_eval", [seg_eval_row](const fs::path& d) {
    BadRun r = seg_eval_row(d, {"--frames", "99999"}, {"--frames", "99999"});
    r.expect_exit = 2;
    return r;
  });

  // `snow_eval boxes` reads the run's labels/ folder first, then the info file's boxes.
  const auto boxes_row = [](const fs::path& d, std::vector<std::string> expect) {
    fs::create_directories(d / "run" / "labels");
    BadRun r{{"boxes", "--info", (d / "info.json").string(), "--run", (d / "run").string(), "--json",
              (d / "boxes.json").string()},
             std::move(expect)};
    r.must_not_exist = {d / "boxes.json"};
    return r;
  };
  add("EvalBoxesInfoMissing", "snow_eval", [boxes_row](const fs::path& d) {
    return boxes_row(d, {"info.json"});
  });
  add("EvalBoxesMalformedBox", "snow_eval", [boxes_row](const fs::path& d) {
    write_bytes(d / "info.json", R"({"data_list": [{"instances": [)"
                                 R"({"bbox_3d": [1, 2, 0, 4, 2, 1.5, 0], "bbox_label_3d": 0},)"
                                 R"({"bbox_3d": [1, 2, 0, 4, "wide", 1.5, 0], "bbox_label_3d": 0}]}]})");
    return boxes_row(d, {"info.json", "data_list[0].instances[1].bbox_3d[4]", "expected a number"});
  });
  add("EvalBoxesBoxTooShort", "snow_eval", [boxes_row](const fs::path& d) {
    write_bytes(d / "info.json", R"({"data_list": [{"instances": [{"bbox_3d": [1, 2, 0], "bbox_label_3d": 0}]}]})");
    return boxes_row(d, {"info.json", "data_list[0].instances[0].bbox_3d", "7 numbers"});
  });
  add("EvalBoxesRunWithoutLabels", "snow_eval", [](const fs::path& d) {
    fs::create_directories(d / "run");
    write_bytes(d / "info.json", R"({"data_list": [{"instances": []}]})");
    BadRun r{{"boxes", "--info", (d / "info.json").string(), "--run", (d / "run").string(), "--json",
              (d / "boxes.json").string()},
             {"labels", "no such folder"}};
    r.must_not_exist = {d / "boxes.json"};
    return r;
  });

  // ----------------------------------------------------------------------------- snow_prompt
  const auto prompt_row = [](const fs::path& d, const fs::path& graph, std::vector<std::string> expect,
                             std::vector<std::string> extra = {}) {
    BadRun r{{"--graph", graph.string(), "--question", "Which object is moving?", "--output",
           (d / "prompt.txt").string(), "--save-images", (d / "images").string()},
          std::move(expect)};
    r.args.insert(r.args.end(), extra.begin(), extra.end());
    r.must_not_exist = {d / "prompt.txt", d / "images" / "image_1.jpg"};
    return r;
  };
  add("PromptGraphNewerSchema", "snow_prompt", [prompt_row](const fs::path& d) {
    std::string text = read_text(golden_graph());
    const auto at = text.find("libsnow.4dsg/1");
    text.replace(at, 14, "libsnow.4dsg/2");
    write_bytes(d / "g.json", text);
    return prompt_row(d, d / "g.json", {"g.json", "libsnow.4dsg/2"});
  });
  add("PromptGraphTruncated", "snow_prompt", [prompt_row](const fs::path& d) {
    const std::string text = read_text(golden_graph());
    write_bytes(d / "g.json", text.substr(0, text.size() / 3));
    return prompt_row(d, d / "g.json", {"g.json", "invalid JSON"});
  });
  add("PromptGraphEmptyFile", "snow_prompt", [prompt_row](const fs::path& d) {
    write_bytes(d / "g.json", "");
    return prompt_row(d, d / "g.json", {"g.json"});
  });
  add("PromptGraphWrongType", "snow_prompt", [prompt_row](const fs::path& d) {
    std::string text = read_text(golden_graph());
    const auto at = text.find("\"objects\"");
    text.insert(at, "\"frames\": 7, ");
    write_bytes(d / "g.json", text);
    return prompt_row(d, d / "g.json", {"g.json", "$."});
  });
  add("PromptGraphIsADirectory", "snow_prompt", [prompt_row](const fs::path& d) {
    fs::create_directories(d / "g.json");
    return prompt_row(d, d / "g.json", {"g.json", "is a directory"});
  });
  add("PromptCameraImageMissing", "snow_prompt", [prompt_row](const fs::path& d) {
    return prompt_row(d, golden_graph(), {"nothere.png"},
                      {"--images", "keyframe", "--camera-image", "cam_front=" + (d / "nothere.png").string()});
  });
  add("PromptCameraImageNotAnImage", "snow_prompt", [prompt_row](const fs::path& d) {
    write_bytes(d / "cam.png", std::string(100, '\x7f'));
    return prompt_row(d, golden_graph(), {"cam.png", "cannot decode"},
                      {"--images", "keyframe", "--camera-image", "cam_front=" + (d / "cam.png").string()});
  });
  add("PromptCameraImageUnknownCamera", "snow_prompt", [prompt_row](const fs::path& d) {
    write_png(d / "cam.png", 40, 32);
    return prompt_row(d, golden_graph(), {"cam_rear", "cam_front"},
                      {"--images", "keyframe", "--camera-image", "cam_rear=" + (d / "cam.png").string()});
  });
  add("PromptOutputIsADirectory", "snow_prompt", [prompt_row](const fs::path& d) {
    write_png(d / "cam.png", 40, 32);
    fs::create_directories(d / "prompt.txt");
    BadRun r = prompt_row(d, golden_graph(), {"prompt.txt", "is a directory"},
                          {"--images", "keyframe", "--camera-image", "cam_front=" + (d / "cam.png").string()});
    r.must_not_exist = {d / "images"};  // the saved images appear with the prompt or not at all
    return r;
  });

  // -------------------------------------------------------------------------------- snow_ask
  // Nothing listens on port 9 of the loopback; a valid body would fail with exit 4 instead.
  const auto ask_row = [](const fs::path& request, std::vector<std::string> expect) {
    return BadRun{{"--endpoint", "http://127.0.0.1:9/v1", "--model", "m", "--retries", "0", "--request",
                request.string()},
               std::move(expect)};
  };
  add("AskRequestNotJson", "snow_ask", [ask_row](const fs::path& d) {
    write_bytes(d / "req.json", kRequest.substr(0, 30));
    return ask_row(d / "req.json", {"req.json", "not valid JSON"});
  });
  add("AskRequestEmptyFile", "snow_ask", [ask_row](const fs::path& d) {
    write_bytes(d / "req.json", "");
    return ask_row(d / "req.json", {"req.json"});
  });
  add("AskRequestWithoutMessages", "snow_ask", [ask_row](const fs::path& d) {
    write_bytes(d / "req.json", R"({"model": "m", "messages": 3})");
    return ask_row(d / "req.json", {"req.json", "$.messages"});
  });
  add("AskRequestMessageWithoutRole", "snow_ask", [ask_row](const fs::path& d) {
    write_bytes(d / "req.json", R"({"messages": [{"content": "hi"}]})");
    return ask_row(d / "req.json", {"req.json", "$.messages[0]"});
  });
  add("AskRequestIsADirectory", "snow_ask", [ask_row](const fs::path& d) {
    fs::create_directories(d / "req.json");
    return ask_row(d / "req.json", {"req.json", "is a directory"});
  });
  add("AskEmptyStdin", "snow_ask", [](const fs::path&) {
    return BadRun{{"--endpoint", "http://127.0.0.1:9/v1", "--model", "m"}, {"stdin", "no request body"}};
  });
  add("AskStdinNotJson", "snow_ask", [](const fs::path&) {
    BadRun r{{"--endpoint", "http://127.0.0.1:9/v1", "--model", "m"}, {"stdin", "not valid JSON"}};
    r.stdin_data = "{\"messages\": [";
    return r;
  });

  // ------------------------------------------------------------------------------ snow_synth
  add("SynthOutputIsAFile", "snow_synth", [](const fs::path& d) {
    write_bytes(d / "seq", "a file");
    return BadRun{{"--output", (d / "seq").string(), "--frames", "2"}, {"seq", "not a folder"}};
  });
  add("SynthOutputIsAForeignFolder", "snow_synth", [](const fs::path& d) {
    write_bytes(d / "seq" / "thesis.tex", "precious");
    BadRun r{{"--output", (d / "seq").string(), "--frames", "2"}, {"seq", "refusing to overwrite"}};
    r.must_not_exist = {d / "seq" / "sequence.json"};
    return r;
  });
  add("SynthAbsurdFrameCount", "snow_synth", [](const fs::path& d) {
    BadRun r{{"--output", (d / "seq").string(), "--frames", "100000000000"}, {"--frames"}};
    r.expect_exit = 2;
    r.must_not_exist = {d / "seq" / "sequence.json"};
    return r;
  });
  return rows;
}

const std::vector<Row>& rows() {
  static const std::vector<Row> r = catalogue();
  return r;
}

class BadInputCatalogue : public ::testing::TestWithParam<std::size_t> {};

TEST_P(BadInputCatalogue, FailsCleanlyWithANamedError) {
  const Row& row = rows()[GetParam()];
  test::TempDir tmp;
  const BadRun run = row.make(tmp.path());
  if (!run.skip.empty()) GTEST_SKIP() << run.skip;

  test::RunLimits limits;
  limits.timeout_s = test::sanitized_build() ? 120 : 30;
  limits.address_space_mib = 4096;  // terabyte allocations fail (not applied under ASan)
  limits.drop_root = run.drop_root;
  if (run.drop_root) {
    // Without root's rights the tool must still start (as nobody, its shared libraries, e.g. an
    // ONNX Runtime in a private folder, may not be readable).
    const test::CommandResult probe = test::run_tool(row.tool, {"--help"}, limits);
    if (probe.exit_code != 0) {
      GTEST_SKIP() << "running as root, and " << row.tool << " cannot start without root's rights: "
                   << probe.err.substr(0, probe.err.find('\n'));
    }
  }
  const test::CommandResult r = test::run_tool(row.tool, run.args, limits, run.stdin_data);
  std::string command = row.tool;
  for (const auto& a : run.args) command += " " + a;
  SCOPED_TRACE(command);

  EXPECT_FALSE(r.timed_out) << "no result within " << limits.timeout_s << " s";
  EXPECT_FALSE(r.signaled) << "killed by signal " << (r.exit_code - 128) << "\n" << r.err;
  EXPECT_EQ(r.exit_code, run.expect_exit) << r.err;
  for (const auto& s : run.expect_in_err) EXPECT_THAT(r.err, HasSubstr(s));
  // One error, not a dump: the message is short and comes once.
  EXPECT_LT(r.err.size(), 4096U) << r.err;
  EXPECT_EQ(r.err.find("internal error"), std::string::npos) << r.err;
  // Memory: bounded peak RSS (ASan's shadow and quarantine inflate it, hence the looser bound).
  const long max_rss_mib = test::sanitized_build() ? 2048 : 768;
  EXPECT_LT(r.max_rss_kib / 1024, max_rss_mib);
  for (const auto& p : run.must_not_exist) EXPECT_FALSE(fs::exists(p)) << "partial output left: " << p;
}

INSTANTIATE_TEST_SUITE_P(Rows, BadInputCatalogue, ::testing::Range<std::size_t>(0, rows().size()),
                         [](const ::testing::TestParamInfo<std::size_t>& p) {
                           return std::string(rows()[p.param].tool) + "_" + rows()[p.param].name;
                         });

// Documented non-errors, next to the errors so that the line between them is visible: NaN/Inf
// points are dropped and counted, an empty scan is an empty cloud (a frame the LiDAR saw nothing).
TEST(BadInputCatalogueAccepted, NonFiniteAndEmptyScansAreDroppedAndCounted) {
  test::TempDir tmp;
  const fs::path seq = kitti_odometry(tmp.path());
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const float inf = std::numeric_limits<float>::infinity();
  std::string frame1 = scan_bin(1);
  frame1 += floats({nan, 1, 2, 0.5F, 3, inf, 1, 0.5F, -inf, 0, 0, 0.1F});
  write_bytes(seq / "velodyne" / "000001.bin", frame1);
  write_bytes(seq / "velodyne" / "000002.bin", "");
  const auto info = test::run_tool("snow_info", {"--dataloader", "kitti", "--sequence", "00",
                                                 tmp.path().string(), "--all"});
  ASSERT_EQ(info.exit_code, 0) << info.err;
  EXPECT_THAT(info.out, HasSubstr("frame 1: stamp_s=0.100000 points=1500 dropped_nonfinite=3"));
  EXPECT_THAT(info.out, HasSubstr("frame 2: stamp_s=0.200000 points=0 dropped_nonfinite=0"));
  EXPECT_THAT(info.out, HasSubstr("total: points=3000 dropped_nonfinite=3"));

  const fs::path poses = tmp.path() / "poses.txt";
  const auto odo = test::run_tool("snow_odometry", {"--dataloader", "kitti", "--sequence", "00",
                                                    tmp.path().string(), "--output", poses.string()});
  ASSERT_EQ(odo.exit_code, 0) << odo.err;
  const std::string text = read_text(poses);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 3);
}

}  // namespace
}  // namespace snow
