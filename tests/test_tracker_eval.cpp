// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#include "snow/tracker_eval.hpp"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "snow/error.hpp"
#include "snow/tracker.hpp"

namespace snow {
namespace {

TrackedPoint pt(std::uint32_t id, double x, double y = 0) { return {id, {x, y, 0}}; }

TEST(EvaluateTracking, PerfectTrackerScoresOne) {
  std::vector<TrackingFrame> frames(10);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const double x = static_cast<double>(f);
    frames[f].gt = {pt(1, x), pt(2, x, 10)};
    frames[f].hyp = {pt(7, x + 0.1), pt(9, x, 10.2)};
  }
  const TrackingMetrics m = evaluate_tracking(frames);
  EXPECT_DOUBLE_EQ(m.idf1, 1.0);
  EXPECT_EQ(m.id_switches, 0U);
  EXPECT_EQ(m.fragmentations, 0U);
  EXPECT_DOUBLE_EQ(m.mota, 1.0);
  EXPECT_NEAR(m.motp_m, 0.15, 1e-12);
  EXPECT_EQ(m.gt_trajectories, 2U);
}

TEST(EvaluateTracking, CountsSwitchesFragmentsAndIdentityErrors) {
  // GT 1 tracked as hyp 7 for frames 0-4, then as hyp 8 for frames 5-9 (one switch);
  // GT 2 untracked in frames 3-4 (one fragmentation, two misses); one false positive.
  std::vector<TrackingFrame> frames(10);
  for (std::size_t f = 0; f < frames.size(); ++f) {
    const double x = static_cast<double>(f);
    frames[f].gt = {pt(1, x), pt(2, x, 10)};
    frames[f].hyp.push_back(pt(f < 5 ? 7 : 8, x));
    if (f != 3 && f != 4) frames[f].hyp.push_back(pt(9, x, 10));
  }
  frames[6].hyp.push_back(pt(11, 50));
  const TrackingMetrics m = evaluate_tracking(frames);
  EXPECT_EQ(m.id_switches, 1U);
  EXPECT_EQ(m.fragmentations, 1U);
  EXPECT_EQ(m.misses, 2U);
  EXPECT_EQ(m.false_positives, 1U);
  // IDTP = 5 (GT1-hyp7 or hyp8) + 8 (GT2-hyp9) = 13; 20 GT and 19 hypothesis detections.
  EXPECT_NEAR(m.idf1, 2.0 * 13 / 39, 1e-12);
  EXPECT_NEAR(m.mota, 1.0 - 4.0 / 20.0, 1e-12);
}

// A hand-made street: the ego drives +x at 8 m/s; cars overtake, oncoming traffic passes, cars
// are parked, pedestrians walk; one car is occluded for 1 s. Observations are the GT centroids
// with noise and random dropouts (the segmentation stage missing an object).
struct StreetObject {
  Eigen::Vector3d p0, v, size;
  std::vector<float> colour;
};

TEST(TrackerAssociation, HandMadeStreetWithNoiseAndDropouts) {
  std::vector<StreetObject> objects;
  std::mt19937 rng(3);
  std::normal_distribution<double> noise(0.0, 0.15);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const auto colour = [&] {
    std::vector<float> h(8, 0.F);
    h[static_cast<std::size_t>(unit(rng) * 8)] = 0.7F;
    h[static_cast<std::size_t>(unit(rng) * 8)] += 0.3F;
    return h;
  };
  for (int i = 0; i < 6; ++i) {  // parked cars on both sides
    objects.push_back({{10.0 + 9.0 * i, i % 2 ? 5.0 : -5.0, 0.8}, {0, 0, 0}, {4.4, 1.8, 1.5}, colour()});
  }
  objects.push_back({{-10, -1.8, 0.8}, {13, 0, 0}, {4.5, 1.9, 1.5}, colour()});   // overtaking
  objects.push_back({{90, 1.8, 0.8}, {-11, 0, 0}, {4.6, 1.9, 1.6}, colour()});    // oncoming
  objects.push_back({{60, 2.0, 1.2}, {-9, 0, 0}, {10, 2.5, 3.0}, colour()});      // oncoming truck
  for (int i = 0; i < 4; ++i) {  // pedestrians on the sidewalk, 1.2 m apart
    objects.push_back({{20.0 + 1.2 * i, 7.5, 0.9}, {i % 2 ? 1.3 : -1.3, 0, 0}, {0.6, 0.6, 1.75}, colour()});
  }
  const std::size_t occluded = 6;  // the overtaking car vanishes for frames 20..29
  Tracker tracker;
  std::vector<TrackingFrame> frames;
  std::vector<ObjectId> ids_of_occluded;
  for (std::size_t f = 0; f < 60; ++f) {
    const double t = 0.1 * static_cast<double>(f);
    Eigen::Isometry3d T_world_ego = Eigen::Isometry3d::Identity();
    T_world_ego.translation() = Eigen::Vector3d(8.0 * t, 0, 0);
    std::vector<StepToken> toks;
    std::vector<std::uint32_t> gt_of_tok;
    TrackingFrame frame;
    for (std::size_t k = 0; k < objects.size(); ++k) {
      const Eigen::Vector3d c = objects[k].p0 + objects[k].v * t;
      if ((c - T_world_ego.translation()).norm() > 60) continue;  // out of sensor range
      frame.gt.push_back({static_cast<std::uint32_t>(k + 1), c});
      if (k == occluded && f >= 20 && f < 30) continue;
      if (unit(rng) < 0.1) continue;  // dropout
      StepToken tok;
      tok.centroid_world_m = c + Eigen::Vector3d(noise(rng), noise(rng), 0.3 * noise(rng));
      const Eigen::Vector3d size = objects[k].size.cwiseProduct(Eigen::Vector3d(
          1.0 - 0.2 * unit(rng), 1.0 - 0.2 * unit(rng), 1.0 - 0.1 * unit(rng)));
      tok.shape.mean_m = tok.centroid_world_m;
      tok.shape.min_m = tok.centroid_world_m - 0.5 * size;
      tok.shape.max_m = tok.centroid_world_m + 0.5 * size;
      tok.num_points = 200;
      tok.colour_histogram = objects[k].colour;
      toks.push_back(tok);
      gt_of_tok.push_back(static_cast<std::uint32_t>(k));
    }
    const auto up = tracker.update(f, t, T_world_ego, toks);
    for (std::size_t i = 0; i < toks.size(); ++i) {
      frame.hyp.push_back({up.ids[i], toks[i].centroid_world_m});
      if (gt_of_tok[i] == occluded) ids_of_occluded.push_back(up.ids[i]);
    }
    frames.push_back(std::move(frame));
  }
  const TrackingMetrics m = evaluate_tracking(frames);
  std::cout << "hand-made street: " << m.brief_report() << "\n";
  // Recorded: IDF1 0.944, 3 switches (the four pedestrians 1.2 m apart walk through each other).
  EXPECT_LE(m.id_switches, 3U);
  EXPECT_GE(m.idf1, 0.9);  // 10 % dropouts alone cap it at 2 · 0.9 / 1.9 = 0.947
  // The occluded car keeps its id across the 1 s gap (re-identified within the 2 s horizon).
  ASSERT_FALSE(ids_of_occluded.empty());
  for (ObjectId id : ids_of_occluded) EXPECT_EQ(id, ids_of_occluded.front());
}

// Per-point label evaluation. Points lie on a line (x = index); labels are built per frame.
LabelTrackingFrame label_frame(std::size_t n) {
  LabelTrackingFrame f;
  f.gt.assign(n, 40U);  // road, instance 0
  f.est.assign(n, 0U);
  for (std::size_t i = 0; i < n; ++i) f.xyz.emplace_back(static_cast<float>(i), 0.0F, 0.0F);
  return f;
}

void label_range(std::vector<std::uint32_t>& labels, std::size_t begin, std::size_t end, std::uint32_t instance,
                 std::uint32_t cls = 10) {
  for (std::size_t i = begin; i < end; ++i) labels[i] = (instance << 16U) | cls;
}

TEST(EvaluateTrackingLabels, PerfectLabelsScoreOne) {
  std::vector<LabelTrackingFrame> frames;
  for (int k = 0; k < 5; ++k) {
    LabelTrackingFrame f = label_frame(300);
    label_range(f.gt, 0, 100, 1);
    label_range(f.gt, 150, 250, 2);
    label_range(f.est, 0, 100, 7);
    label_range(f.est, 150, 250, 9);
    frames.push_back(std::move(f));
  }
  const LabelTrackingMetrics r = evaluate_tracking_labels(frames);
  EXPECT_DOUBLE_EQ(r.mot.idf1, 1.0);
  EXPECT_DOUBLE_EQ(r.mot.mota, 1.0);
  EXPECT_DOUBLE_EQ(r.mean_iou, 1.0);
  EXPECT_DOUBLE_EQ(r.mot.motp_m, 0.0);
  EXPECT_EQ(r.mot.gt_trajectories, 2U);
  EXPECT_EQ(r.mot.hyp_trajectories, 2U);
  EXPECT_EQ(r.ignored_hypotheses, 0U);
}

TEST(EvaluateTrackingLabels, FragmentsStuffAndSwitches) {
  std::vector<LabelTrackingFrame> frames;
  for (int k = 0; k < 4; ++k) {
    LabelTrackingFrame f = label_frame(400);
    label_range(f.gt, 0, 100, 1);
    // GT 1 is split: 60 points to one hypothesis (IoU 0.6: a match), 40 to another (IoU 0.4: a
    // false positive, it lies on a counted instance). The matched part changes id at frame 2.
    label_range(f.est, 0, 60, k < 2 ? 7U : 8U);
    label_range(f.est, 60, 100, 5);
    // A hypothesis on the road (stuff) is a don't-care.
    label_range(f.est, 200, 260, 11);
    // GT 3 has 20 points: below min_gt_points, so it and the hypothesis on it are not counted.
    label_range(f.gt, 300, 320, 3, 30);
    label_range(f.est, 300, 320, 12);
    frames.push_back(std::move(f));
  }
  LabelTrackingConfig config;
  config.min_gt_points = 50;
  const LabelTrackingMetrics r = evaluate_tracking_labels(frames, config);
  EXPECT_EQ(r.mot.gt_detections, 4U);
  EXPECT_EQ(r.mot.matches, 4U);
  EXPECT_EQ(r.mot.false_positives, 4U);  // the 40-point fragment, every frame
  EXPECT_EQ(r.mot.id_switches, 1U);
  EXPECT_EQ(r.ignored_hypotheses, 8U);   // road and small-instance hypotheses, 4 frames each
  EXPECT_NEAR(r.mean_iou, 0.6, 1e-12);
  // Centroids: GT 1 at x = 49.5, its 60-point match at x = 29.5.
  EXPECT_NEAR(r.mot.motp_m, 20.0, 1e-9);
  // IDTP = 2 (GT 1 with hypothesis 7 or 8); 4 GT and 8 hypothesis detections.
  EXPECT_NEAR(r.mot.idf1, 2.0 * 2 / 12, 1e-12);
  EXPECT_NEAR(r.mot.mota, 1.0 - (0.0 + 4 + 1) / 4, 1e-12);

  // Counting the small instance too turns its hypothesis into a match in every frame.
  config.min_gt_points = 10;
  const LabelTrackingMetrics all = evaluate_tracking_labels(frames, config);
  EXPECT_EQ(all.mot.gt_detections, 8U);
  EXPECT_EQ(all.mot.matches, 8U);
  EXPECT_EQ(all.ignored_hypotheses, 4U);
}

TEST(EvaluateTrackingLabels, OnlyEvaluatedPointsCount) {
  LabelTrackingFrame f = label_frame(200);
  label_range(f.gt, 0, 100, 1);
  label_range(f.est, 0, 40, 7);  // IoU 0.4 over all points
  f.evaluated.assign(200, false);
  for (std::size_t i = 0; i < 50; ++i) f.evaluated[i] = true;  // 40 of the 50 evaluated: IoU 0.8
  const std::vector<LabelTrackingFrame> frames{f};
  LabelTrackingConfig config;
  config.min_gt_points = 10;
  const LabelTrackingMetrics r = evaluate_tracking_labels(frames, config);
  EXPECT_EQ(r.mot.matches, 1U);
  EXPECT_NEAR(r.mean_iou, 0.8, 1e-12);
  f.evaluated.clear();
  const std::vector<LabelTrackingFrame> unmasked{f};
  EXPECT_EQ(evaluate_tracking_labels(unmasked, config).mot.matches, 0U);
}

TEST(EvaluateTrackingLabels, RejectsMismatchedFramesAndBadThreshold) {
  LabelTrackingFrame f = label_frame(10);
  f.est.pop_back();
  const std::vector<LabelTrackingFrame> frames{f};
  EXPECT_THROW((void)evaluate_tracking_labels(frames), Error);
  LabelTrackingConfig config;
  config.min_iou = 0.3;
  const std::vector<LabelTrackingFrame> ok{label_frame(10)};
  EXPECT_THROW((void)evaluate_tracking_labels(ok, config), ConfigError);
}

}  // namespace
}  // namespace snow
