// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// The own max-flow against hand-made graphs and brute-force minimum cuts, the contracted GrabCut
// graph against the uncontracted one, and the own GrabCut against cv::grabCut.
#include <cmath>
#include <cstdint>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "detail/grabcut.hpp"
#include "detail/max_flow.hpp"

namespace snow {
namespace {

using detail::MaxFlowGraph;

TEST(MaxFlow, ClassicNetworkHasFlow23AndItsMinimumCut) {
  // Cormen et al., Fig. 26.6: s → v1 16, s → v2 13, v1 → v3 12, v2 → v1 4, v2 → v4 14, v3 → v2 9,
  // v3 → t 20, v4 → v3 7, v4 → t 4. Maximum flow 23; minimum cut {s, v1, v2, v4} | {v3, t}.
  MaxFlowGraph g(4);  // v1..v4 = 0..3
  g.add_terminal(0, 16, 0);
  g.add_terminal(1, 13, 0);
  g.add_edge(0, 2, 12, 0);
  g.add_edge(1, 0, 4, 0);
  g.add_edge(1, 3, 14, 0);
  g.add_edge(2, 1, 9, 0);
  g.add_terminal(2, 0, 20);
  g.add_edge(3, 2, 7, 0);
  g.add_terminal(3, 0, 4);
  EXPECT_DOUBLE_EQ(g.max_flow(), 23.0);
  EXPECT_TRUE(g.in_source_segment(0));
  EXPECT_TRUE(g.in_source_segment(1));
  EXPECT_FALSE(g.in_source_segment(2));
  EXPECT_TRUE(g.in_source_segment(3));
}

TEST(MaxFlow, TiesAndIsolatedNodesGoToTheSourceSide) {
  // s → a 5, a → b 5, b → t 5: every cut of one arc is minimal; the reported one keeps a and b
  // with the source (only arcs into the sink are cut). c has no arcs at all.
  MaxFlowGraph g(3);
  g.add_terminal(0, 5, 0);
  g.add_edge(0, 1, 5, 5);
  g.add_terminal(1, 0, 5);
  EXPECT_DOUBLE_EQ(g.max_flow(), 5.0);
  EXPECT_TRUE(g.in_source_segment(0));
  EXPECT_TRUE(g.in_source_segment(1));
  EXPECT_TRUE(g.in_source_segment(2));
}

TEST(MaxFlow, TerminalCapacitiesAccumulate) {
  // Source 3 + 1, sink 1 + 5 on one node: the flow is min(4, 6) = 4 and the node stays on the
  // sink side (2 units of sink capacity are left).
  MaxFlowGraph g(1);
  g.add_terminal(0, 3, 1);
  g.add_terminal(0, 1, 5);
  EXPECT_DOUBLE_EQ(g.max_flow(), 4.0);
  EXPECT_FALSE(g.in_source_segment(0));
}

struct RandomGraph {
  int n = 0;
  std::vector<double> source, sink;
  struct Arc {
    int i, j;
    double cap, rev;
  };
  std::vector<Arc> arcs;

  [[nodiscard]] double cut(unsigned source_set) const {
    const auto in = [&](int v) { return ((source_set >> static_cast<unsigned>(v)) & 1U) != 0; };
    double c = 0;
    for (int v = 0; v < n; ++v) c += in(v) ? sink[static_cast<std::size_t>(v)] : source[static_cast<std::size_t>(v)];
    for (const Arc& a : arcs) {
      if (in(a.i) && !in(a.j)) c += a.cap;
      if (in(a.j) && !in(a.i)) c += a.rev;
    }
    return c;
  }
};

RandomGraph random_graph(std::mt19937& rng, bool integral) {
  RandomGraph g;
  g.n = std::uniform_int_distribution<int>(1, 10)(rng);
  const auto cap = [&] {
    if (integral) return static_cast<double>(std::uniform_int_distribution<int>(0, 3)(rng));
    return std::uniform_real_distribution<double>(0.0, 10.0)(rng);
  };
  for (int v = 0; v < g.n; ++v) {
    g.source.push_back(rng() % 3 == 0 ? 0.0 : cap());
    g.sink.push_back(rng() % 3 == 0 ? 0.0 : cap());
  }
  const int m = std::uniform_int_distribution<int>(0, 3 * g.n)(rng);
  for (int k = 0; k < m && g.n > 1; ++k) {
    const int i = std::uniform_int_distribution<int>(0, g.n - 1)(rng);
    int j = std::uniform_int_distribution<int>(0, g.n - 2)(rng);
    if (j >= i) ++j;
    g.arcs.push_back({i, j, cap(), rng() % 2 == 0 ? 0.0 : cap()});
  }
  return g;
}

TEST(MaxFlow, EqualsBruteForceMinimumCutAndReportsTheLargestMinimalSourceSide) {
  std::mt19937 rng(7);
  int with_ties = 0;
  for (int trial = 0; trial < 400; ++trial) {
    // Small integer capacities make ties (several minimum cuts) common and exact.
    const RandomGraph r = random_graph(rng, trial % 2 == 0);
    SCOPED_TRACE(trial);
    MaxFlowGraph g(r.n);
    for (int v = 0; v < r.n; ++v) g.add_terminal(v, r.source[static_cast<std::size_t>(v)], r.sink[static_cast<std::size_t>(v)]);
    for (const auto& a : r.arcs) g.add_edge(a.i, a.j, a.cap, a.rev);
    const double flow = g.max_flow();
    double best = INFINITY;
    for (unsigned s = 0; s < (1U << static_cast<unsigned>(r.n)); ++s) best = std::min(best, r.cut(s));
    // Minimum cuts are closed under union: the largest source side is the union of all of them.
    unsigned largest = 0;
    unsigned smallest = ~0U;
    for (unsigned s = 0; s < (1U << static_cast<unsigned>(r.n)); ++s) {
      if (r.cut(s) <= best + 1e-9) {
        largest |= s;
        smallest &= s;
      }
    }
    with_ties += largest != smallest ? 1 : 0;
    unsigned reported = 0;
    for (int v = 0; v < r.n; ++v) {
      if (g.in_source_segment(v)) reported |= 1U << static_cast<unsigned>(v);
    }
    EXPECT_NEAR(flow, best, 1e-9 * (1 + best));
    EXPECT_NEAR(r.cut(reported), best, 1e-9 * (1 + best));
    EXPECT_EQ(reported, largest);
  }
  EXPECT_GT(with_ties, 50);  // the canonical choice was exercised
}

// Random colours in a few clusters and random GrabCut labels with every class present.
void random_problem(std::mt19937& rng, cv::Mat3b& image, cv::Mat1b& labels) {
  const int w = std::uniform_int_distribution<int>(4, 24)(rng);
  const int h = std::uniform_int_distribution<int>(4, 24)(rng);
  image.create(h, w);
  labels.create(h, w);
  std::uniform_int_distribution<int> noise(-20, 20);
  const cv::Point c(std::uniform_int_distribution<int>(0, w - 1)(rng), std::uniform_int_distribution<int>(0, h - 1)(rng));
  const double r = std::uniform_real_distribution<double>(2.0, 0.6 * std::max(w, h))(rng);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      const double d = std::hypot(x - c.x, y - c.y) - r;
      const bool inside = d < 0;
      const int base = inside ? 170 : 60;
      image(y, x) = cv::Vec3b(cv::saturate_cast<std::uint8_t>(base + noise(rng)),
                              cv::saturate_cast<std::uint8_t>(base / 2 + 40 + noise(rng)),
                              cv::saturate_cast<std::uint8_t>(255 - base + noise(rng)));
      std::uint8_t l = d < -4 ? cv::GC_FGD : d > 4 ? cv::GC_BGD : d < 0 ? cv::GC_PR_FGD : cv::GC_PR_BGD;
      if (rng() % 8 == 0) l = static_cast<std::uint8_t>(rng() % 4);  // scattered labels of any class
      labels(y, x) = l;
    }
  }
}

TEST(GrabCut, ContractedGraphGivesTheSameCutAndEnergyAsEveryPixelANode) {
  std::mt19937 rng(3);
  int compared = 0;
  for (int trial = 0; trial < 60; ++trial) {
    cv::Mat3b image;
    cv::Mat1b labels;
    random_problem(rng, image, labels);
    SCOPED_TRACE(trial);
    detail::GrabCutOptions full;
    full.contract_definite = false;
    full.iterations = 1 + trial % 3;
    detail::GrabCutOptions contracted = full;
    contracted.contract_definite = true;
    cv::Mat1b a = labels.clone();
    cv::Mat1b b = labels.clone();
    const detail::GrabCutResult ra = detail::grab_cut(image, a, full);
    const detail::GrabCutResult rb = detail::grab_cut(image, b, contracted);
    ASSERT_EQ(ra.ok, rb.ok);
    if (!ra.ok) continue;
    ++compared;
    EXPECT_EQ(ra.graph_nodes, image.rows * image.cols);
    EXPECT_EQ(rb.graph_nodes, cv::countNonZero((labels == cv::GC_PR_FGD) | (labels == cv::GC_PR_BGD)));
    EXPECT_NEAR(ra.energy, rb.energy, 1e-9 * ra.energy);
    EXPECT_EQ(cv::countNonZero(a != b), 0);
    // Definite labels never change.
    EXPECT_EQ(cv::countNonZero((labels == cv::GC_FGD) != (a == cv::GC_FGD)), 0);
    EXPECT_EQ(cv::countNonZero((labels == cv::GC_BGD) != (a == cv::GC_BGD)), 0);
  }
  EXPECT_GT(compared, 40);
}

TEST(GrabCut, TooFewSamplesForTheColourModelsIsNotOk) {
  cv::Mat3b image(6, 6, cv::Vec3b(10, 20, 30));
  cv::Mat1b labels(6, 6, static_cast<std::uint8_t>(cv::GC_PR_BGD));
  labels(0, 0) = cv::GC_FGD;  // 1 foreground sample < 5 components
  const cv::Mat1b before = labels.clone();
  EXPECT_FALSE(detail::grab_cut(image, labels).ok);
  EXPECT_EQ(cv::countNonZero(labels != before), 0);
}

double iou(const cv::Mat1b& a, const cv::Mat1b& b) {
  return static_cast<double>(cv::countNonZero(a & b)) / std::max(1, cv::countNonZero(a | b));
}

cv::Mat1b foreground(const cv::Mat1b& labels) {
  cv::Mat1b fg;
  fg = (labels == cv::GC_FGD) | (labels == cv::GC_PR_FGD);
  return fg;
}

// A textured two-colour object (a rounded box with a notch) on a textured two-colour background,
// as the segmenter sees it: definite core, a probable band of ±6 px around a support that is
// shifted 3 px from the true outline, definite background beyond.
void object_scene(cv::Mat3b& image, cv::Mat1b& truth, cv::Mat1b& labels) {
  const cv::Size size(64, 48);
  std::mt19937 rng(5);
  std::normal_distribution<double> noise(0.0, 8.0);
  truth = cv::Mat1b(size, std::uint8_t{0});
  cv::rectangle(truth, cv::Rect(16, 12, 32, 24), cv::Scalar(255), cv::FILLED);
  cv::circle(truth, cv::Point(32, 12), 8, cv::Scalar(255), cv::FILLED);
  cv::rectangle(truth, cv::Rect(28, 30, 8, 6), cv::Scalar(0), cv::FILLED);
  image.create(size);
  for (int y = 0; y < size.height; ++y) {
    for (int x = 0; x < size.width; ++x) {
      const bool stripe = ((x / 4) + (y / 6)) % 2 == 0;
      const cv::Vec3d base = truth(y, x) != 0 ? (stripe ? cv::Vec3d(40, 60, 200) : cv::Vec3d(30, 150, 220))
                                              : (stripe ? cv::Vec3d(120, 130, 90) : cv::Vec3d(90, 100, 140));
      for (int c = 0; c < 3; ++c) image(y, x)[c] = cv::saturate_cast<std::uint8_t>(base[c] + noise(rng));
    }
  }
  cv::Mat1b support;
  const cv::Mat1d shift = (cv::Mat1d(2, 3) << 1, 0, 3, 0, 1, -2);
  cv::warpAffine(truth, support, shift, size, cv::INTER_NEAREST);
  cv::Mat1b core;
  cv::Mat1b allowed;
  cv::erode(support, core, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(13, 13)));
  cv::dilate(support, allowed, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(13, 13)));
  labels = cv::Mat1b(size, static_cast<std::uint8_t>(cv::GC_BGD));
  labels.setTo(cv::GC_PR_BGD, allowed);
  labels.setTo(cv::GC_PR_FGD, support);
  labels.setTo(cv::GC_FGD, core);
}

TEST(GrabCut, MatchesOpenCvOnASyntheticObject) {
  cv::Mat3b image;
  cv::Mat1b truth;
  cv::Mat1b labels;
  object_scene(image, truth, labels);
  cv::RNG& rng = cv::theRNG();
  const std::uint64_t saved = rng.state;

  cv::Mat1b by_opencv = labels.clone();
  cv::Mat bgd_model;
  cv::Mat fgd_model;
  rng.state = 12345;
  cv::grabCut(image, by_opencv, cv::Rect(), bgd_model, fgd_model, 2, cv::GC_INIT_WITH_MASK);

  // With OpenCV's k-means on the same RNG state, the models and the minimum cut are OpenCV's.
  cv::Mat1b same_init = labels.clone();
  detail::GrabCutOptions options;
  options.iterations = 2;
  options.opencv_kmeans = true;
  rng.state = 12345;
  ASSERT_TRUE(detail::grab_cut(image, same_init, options).ok);
  rng.state = saved;
  EXPECT_GT(cv::countNonZero(by_opencv != labels), 0);
  EXPECT_EQ(cv::countNonZero(same_init != by_opencv), 0);

  // With the own deterministic clustering: both recover the object with IoU >= 0.95, so by the
  // triangle inequality of the Jaccard distance (1 − IoU) they agree with IoU >= 0.90.
  cv::Mat1b own = labels.clone();
  options.opencv_kmeans = false;
  ASSERT_TRUE(detail::grab_cut(image, own, options).ok);
  const double support_iou = iou(foreground(labels), truth);
  EXPECT_LT(support_iou, 0.85);  // the shifted support alone is clearly off
  EXPECT_GE(iou(foreground(by_opencv), truth), 0.95);
  EXPECT_GE(iou(foreground(own), truth), 0.95);
  EXPECT_GE(iou(foreground(own), foreground(by_opencv)), 0.90);
}

TEST(GrabCut, IsDeterministic) {
  cv::Mat3b image;
  cv::Mat1b truth;
  cv::Mat1b labels;
  object_scene(image, truth, labels);
  cv::Mat1b a = labels.clone();
  cv::Mat1b b = labels.clone();
  const detail::GrabCutResult ra = detail::grab_cut(image, a);
  cv::theRNG().state = 987;  // the own clustering does not use OpenCV's RNG
  const detail::GrabCutResult rb = detail::grab_cut(image, b);
  EXPECT_EQ(cv::countNonZero(a != b), 0);
  EXPECT_EQ(ra.energy, rb.energy);
}

}  // namespace
}  // namespace snow
