// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// The own max-flow against hand-made graphs and brute-force minimum cuts, the contracted GrabCut
// graph against the uncontracted one, and the own GrabCut against cv::grabCut.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <deque>
#include <random>
#include <stdexcept>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "detail/grabcut.hpp"
#include "detail/max_flow.hpp"
#include "grabcut_test_scene.hpp"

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

TEST(MaxFlow, NegativeAndRepeatedTerminalCapacitiesEqualBruteForce) {
  // GrabCut's −log densities can be negative: only source − sink of a node matters, the common
  // part is a constant of every cut. Brute force over the cut function of the summed capacities.
  std::mt19937 rng(11);
  int negative_flows = 0;
  for (int trial = 0; trial < 300; ++trial) {
    SCOPED_TRACE(trial);
    RandomGraph r = random_graph(rng, true);
    MaxFlowGraph g(r.n);
    for (int v = 0; v < r.n; ++v) {
      const auto vi = static_cast<std::size_t>(v);
      const double s1 = std::uniform_int_distribution<int>(-4, 4)(rng);
      const double t1 = std::uniform_int_distribution<int>(-4, 4)(rng);
      g.add_terminal(v, s1, t1);
      g.add_terminal(v, r.source[vi], r.sink[vi]);  // accumulates with the first call
      r.source[vi] += s1;
      r.sink[vi] += t1;
    }
    for (const auto& a : r.arcs) g.add_edge(a.i, a.j, a.cap, a.rev);
    const double flow = g.max_flow();
    double best = INFINITY;
    for (unsigned s = 0; s < (1U << static_cast<unsigned>(r.n)); ++s) best = std::min(best, r.cut(s));
    unsigned largest = 0;
    for (unsigned s = 0; s < (1U << static_cast<unsigned>(r.n)); ++s) {
      if (r.cut(s) <= best + 1e-9) largest |= s;
    }
    unsigned reported = 0;
    for (int v = 0; v < r.n; ++v) {
      if (g.in_source_segment(v)) reported |= 1U << static_cast<unsigned>(v);
    }
    negative_flows += flow < 0 ? 1 : 0;
    EXPECT_DOUBLE_EQ(flow, best);
    EXPECT_EQ(reported, largest);
  }
  EXPECT_GT(negative_flows, 10);  // minimum cuts of negative value were exercised
}

// Edmonds–Karp on an adjacency matrix (node n = source, n + 1 = sink): the reference for graphs
// too large for brute force. Returns the flow; `sink_side` = nodes that reach the sink in the
// residual graph.
double reference_max_flow(const RandomGraph& r, std::vector<std::uint8_t>& sink_side) {
  const auto n = static_cast<std::size_t>(r.n);
  const std::size_t s = n;
  const std::size_t t = n + 1;
  std::vector<std::vector<double>> c(n + 2, std::vector<double>(n + 2, 0.0));
  for (std::size_t v = 0; v < n; ++v) {
    c[s][v] += r.source[v];
    c[v][t] += r.sink[v];
  }
  for (const auto& a : r.arcs) {
    c[static_cast<std::size_t>(a.i)][static_cast<std::size_t>(a.j)] += a.cap;
    c[static_cast<std::size_t>(a.j)][static_cast<std::size_t>(a.i)] += a.rev;
  }
  double flow = 0;
  for (;;) {
    std::vector<int> parent(n + 2, -1);
    parent[s] = static_cast<int>(s);
    std::deque<std::size_t> q{s};
    while (!q.empty() && parent[t] < 0) {
      const std::size_t u = q.front();
      q.pop_front();
      for (std::size_t v = 0; v < n + 2; ++v) {
        if (parent[v] < 0 && c[u][v] > 0) {
          parent[v] = static_cast<int>(u);
          q.push_back(v);
        }
      }
    }
    if (parent[t] < 0) break;
    double b = INFINITY;
    for (std::size_t v = t; v != s; v = static_cast<std::size_t>(parent[v])) b = std::min(b, c[static_cast<std::size_t>(parent[v])][v]);
    for (std::size_t v = t; v != s; v = static_cast<std::size_t>(parent[v])) {
      c[static_cast<std::size_t>(parent[v])][v] -= b;
      c[v][static_cast<std::size_t>(parent[v])] += b;
    }
    flow += b;
  }
  sink_side.assign(n + 2, 0);
  sink_side[t] = 1;
  std::vector<std::size_t> stack{t};
  while (!stack.empty()) {
    const std::size_t x = stack.back();
    stack.pop_back();
    for (std::size_t u = 0; u < n + 2; ++u) {
      if (sink_side[u] == 0 && c[u][x] > 0) {
        sink_side[u] = 1;
        stack.push_back(u);
      }
    }
  }
  return flow;
}

TEST(MaxFlow, GridGraphsEqualAReferenceMaxFlowAndItsCanonicalCut) {
  // 4- and 8-connected grids with small integer capacities (exact arithmetic, many ties and many
  // orphans to adopt, unlike the 10-node graphs above).
  std::mt19937 rng(13);
  std::uniform_int_distribution<int> cap(0, 4);
  for (int trial = 0; trial < 12; ++trial) {
    SCOPED_TRACE(trial);
    const int w = 6 + trial;
    const int h = 14 - trial / 2;
    RandomGraph r;
    r.n = w * h;
    for (int v = 0; v < r.n; ++v) {
      r.source.push_back(rng() % 2 == 0 ? 0.0 : cap(rng));
      r.sink.push_back(rng() % 2 == 0 ? 0.0 : cap(rng));
    }
    for (int y = 0; y < h; ++y) {
      for (int x = 0; x < w; ++x) {
        const int v = y * w + x;
        const auto arc = [&](int u) { r.arcs.push_back({v, u, double(cap(rng)), double(cap(rng))}); };
        if (x > 0) arc(v - 1);
        if (y > 0) arc(v - w);
        if (trial % 2 == 1 && y > 0 && x > 0) arc(v - w - 1);
        if (trial % 2 == 1 && y > 0 && x < w - 1) arc(v - w + 1);
      }
    }
    MaxFlowGraph g(r.n, r.arcs.size());
    for (const auto& a : r.arcs) g.add_edge(a.i, a.j, a.cap, a.rev);
    for (int v = 0; v < r.n; ++v) g.add_terminal(v, r.source[static_cast<std::size_t>(v)], r.sink[static_cast<std::size_t>(v)]);
    std::vector<std::uint8_t> sink_side;
    const double expected = reference_max_flow(r, sink_side);
    EXPECT_DOUBLE_EQ(g.max_flow(), expected);
    int differ = 0;
    for (int v = 0; v < r.n; ++v) differ += g.in_source_segment(v) == (sink_side[static_cast<std::size_t>(v)] == 0) ? 0 : 1;
    EXPECT_EQ(differ, 0);
  }
}

TEST(MaxFlow, CutsEqualUpToRoundingAreTiesAndGoToTheSource) {
  // s → a → b → t with the middle arc 0.1 + 0.2 and the terminal arcs 0.3 (0.1 + 0.2 > 0.3 by one
  // rounding step): the three cuts are equal but for that step, so the largest source side
  // {a, b} is reported, as with exactly equal capacities.
  MaxFlowGraph g(2);
  g.add_terminal(0, 0.3, 0);
  g.add_edge(0, 1, 0.1 + 0.2, 0);
  g.add_terminal(1, 0, 0.1);
  g.add_terminal(1, 0, 0.2);
  EXPECT_NEAR(g.max_flow(), 0.3, 1e-15);
  EXPECT_TRUE(g.in_source_segment(0));
  EXPECT_TRUE(g.in_source_segment(1));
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
    EXPECT_NEAR(ra.energy, rb.energy, 1e-9 * (1 + std::abs(ra.energy)));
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

// Runs both graphs on the same problem and checks what every result must satisfy: same labels
// and energy, definite labels kept, a finite energy.
detail::GrabCutResult run_both(const cv::Mat3b& image, cv::Mat1b& labels, int iterations = 1) {
  detail::GrabCutOptions full;
  full.contract_definite = false;
  full.iterations = iterations;
  detail::GrabCutOptions contracted = full;
  contracted.contract_definite = true;
  cv::Mat1b a = labels.clone();
  const detail::GrabCutResult ra = detail::grab_cut(image, a, full);
  const detail::GrabCutResult rb = detail::grab_cut(image, labels, contracted);
  EXPECT_EQ(ra.ok, rb.ok);
  EXPECT_TRUE(std::isfinite(rb.energy));
  EXPECT_NEAR(ra.energy, rb.energy, 1e-9 * (1 + std::abs(ra.energy)));
  EXPECT_EQ(cv::countNonZero(a != labels), 0);
  EXPECT_EQ(cv::countNonZero((a == cv::GC_FGD) != (labels == cv::GC_FGD)), 0);
  return rb;
}

TEST(GrabCut, FlatRegionSplitsItsTieAsTheUncontractedGraphDoes) {
  // One colour: β = 0, both colour models are the same, every vertical boundary in the probable
  // band costs the same; rounding of the differently summed capacities must not pick one (the
  // contracted graph put column 3 in the background, the uncontracted one did not). The whole
  // band joins the foreground (largest source side).
  cv::Mat3b image(8, 8, cv::Vec3b(10, 20, 30));
  cv::Mat1b labels(8, 8, static_cast<std::uint8_t>(cv::GC_PR_BGD));
  labels(cv::Rect(0, 0, 3, 8)).setTo(cv::GC_BGD);
  labels(cv::Rect(5, 0, 3, 8)).setTo(cv::GC_FGD);
  ASSERT_TRUE(run_both(image, labels).ok);
  EXPECT_EQ(cv::countNonZero(labels == cv::GC_PR_FGD), 16);
}

TEST(GrabCut, AModelThatLosesAllItsSamplesEndsTheIterations) {
  // No definite foreground; the probable foreground pixels look like the background, so the first
  // round gives them all to it. A second round would have an empty foreground model (−log p = +∞
  // on every pixel): the labelling is a fixed point and the iterations stop there.
  cv::Mat3b image(10, 10);
  std::mt19937 rng(1);
  for (int y = 0; y < 10; ++y) {
    for (int x = 0; x < 10; ++x) {
      image(y, x) = cv::Vec3b(static_cast<std::uint8_t>(rng() % 50), static_cast<std::uint8_t>(rng() % 50),
                              static_cast<std::uint8_t>(rng() % 50));
    }
  }
  cv::Mat1b labels(10, 10, static_cast<std::uint8_t>(cv::GC_BGD));
  labels(cv::Rect(2, 5, 6, 1)).setTo(cv::GC_PR_FGD);
  labels(cv::Rect(2, 6, 6, 1)).setTo(cv::GC_PR_BGD);
  cv::Mat1b once = labels.clone();
  const detail::GrabCutResult r1 = run_both(image, once, 1);
  ASSERT_TRUE(r1.ok);
  ASSERT_EQ(cv::countNonZero(once == cv::GC_PR_FGD), 0);
  cv::Mat1b thrice = labels.clone();
  const detail::GrabCutResult r3 = run_both(image, thrice, 3);
  ASSERT_TRUE(r3.ok);
  EXPECT_EQ(cv::countNonZero(thrice != once), 0);
  EXPECT_EQ(r3.energy, r1.energy);
}

TEST(GrabCut, OneRowAndOneColumnRegionsAreTransposesOfEachOther) {
  cv::Mat3b row(1, 20);
  cv::Mat1b row_labels(1, 20, static_cast<std::uint8_t>(cv::GC_PR_BGD));
  for (int x = 0; x < 20; ++x) {
    row(0, x) = x < 10 ? cv::Vec3b(200, 10, 10) : cv::Vec3b(10, 10, 200);
    if (x < 6) row_labels(0, x) = cv::GC_FGD;
    if (x >= 14) row_labels(0, x) = cv::GC_BGD;
  }
  cv::Mat3b column;
  cv::Mat1b column_labels;
  cv::transpose(row, column);
  cv::transpose(row_labels, column_labels);
  const detail::GrabCutResult rr = run_both(row, row_labels);
  const detail::GrabCutResult rc = run_both(column, column_labels);
  ASSERT_TRUE(rr.ok);
  ASSERT_TRUE(rc.ok);
  EXPECT_EQ(rr.energy, rc.energy);
  cv::Mat1b row_labels_t;
  cv::transpose(row_labels, row_labels_t);
  EXPECT_EQ(cv::countNonZero(row_labels_t != column_labels), 0);
  // The colour edge at x = 10 is the boundary.
  for (int x = 6; x < 14; ++x) EXPECT_EQ(row_labels(0, x), x < 10 ? cv::GC_PR_FGD : cv::GC_PR_BGD) << x;
}

TEST(GrabCut, OneSidedOrTinyRegionsAreNotOkAndKeepTheirLabels) {
  const cv::Mat3b image(3, 4, cv::Vec3b(1, 2, 3));
  for (const std::uint8_t l : {cv::GC_FGD, cv::GC_PR_FGD, cv::GC_BGD, cv::GC_PR_BGD}) {
    cv::Mat1b labels(3, 4, l);
    EXPECT_FALSE(detail::grab_cut(image, labels).ok);
    EXPECT_EQ(cv::countNonZero(labels != l), 0);
  }
  cv::Mat3b one(1, 1, cv::Vec3b(9, 9, 9));
  cv::Mat1b one_label(1, 1, static_cast<std::uint8_t>(cv::GC_PR_FGD));
  EXPECT_FALSE(detail::grab_cut(one, one_label).ok);
  cv::Mat3b none;
  cv::Mat1b no_labels;
  EXPECT_FALSE(detail::grab_cut(none, no_labels).ok);
  cv::Mat1b transposed(4, 3, static_cast<std::uint8_t>(cv::GC_PR_FGD));
  EXPECT_THROW(detail::grab_cut(image, transposed), std::invalid_argument);
}

double iou(const cv::Mat1b& a, const cv::Mat1b& b) {
  return static_cast<double>(cv::countNonZero(a & b)) / std::max(1, cv::countNonZero(a | b));
}

cv::Mat1b foreground(const cv::Mat1b& labels) {
  cv::Mat1b fg;
  fg = (labels == cv::GC_FGD) | (labels == cv::GC_PR_FGD);
  return fg;
}

TEST(GrabCut, FewDistinctColoursGiveFiniteSingularModels) {
  // Three foreground colours (a rank-2 covariance per component at most) and two background
  // colours: the covariances are singular and get OpenCV's white-noise fix; energies stay finite
  // and the colours decide the probable band, whatever its initial labels.
  cv::Mat3b image(12, 12);
  cv::Mat1b labels(12, 12, static_cast<std::uint8_t>(cv::GC_BGD));
  const cv::Vec3b fg[3] = {{40, 90, 200}, {90, 40, 230}, {70, 200, 100}};
  const cv::Vec3b bg[2] = {{150, 150, 20}, {120, 160, 40}};
  for (int y = 0; y < 12; ++y) {
    for (int x = 0; x < 12; ++x) {
      const bool inside = x >= 3 && x < 9 && y >= 3 && y < 9;
      image(y, x) = inside ? fg[(x + 2 * y) % 3] : bg[(x + y) % 2];
      if (x >= 4 && x < 8 && y >= 4 && y < 8) {
        labels(y, x) = cv::GC_FGD;
      } else if (x >= 1 && x < 11 && y >= 1 && y < 11) {
        labels(y, x) = (x + y) % 2 == 0 ? cv::GC_PR_FGD : cv::GC_PR_BGD;  // a guess the colours correct
      }
    }
  }
  for (int iterations = 1; iterations <= 3; ++iterations) {
    SCOPED_TRACE(iterations);
    cv::Mat1b l = labels.clone();
    ASSERT_TRUE(run_both(image, l, iterations).ok);
    cv::Mat1b by_opencv = labels.clone();
    cv::Mat bgd_model;
    cv::Mat fgd_model;
    cv::RNG& rng = cv::theRNG();
    const std::uint64_t saved = rng.state;
    rng.state = 1;
    cv::grabCut(image, by_opencv, cv::Rect(), bgd_model, fgd_model, iterations, cv::GC_INIT_WITH_MASK);
    rng.state = saved;
    EXPECT_EQ(cv::countNonZero(l != by_opencv), 0);
    // 3 of the 80 band pixels, at the object's corners, go with their neighbours against their
    // colour (in cv::grabCut too).
    cv::Mat1b truth(12, 12, std::uint8_t{0});
    truth(cv::Rect(3, 3, 6, 6)).setTo(255);
    EXPECT_LE(cv::countNonZero(foreground(l) != truth), 3);
  }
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
  image = snow::test::paint_striped_scene(truth, [&] { return noise(rng); });
  labels = snow::test::shifted_support_labels(truth, 13);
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
