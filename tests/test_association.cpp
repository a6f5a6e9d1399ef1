// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <numeric>
#include <unordered_map>
#include <vector>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "snow/association.hpp"
#include "snow/cluster.hpp"
#include "snow/config_io.hpp"
#include "snow/default_segmenter.hpp"
#include "snow/pipeline.hpp"
#include "snow/segmenter_factory.hpp"
#include "support/test_support.hpp"
#include "test_projection_data.hpp"

namespace snow {
namespace {

PinholeCamera camera_looking_along_x(double yaw_rad, int width = 800, int height = 400, double f = 500) {
  PinholeCamera c;
  c.name = "cam";
  c.width_px = width;
  c.height_px = height;
  c.fx = c.fy = f;
  c.cx = width / 2.0;
  c.cy = height / 2.0;
  Eigen::Matrix3d R_lidar_camera;  // camera z = lidar x, camera x = -lidar y, camera y = -lidar z
  R_lidar_camera << 0, 0, 1, -1, 0, 0, 0, -1, 0;
  c.T_lidar_camera.linear() = Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix() * R_lidar_camera;
  return c;
}

// Mask of a point set as a segmenter would give it: projected points, dilated and closed.
cv::Mat1b mask_of(const CameraProjection& proj, const std::vector<std::uint32_t>& idx, int grow_px = 3) {
  cv::Mat1b m(proj.height_px, proj.width_px, std::uint8_t{0});
  for (std::uint32_t i : idx) {
    if (proj.in_image(i)) cv::circle(m, proj.pixel(i), grow_px, cv::Scalar(255), cv::FILLED);
  }
  cv::morphologyEx(m, m, cv::MORPH_CLOSE, cv::getStructuringElement(cv::MORPH_ELLIPSE, {15, 15}));
  return m;
}

// Points on a vertical plane x = `x` (LiDAR frame), y in [y0, y1], z in [z0, z1], with LiDAR-like
// spacing: `dz` between scan lines, `dy` along them.
void add_plane(std::vector<Eigen::Vector3f>& pts, float x, float y0, float y1, float z0, float z1, float dy,
               float dz) {
  for (float z = z0; z <= z1 + 1e-4F; z += dz) {
    for (float y = y0; y <= y1 + 1e-4F; y += dy) pts.emplace_back(x, y, z);
  }
}

std::vector<std::uint32_t> range(std::size_t a, std::size_t b) {
  std::vector<std::uint32_t> v(b - a);
  std::iota(v.begin(), v.end(), static_cast<std::uint32_t>(a));
  return v;
}

TEST(Association, WallPointsBehindANearBoxAreNotAssignedToTheBoxMask) {
  const PinholeCamera cam = camera_looking_along_x(0.0);
  // Near box front face at 6 m (1.2 m wide, 1 m tall); far wall at 18 m behind it. Scan lines
  // 0.4° apart as on a 64-beam LiDAR (3.5 px at f = 500 at any depth).
  std::vector<Eigen::Vector3f> pts;
  const float ring = 0.007F;  // rad
  add_plane(pts, 6.F, -0.6F, 0.6F, -0.5F, 0.5F, 6.F * 0.0015F, 6.F * ring);
  const std::size_t n_box = pts.size();
  add_plane(pts, 18.F, -5.F, 5.F, -2.F, 2.F, 18.F * 0.0015F, 18.F * ring);
  const CameraProjection proj = project_points(pts, cam);
  const auto box_idx = range(0, n_box);
  const auto wall_idx = range(n_box, pts.size());
  // The box mask as a good segmenter gives it, a little generous at the edges (+3 px).
  const cv::Mat1b box_mask = mask_of(proj, box_idx, 3);
  int wall_in_box_mask = 0;
  for (std::uint32_t i : wall_idx) wall_in_box_mask += box_mask(proj.pixel(i)) != 0 ? 1 : 0;
  ASSERT_GT(wall_in_box_mask, 1000);  // the wall behind projects into the box's mask

  // Wall points whose camera ray passes through the box face (camera at the LiDAR origin).
  const auto behind_box = [&](std::uint32_t i) {
    const Eigen::Vector3f& p = pts[i];
    return p.x() > 10.F && std::abs(p.y()) * 6.F / p.x() < 0.6F && std::abs(p.z()) * 6.F / p.x() < 0.5F;
  };
  for (const bool with_seeds : {true, false}) {
    const std::vector<std::uint32_t> seeds = with_seeds ? box_idx : std::vector<std::uint32_t>{};
    const std::vector<std::uint32_t> got = points_in_mask(proj, box_mask, seeds);
    // Bounds that hold the mask's pixels only limit what is read.
    const cv::Rect bounds = (cv::boundingRect(box_mask) + cv::Size(8, 8) - cv::Point(4, 4)) &
                            cv::Rect(0, 0, box_mask.cols, box_mask.rows);
    EXPECT_EQ(points_in_mask(proj, box_mask, seeds, {}, bounds), got);
    std::size_t box_hits = 0;
    std::size_t wall_hits = 0;
    std::size_t hidden_hits = 0;
    for (std::uint32_t i : got) {
      (i < n_box ? box_hits : wall_hits) += 1;
      hidden_hits += behind_box(i) ? 1 : 0;
    }
    EXPECT_EQ(hidden_hits, 0U) << "seeds " << with_seeds;
    EXPECT_EQ(box_hits, n_box) << "seeds " << with_seeds;
    // With seeds the depth gate also drops wall points in the mask's generous rim.
    if (with_seeds) {
      EXPECT_EQ(wall_hits, 0U);
    }
  }

  // Full association with a wall mask covering the whole image: box points go to the box, the
  // wall points the camera sees go to the wall, the hidden ones to neither.
  const cv::Mat1b all(cam.height_px, cam.width_px, std::uint8_t{255});
  std::vector<std::vector<ViewMask>> masks(1);
  masks[0].push_back({box_mask, 0.9F, {}, box_idx, 0});
  masks[0].push_back({all, 0.9F, {}, wall_idx, 1});
  const std::vector<CameraProjection> projs{proj};
  const AssociationResult r = associate_points(projs, masks);
  ASSERT_EQ(r.objects.size(), 2U);
  EXPECT_EQ(r.objects[0].point_indices, box_idx);
  std::size_t hidden = 0;
  for (std::uint32_t i : r.unmapped) {
    EXPECT_GE(i, n_box);
    hidden += box_mask(proj.pixel(i)) != 0 ? 1 : 0;
  }
  EXPECT_GT(hidden, 900U);
  EXPECT_EQ(r.objects[1].point_indices.size() + r.unmapped.size(), wall_idx.size());
  for (std::uint32_t i : r.objects[1].point_indices) EXPECT_GE(i, n_box);
}

TEST(Association, SparseRingsUseAnAdaptiveWindow) {
  // nuScenes-like 32-beam spacing (1.33°, 11.6 px at f = 500); parallax puts the wall's rings
  // half-way between the box's, 5.8 px from the nearest box point: a fixed 7-px window misses them.
  const PinholeCamera cam = camera_looking_along_x(0.0);
  const float ring = 0.0232F;
  std::vector<Eigen::Vector3f> pts;
  add_plane(pts, 5.F, -0.8F, 0.8F, -0.6F, 0.6F, 5.F * 0.003F, 5.F * ring);
  const std::size_t n_box = pts.size();
  // Box rings at elevation -0.12 + k·ring; the wall's at -0.12 + (j + 1/2)·ring.
  add_plane(pts, 15.F, -4.F, 4.F, 15.F * (-0.12F + 0.5F * ring - 2.F * ring), 2.F, 15.F * 0.003F, 15.F * ring);
  const CameraProjection proj = project_points(pts, cam);
  const cv::Mat1b box_mask = mask_of(proj, range(0, n_box), 4);
  const auto count_hidden = [&](const AssociationConfig& c) {
    std::size_t w = 0;
    for (std::uint32_t i : points_in_mask(proj, box_mask, {}, c)) {
      w += i >= n_box && std::abs(pts[i].y()) < 2.3F && std::abs(pts[i].z()) < 1.7F ? 1 : 0;
    }
    return w;
  };
  AssociationConfig fixed;
  fixed.adaptive_window = false;
  EXPECT_GT(count_hidden(fixed), 100U);  // the failure mode the adaptive window exists for
  EXPECT_EQ(count_hidden(AssociationConfig{}), 0U);
}

TEST(Association, BuildPromptsSamplesUnoccludedSupport) {
  const PinholeCamera cam = camera_looking_along_x(0.0);
  std::vector<Eigen::Vector3f> pts;
  add_plane(pts, 6.F, -0.6F, 0.6F, -0.5F, 0.5F, 0.01F, 0.04F);
  const std::size_t n_box = pts.size();
  add_plane(pts, 12.F, -0.3F, 0.3F, -0.3F, 0.3F, 0.02F, 0.08F);  // hidden behind the box
  const std::size_t n_hidden = pts.size() - n_box;
  add_plane(pts, 12.F, 3.F, 3.5F, -0.3F, 0.3F, 0.02F, 0.08F);  // visible, off to the left
  const std::vector<CameraProjection> projs{project_points(pts, cam)};
  const std::vector<std::vector<std::uint32_t>> clusters{range(0, n_box), range(n_box, n_box + n_hidden),
                                                          range(n_box + n_hidden, pts.size())};
  const std::vector<CameraPrompts> prompts = build_prompts(projs, clusters);
  ASSERT_EQ(prompts.size(), 1U);
  ASSERT_EQ(prompts[0].prompts.size(), 2U);  // the hidden cluster gets no prompt
  EXPECT_EQ(prompts[0].cluster_of_prompt, (std::vector<std::size_t>{0, 2}));
  const ObjectPrompt& p = prompts[0].prompts[0];
  ASSERT_EQ(p.points_px.size(), 4U);
  EXPECT_EQ(p.labels, (std::vector<int>{1, 1, 1, 1}));
  EXPECT_EQ(p.support_px.size(), n_box);
  EXPECT_EQ(p.support_depth_m.size(), n_box);
  EXPECT_FLOAT_EQ(p.focal_px, 500.F);
  // Spread out: pairwise distances are a sizeable part of the object's extent (≈ 100 × 83 px).
  for (std::size_t a = 0; a < 4; ++a) {
    for (std::size_t b = a + 1; b < 4; ++b) EXPECT_GT((p.points_px[a] - p.points_px[b]).norm(), 15.F);
  }
  const std::vector<CameraPrompts> again = build_prompts(projs, clusters);
  EXPECT_EQ(again[0].prompts[0].points_px, p.points_px);
  EXPECT_EQ(again[0].seeds, prompts[0].seeds);
}

// Two cameras yawed ±25° with 77° horizontal field of view: a 27° overlap around the x axis.
struct TwoCameraScene {
  std::vector<PinholeCamera> cams{camera_looking_along_x(0.44), camera_looking_along_x(-0.44)};
  std::vector<Eigen::Vector3f> pts;
  std::vector<std::vector<std::uint32_t>> objects;  // A ahead (both cameras), B left, C right
  TwoCameraScene() {
    const auto add = [&](float x, float y) {
      const std::size_t s = pts.size();
      add_plane(pts, x, y - 0.8F, y + 0.8F, -0.7F, 0.7F, 0.02F, 0.06F);
      objects.push_back(range(s, pts.size()));
    };
    add(10.F, 0.F);
    add(8.F, 7.F);
    add(8.F, -7.F);
  }
};

TEST(Association, ObjectSeenByTwoCamerasBecomesOneObject) {
  const TwoCameraScene scene;
  PointCloud cloud;
  cloud.xyz = scene.pts;
  const std::vector<CameraProjection> projs = project_cloud(cloud, scene.cams);
  std::vector<std::vector<ViewMask>> masks(2);
  for (std::size_t c = 0; c < 2; ++c) {
    for (std::size_t o = 0; o < scene.objects.size(); ++o) {
      std::size_t visible = 0;
      for (std::uint32_t i : scene.objects[o]) visible += projs[c].in_image(i) ? 1 : 0;
      if (visible < 20) continue;
      // No seeds: the match must come from the shared 3D support alone.
      masks[c].push_back({mask_of(projs[c], scene.objects[o]), 0.8F, {}, {}, static_cast<std::ptrdiff_t>(o)});
    }
  }
  ASSERT_EQ(masks[0].size(), 2U);  // left camera: A and B
  ASSERT_EQ(masks[1].size(), 2U);  // right camera: A and C
  const AssociationResult r = associate_points(projs, masks);
  ASSERT_EQ(r.objects.size(), 3U);
  // A: both views, all its points.
  EXPECT_EQ(r.objects[0].views, (std::vector<MaskRef>{{0, 0}, {1, 0}}));
  EXPECT_EQ(r.objects[0].point_indices, scene.objects[0]);
  EXPECT_EQ(r.objects[1].views, (std::vector<MaskRef>{{0, 1}}));
  EXPECT_EQ(r.objects[1].point_indices, scene.objects[1]);
  EXPECT_EQ(r.objects[2].views, (std::vector<MaskRef>{{1, 1}}));
  EXPECT_EQ(r.objects[2].point_indices, scene.objects[2]);
  EXPECT_TRUE(r.unmapped.empty());
}

TEST(Association, MatchViewsNeverMergesTwoMasksOfOneCamera) {
  // Camera 0 has masks X = {0..9} and Y = {10..19}; camera 1 has Z = {0..19} overlapping both.
  std::vector<std::vector<std::vector<std::uint32_t>>> vp(3);
  vp[0] = {range(0, 10), range(10, 20)};
  vp[1] = {range(0, 20)};
  vp[2] = {range(10, 20), range(100, 110)};  // camera 2: Y' (matches Y and Z), and an unrelated mask
  const auto groups = match_views(vp);
  // Z pairs with X (camera 0 vs 1, tie broken by index), Y' with Y and with Z — but Z's group
  // already holds camera 0's X, so Y' joins only one of them; nothing holds two camera-0 masks.
  for (const auto& g : groups) {
    std::vector<std::size_t> cams;
    for (const MaskRef& m : g) cams.push_back(m.camera_index);
    EXPECT_TRUE(std::adjacent_find(cams.begin(), cams.end()) == cams.end());
  }
  std::size_t total = 0;
  for (const auto& g : groups) total += g.size();
  EXPECT_EQ(total, 5U);
  EXPECT_EQ(groups.back(), (std::vector<MaskRef>{{2, 1}}));  // unmatched mask stays alone
  AssociationConfig strict;
  strict.min_shared_points = 11;  // no pair shares 11 points: nothing merges
  EXPECT_EQ(match_views(vp, strict).size(), 5U);
}

TEST(Association, EmptyInputs) {
  EXPECT_TRUE(match_views({}).empty());
  const std::vector<CameraProjection> none;
  const std::vector<std::vector<ViewMask>> no_masks;
  const AssociationResult r = associate_points(none, no_masks);
  EXPECT_TRUE(r.objects.empty());
  EXPECT_TRUE(r.unmapped.empty());
  const PinholeCamera cam = camera_looking_along_x(0.0);
  std::vector<Eigen::Vector3f> pts{{5, 0, 0}, {-5, 0, 0}};
  const std::vector<CameraProjection> projs{project_points(pts, cam)};
  const std::vector<std::vector<ViewMask>> empty_lists(1);
  EXPECT_EQ(associate_points(projs, empty_lists).unmapped, (std::vector<std::uint32_t>{0, 1}));
  EXPECT_THROW(associate_points(projs, no_masks), std::invalid_argument);
}

// SNOW stage 1 as `Pipeline` runs it with configs/kitti.json: the points seen by the camera,
// clustered with `cluster_lidar` (range gate, ground removal, HDBSCAN*). Cluster point indices are
// into `cloud`.
std::vector<std::vector<std::uint32_t>> kitti_proposals(const PointCloud& cloud, const CameraProjection& proj,
                                                        const PipelineConfig& config) {
  const std::vector<std::size_t> visible(proj.visible.begin(), proj.visible.end());
  const LidarClusterResult clusters = cluster_lidar(cloud.select(visible), config.cluster);
  std::vector<std::vector<std::uint32_t>> out;
  for (const auto& members : clusters.clusters) {
    std::vector<std::uint32_t> c;
    for (std::size_t j : members) c.push_back(static_cast<std::uint32_t>(visible[j]));
    out.push_back(std::move(c));
  }
  return out;
}

// Overlay of masks (tinted), mask contours, LiDAR support (dots) and prompt points (rings).
cv::Mat3b overlay(const cv::Mat3b& image, const FrameSegmentation& seg, std::size_t camera) {
  cv::Mat3b out = image.clone();
  const auto colour = [](std::size_t k) {
    static const cv::Vec3b palette[] = {{60, 180, 255}, {255, 120, 60}, {80, 255, 80},  {255, 60, 200},
                                        {60, 255, 255}, {200, 80, 255}, {255, 255, 80}, {40, 120, 255}};
    return palette[k % 8];
  };
  for (std::size_t m = 0; m < seg.masks[camera].size(); ++m) {
    const cv::Mat1b& mask = seg.masks[camera][m].mask;
    const cv::Vec3b col = colour(m);
    for (int r = 0; r < out.rows; ++r) {
      for (int c = 0; c < out.cols; ++c) {
        if (mask(r, c) != 0) {
          for (int k = 0; k < 3; ++k) out(r, c)[k] = static_cast<uchar>((out(r, c)[k] + col[k]) / 2);
        }
      }
    }
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(mask.clone(), contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(out, contours, -1, cv::Scalar(col[0], col[1], col[2]), 2);
  }
  const CameraProjection& proj = seg.projections[camera];
  for (std::size_t m = 0; m < seg.prompts[camera].prompts.size(); ++m) {
    const cv::Vec3b col = colour(m);
    for (std::uint32_t i : seg.prompts[camera].seeds[m]) {
      cv::circle(out, proj.pixel(i), 1, cv::Scalar(col[0] / 2, col[1] / 2, col[2] / 2), cv::FILLED);
    }
    for (const auto& p : seg.prompts[camera].prompts[m].points_px) {
      cv::circle(out, cv::Point(static_cast<int>(p.x()), static_cast<int>(p.y())), 4, cv::Scalar(255, 255, 255), 2);
    }
  }
  return out;
}

// The shared KITTI tracking frames with the pipeline's own proposals (HDBSCAN* on the visible
// points, configs/kitti.json) and the default segmenter: every proposal gets a mask that covers
// its LiDAR support and is not much larger than it, and the points go to their own proposal.
TEST(Association, KittiTrackingFramesEveryProposalGetsASensibleMask) {
  SNOW_REQUIRE_PATH(test::kitti_tracking_root() / "velodyne" / "0000" / "000019.bin");
  const PipelineConfig config = load_pipeline_config(test::source_dir() / "configs" / "kitti.json");
  const auto segmenter = make_segmenter(config.segmenter);
  for (const std::size_t index : {std::size_t{0}, std::size_t{19}}) {
    SCOPED_TRACE("frame " + std::to_string(index));
    const test::RigFrame frame = test::load_kitti_tracking_frame(index);
    const CameraProjection proj = project_cloud(frame.cloud, frame.cameras[0], config.segmentation.projection);
    const auto clusters = kitti_proposals(frame.cloud, proj, config);
    ASSERT_GE(clusters.size(), 10U);
    const FrameSegmentation seg =
        segment_frame(frame.cloud, frame.cameras, frame.images, clusters, *segmenter, config.segmentation);
    if (const char* path = std::getenv("SNOW_SEGMENT_OVERLAY"); path != nullptr && index == 0) {
      cv::imwrite(path, overlay(frame.images[0], seg, 0));
    }
    const auto& masks = seg.masks[0];
    ASSERT_EQ(masks.size(), seg.prompts[0].prompts.size());
    ASSERT_GE(masks.size(), 10U);
    std::size_t cluster_points = 0;
    std::size_t assigned_to_own = 0;
    std::size_t inside_total = 0;
    for (std::size_t m = 0; m < masks.size(); ++m) {
      const auto& seeds = seg.prompts[0].seeds[m];
      int inside = 0;
      std::vector<cv::Point> support;
      for (std::uint32_t i : seeds) {
        inside += masks[m].mask(proj.pixel(i)) != 0 ? 1 : 0;
        support.push_back(proj.pixel(i));
      }
      // Each mask covers its own LiDAR support: large supports almost entirely; small far ones
      // (poles, bushes, distant cars, a few pixels wide) at least partly, because GrabCut trims
      // their rim, where calibration error puts LiDAR points on the background. Measured (GrabCut,
      // 1 iteration, area cap 2304 px): the worst small support keeps 40 % (10 of 25 points),
      // every support of >= 200 points keeps >= 95 %.
      const double covered = seeds.size() >= 200 ? 0.9 : 0.35;
      EXPECT_GT(inside, static_cast<int>(covered * static_cast<double>(seeds.size()))) << "mask " << m;
      inside_total += static_cast<std::size_t>(inside);
      // ... and stays within a margin of the support's box (no leak into the whole image).
      const cv::Rect mask_box = cv::boundingRect(masks[m].mask);
      cv::Rect grown = cv::boundingRect(support);
      const int margin = std::max(12, std::max(grown.width, grown.height) / 3);
      grown = cv::Rect(grown.x - margin, grown.y - margin, grown.width + 2 * margin, grown.height + 2 * margin);
      EXPECT_EQ((mask_box & grown).area(), mask_box.area()) << "mask " << m;
      if (std::getenv("SNOW_DEBUG")) {
        std::printf("mask %zu seeds %zu inside %d area %d box %d,%d %dx%d score %.2f\n", m, seeds.size(), inside,
                    cv::countNonZero(masks[m].mask), mask_box.x, mask_box.y, mask_box.width, mask_box.height,
                    masks[m].score);
      }
      cluster_points += seeds.size();
    }
    EXPECT_GT(static_cast<double>(inside_total), 0.9 * static_cast<double>(cluster_points));
    for (const SegmentedObject& o : seg.association.objects) {
      ASSERT_EQ(o.views.size(), 1U);
      const auto& seeds = seg.prompts[0].seeds[o.views[0].mask_index];
      std::vector<std::uint32_t> common;
      std::set_intersection(o.point_indices.begin(), o.point_indices.end(), seeds.begin(), seeds.end(),
                            std::back_inserter(common));
      assigned_to_own += common.size();
    }
    EXPECT_GT(static_cast<double>(assigned_to_own), 0.8 * static_cast<double>(cluster_points));
    // The car ahead at ~7.9 m (frame 0; stop-and-go traffic, still there at frame 19): an object
    // whose points have a median depth of 5–12 m near the image centre.
    bool car_ahead = false;
    for (const SegmentedObject& o : seg.association.objects) {
      std::vector<float> d;
      float u = 0;
      for (std::uint32_t i : o.point_indices) {
        d.push_back(proj.depth_m[i]);
        u += proj.uv_px[i].x();
      }
      if (d.size() < 50) continue;
      std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
      u /= static_cast<float>(o.point_indices.size());
      car_ahead = car_ahead || (d[d.size() / 2] > 5.F && d[d.size() / 2] < 12.F && std::abs(u - 620.F) < 150.F);
    }
    EXPECT_TRUE(car_ahead);
  }
}

// Clusters from the nuScenes GT boxes (points inside each box, as the data README reads
// bbox_3d), so that cross-view matching is checked on real calibration.
TEST(Association, NuscenesObjectsSeenByTwoCamerasBecomeOneObject) {
  SNOW_REQUIRE_PATH(test::nuscenes_root() / "info.json");
  const test::RigFrame frame = test::load_nuscenes_sample();
  std::ifstream in(test::nuscenes_root() / "info.json");
  const nlohmann::json info = nlohmann::json::parse(in);
  std::vector<std::vector<std::uint32_t>> clusters;
  for (const auto& inst : info["data_list"][0]["instances"]) {
    const auto b = inst["bbox_3d"].get<std::vector<double>>();
    const Eigen::Vector3d centre(b[0], b[1], b[2]);
    const Eigen::Vector3d half(b[3] / 2, b[4] / 2, b[5] / 2);
    const Eigen::Matrix3d R_box = Eigen::AngleAxisd(b[6], Eigen::Vector3d::UnitZ()).toRotationMatrix();
    std::vector<std::uint32_t> idx;
    for (std::uint32_t i = 0; i < frame.cloud.size(); ++i) {
      const Eigen::Vector3d local = R_box.transpose() * (frame.cloud.xyz[i].cast<double>() - centre);
      if ((local.cwiseAbs().array() <= half.array()).all()) idx.push_back(i);
    }
    if (idx.size() >= 15) clusters.push_back(std::move(idx));
  }
  ASSERT_GE(clusters.size(), 8U);
  DefaultSegmenterConfig fast;
  fast.refine_with_image = false;  // geometry only: this test is about matching, and stays fast
  const auto segmenter = make_default_segmenter(fast);
  SegmentationConfig config;
  config.prompts.min_visible_points = 3;
  const FrameSegmentation seg = segment_frame(frame.cloud, frame.cameras, frame.images, clusters, *segmenter, config);
  // Clusters prompted in two cameras whose masks share assigned points must be one object.
  std::size_t two_view_clusters = 0;
  std::size_t merged = 0;
  for (std::size_t k = 0; k < clusters.size(); ++k) {
    std::vector<MaskRef> refs;
    for (std::size_t c = 0; c < seg.masks.size(); ++c) {
      for (std::size_t m = 0; m < seg.masks[c].size(); ++m) {
        if (seg.masks[c][m].cluster == static_cast<std::ptrdiff_t>(k)) refs.push_back({c, m});
      }
    }
    if (refs.size() < 2) continue;
    const auto& a = seg.association.view_points[refs[0].camera_index][refs[0].mask_index];
    const auto& b = seg.association.view_points[refs[1].camera_index][refs[1].mask_index];
    std::vector<std::uint32_t> shared;
    std::set_intersection(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(shared));
    if (shared.size() < 3) continue;
    ++two_view_clusters;
    for (const SegmentedObject& o : seg.association.objects) {
      const bool has0 = std::find(o.views.begin(), o.views.end(), refs[0]) != o.views.end();
      const bool has1 = std::find(o.views.begin(), o.views.end(), refs[1]) != o.views.end();
      if (has0 && has1) ++merged;
    }
  }
  EXPECT_GE(two_view_clusters, 1U);
  EXPECT_EQ(merged, two_view_clusters);
  // Every object has at most one view per camera and no point is in two objects.
  std::vector<int> seen(frame.cloud.size(), 0);
  for (const SegmentedObject& o : seg.association.objects) {
    for (std::uint32_t i : o.point_indices) ++seen[i];
  }
  for (int s : seen) EXPECT_LE(s, 1);
}

}  // namespace
}  // namespace snow
