// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// GrabCut with OpenCV 4.6's model (modules/imgproc/src/grabcut.cpp: GMM, calcBeta, calcNWeights,
// constructGCGraph) on a graph of the probable pixels only. The definite pixels never change label,
// so each is merged into its terminal: an n-link from a probable pixel p to a definite-foreground
// neighbour becomes capacity on p's source arc (cut exactly when p goes to the background), one to
// a definite-background neighbour capacity on p's sink arc, and n-links between two definite pixels
// are constants. With λ = 9γ above the largest sum of a pixel's n-links (4γ + 4γ/√2 ≈ 6.83γ), the
// uncontracted graph puts every definite pixel on its own side in every minimum cut, so both
// graphs have the same minimum cuts over the probable pixels and the same minimum energy.
#include "detail/grabcut.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <vector>

#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>

#include "detail/max_flow.hpp"
#include "snow/error.hpp"

namespace snow::detail {
namespace {

constexpr int kComponents = 5;
using Colour = std::array<double, 3>;

double dist2(const Colour& a, const Colour& b) {
  const double d0 = a[0] - b[0];
  const double d1 = a[1] - b[1];
  const double d2 = a[2] - b[2];
  return d0 * d0 + d1 * d1 + d2 * d2;
}

// Lloyd iterations from the given centres (at most 10, as OpenCV's GrabCut asks of k-means;
// ties go to the lower cluster, an empty cluster keeps its centre). Returns each sample's cluster.
std::vector<int> lloyd(const std::vector<Colour>& x, std::vector<Colour> centre) {
  const std::size_t n = x.size();
  const std::size_t k = centre.size();
  // Channels apart (structure of arrays), so that the distance loops vectorise.
  std::vector<double> x0(n);
  std::vector<double> x1(n);
  std::vector<double> x2(n);
  for (std::size_t i = 0; i < n; ++i) {
    x0[i] = x[i][0];
    x1[i] = x[i][1];
    x2[i] = x[i][2];
  }
  std::vector<int> label(n, -1);
  std::vector<double> dist(k * n);  // dist[c * n + i]
  const auto assign = [&] {
    for (std::size_t c = 0; c < k; ++c) {
      const double c0 = centre[c][0];
      const double c1 = centre[c][1];
      const double c2 = centre[c][2];
      double* dc = dist.data() + c * n;
      for (std::size_t i = 0; i < n; ++i) {
        const double d0 = x0[i] - c0;
        const double d1 = x1[i] - c1;
        const double d2 = x2[i] - c2;
        dc[i] = d0 * d0 + d1 * d1 + d2 * d2;
      }
    }
    bool changed = false;
    for (std::size_t i = 0; i < n; ++i) {
      int arg = 0;
      double m = dist[i];
      for (std::size_t c = 1; c < k; ++c) {
        if (dist[c * n + i] < m) {
          m = dist[c * n + i];
          arg = static_cast<int>(c);
        }
      }
      changed = changed || label[i] != arg;
      label[i] = arg;
    }
    return changed;
  };
  assign();
  for (int it = 0; it < 10; ++it) {
    std::vector<Colour> sum(k, Colour{0, 0, 0});
    std::vector<int> count(k, 0);
    for (std::size_t i = 0; i < n; ++i) {
      const auto c = static_cast<std::size_t>(label[i]);
      sum[c][0] += x0[i];
      sum[c][1] += x1[i];
      sum[c][2] += x2[i];
      ++count[c];
    }
    for (std::size_t c = 0; c < k; ++c) {
      if (count[c] == 0) continue;  // an empty cluster keeps its centre
      for (std::size_t d = 0; d < 3; ++d) centre[c][d] = sum[c][d] / count[c];
    }
    if (!assign()) break;
  }
  return label;
}

// Orchard–Bouman colour quantisation ("Color quantization of images", IEEE TSP 1991), the
// clustering of the original GrabCut: starting from one cluster, the cluster whose covariance
// has the largest eigenvalue is split by the plane through its mean normal to that eigenvector,
// until there are k clusters. Deterministic and seed-free. Returns each sample's cluster.
std::vector<int> orchard_bouman(const std::vector<Colour>& x, int k) {
  struct Stats {
    std::array<double, 3> sum{};
    std::array<double, 6> prod{};  // xx, xy, xz, yy, yz, zz
    double n = 0;
    void add(const Colour& c) {
      sum[0] += c[0];
      sum[1] += c[1];
      sum[2] += c[2];
      prod[0] += c[0] * c[0];
      prod[1] += c[0] * c[1];
      prod[2] += c[0] * c[2];
      prod[3] += c[1] * c[1];
      prod[4] += c[1] * c[2];
      prod[5] += c[2] * c[2];
      n += 1;
    }
  };
  std::vector<int> label(x.size(), 0);
  std::vector<Stats> stats(1);
  for (const Colour& c : x) stats[0].add(c);
  // Each split scans the samples once: it moves the upper half and collects both halves' sums
  // (in sample order, as a scan per cluster would).
  for (int clusters = 1; clusters < k; ++clusters) {
    int split = -1;
    double split_lambda = 0;
    Eigen::Vector3d split_axis = Eigen::Vector3d::Zero();
    double split_at = 0;
    for (int c = 0; c < clusters; ++c) {
      const Stats& st = stats[static_cast<std::size_t>(c)];
      if (st.n < 2) continue;
      const Eigen::Vector3d mean(st.sum[0] / st.n, st.sum[1] / st.n, st.sum[2] / st.n);
      Eigen::Matrix3d cov;
      cov(0, 0) = st.prod[0] / st.n - mean(0) * mean(0);
      cov(0, 1) = cov(1, 0) = st.prod[1] / st.n - mean(0) * mean(1);
      cov(0, 2) = cov(2, 0) = st.prod[2] / st.n - mean(0) * mean(2);
      cov(1, 1) = st.prod[3] / st.n - mean(1) * mean(1);
      cov(1, 2) = cov(2, 1) = st.prod[4] / st.n - mean(1) * mean(2);
      cov(2, 2) = st.prod[5] / st.n - mean(2) * mean(2);
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig;
      eig.computeDirect(cov);
      const double lambda = eig.eigenvalues()(2);
      if (lambda > split_lambda) {
        split_lambda = lambda;
        split = c;
        split_axis = eig.eigenvectors().col(2);
        split_at = split_axis.dot(mean);
      }
    }
    if (split < 0) break;  // every cluster is a single colour
    Stats lower;
    Stats upper;
    for (std::size_t i = 0; i < x.size(); ++i) {
      if (label[i] != split) continue;
      if (split_axis(0) * x[i][0] + split_axis(1) * x[i][1] + split_axis(2) * x[i][2] > split_at) {
        label[i] = clusters;
        upper.add(x[i]);
      } else {
        lower.add(x[i]);
      }
    }
    if (upper.n == 0 || lower.n == 0) {  // rounding: no colour on one side; stop splitting
      for (int& l : label) l = l == clusters ? split : l;
      break;
    }
    stats[static_cast<std::size_t>(split)] = lower;
    stats.push_back(upper);
  }
  return label;
}

// The GMM initialisation: Orchard–Bouman clusters refined by Lloyd iterations from their means
// (k-means with a deterministic start instead of OpenCV's random k-means++ one).
std::vector<int> cluster_colours(const std::vector<Colour>& x, int k) {
  const std::vector<int> split = orchard_bouman(x, k);
  const int made = 1 + *std::max_element(split.begin(), split.end());
  std::vector<Colour> centre(static_cast<std::size_t>(made), Colour{0, 0, 0});
  std::vector<double> count(static_cast<std::size_t>(made), 0.0);
  for (std::size_t i = 0; i < x.size(); ++i) {
    const auto c = static_cast<std::size_t>(split[i]);
    for (std::size_t d = 0; d < 3; ++d) centre[c][d] += x[i][d];
    count[c] += 1;
  }
  for (std::size_t c = 0; c < centre.size(); ++c) {
    for (std::size_t d = 0; d < 3; ++d) centre[c][d] /= count[c];  // every split cluster has members
  }
  return lloyd(x, centre);
}

// OpenCV's GrabCut GMM: per component a weight, mean and full covariance (white noise 0.01 added
// to a singular one).
struct Gmm {
  std::array<double, kComponents> coef{};
  std::array<double, kComponents> log_coef{};   // log coef (−∞ for an empty component)
  std::array<double, kComponents> log_norm{};   // −½ log det Σ
  std::array<Colour, kComponents> mean{};
  std::array<std::array<double, 6>, kComponents> inv{};  // Σ⁻¹: xx, xy, xz, yy, yz, zz

  void learn(const std::vector<Colour>& x, const std::vector<int>& component) {
    std::array<double, kComponents> n{};
    std::array<Colour, kComponents> sum{};
    std::array<std::array<double, 6>, kComponents> prod{};
    for (std::size_t i = 0; i < x.size(); ++i) {
      const auto c = static_cast<std::size_t>(component[i]);
      const Colour& v = x[i];
      n[c] += 1;
      for (std::size_t d = 0; d < 3; ++d) sum[c][d] += v[d];
      prod[c][0] += v[0] * v[0];
      prod[c][1] += v[0] * v[1];
      prod[c][2] += v[0] * v[2];
      prod[c][3] += v[1] * v[1];
      prod[c][4] += v[1] * v[2];
      prod[c][5] += v[2] * v[2];
    }
    const double total = static_cast<double>(x.size());
    for (std::size_t c = 0; c < kComponents; ++c) {
      coef[c] = 0;
      if (n[c] == 0) continue;
      coef[c] = n[c] / total;
      const Colour m{sum[c][0] / n[c], sum[c][1] / n[c], sum[c][2] / n[c]};
      mean[c] = m;
      double s00 = prod[c][0] / n[c] - m[0] * m[0];
      const double s01 = prod[c][1] / n[c] - m[0] * m[1];
      const double s02 = prod[c][2] / n[c] - m[0] * m[2];
      double s11 = prod[c][3] / n[c] - m[1] * m[1];
      const double s12 = prod[c][4] / n[c] - m[1] * m[2];
      double s22 = prod[c][5] / n[c] - m[2] * m[2];
      const auto det = [&] {
        return s00 * (s11 * s22 - s12 * s12) - s01 * (s01 * s22 - s12 * s02) + s02 * (s01 * s12 - s11 * s02);
      };
      double dt = det();
      if (dt <= std::numeric_limits<double>::epsilon()) {
        s00 += 0.01;
        s11 += 0.01;
        s22 += 0.01;
        dt = det();
      }
      log_norm[c] = -0.5 * std::log(dt);
      log_coef[c] = std::log(coef[c]);
      inv[c] = {(s11 * s22 - s12 * s12) / dt, (s02 * s12 - s01 * s22) / dt, (s01 * s12 - s02 * s11) / dt,
                (s00 * s22 - s02 * s02) / dt, (s01 * s02 - s00 * s12) / dt, (s00 * s11 - s01 * s01) / dt};
    }
  }

  // log of component c's (unweighted) density, up to OpenCV's constant: −½ log det Σ − ½ dᵀΣ⁻¹d.
  [[nodiscard]] double log_density(std::size_t c, const Colour& v) const {
    const double d0 = v[0] - mean[c][0];
    const double d1 = v[1] - mean[c][1];
    const double d2 = v[2] - mean[c][2];
    const auto& s = inv[c];
    const double q = d0 * (d0 * s[0] + 2 * (d1 * s[1] + d2 * s[2])) + d1 * (d1 * s[3] + 2 * d2 * s[4]) + d2 * d2 * s[5];
    return log_norm[c] - 0.5 * q;
  }

  [[nodiscard]] int which_component(const Colour& v) const {
    int arg = 0;
    double best = -std::numeric_limits<double>::infinity();
    for (std::size_t c = 0; c < kComponents; ++c) {
      if (coef[c] <= 0) continue;
      const double l = log_density(c, v);
      if (l > best) {
        best = l;
        arg = static_cast<int>(c);
      }
    }
    return arg;
  }

  // −log Σ_c coef_c · density_c(v), as a log-sum-exp.
  [[nodiscard]] double neg_log_likelihood(const Colour& v) const {
    std::array<double, kComponents> l{};
    double m = -std::numeric_limits<double>::infinity();
    for (std::size_t c = 0; c < kComponents; ++c) {
      l[c] = coef[c] > 0 ? log_coef[c] + log_density(c, v) : -std::numeric_limits<double>::infinity();
      m = std::max(m, l[c]);
    }
    double s = 0;
    for (std::size_t c = 0; c < kComponents; ++c) {
      if (coef[c] > 0) s += std::exp(l[c] - m);
    }
    return -(m + std::log(s));
  }
};

bool is_fg(std::uint8_t label) { return label == cv::GC_FGD || label == cv::GC_PR_FGD; }
bool is_probable(std::uint8_t label) { return label == cv::GC_PR_BGD || label == cv::GC_PR_FGD; }

}  // namespace

GrabCutResult grab_cut(const cv::Mat3b& image, cv::Mat1b& labels, const GrabCutOptions& options) {
  SNOW_CHECK(image.size() == labels.size(), "grab_cut: image and labels differ in size");
  // Pixel and arc indices are ints (up to 8 arcs per pixel in the uncontracted graph).
  SNOW_CHECK(static_cast<double>(image.rows) * image.cols <= std::numeric_limits<int>::max() / 8,
             "grab_cut: image too large");
  GrabCutResult result;
  const int rows = image.rows;
  const int cols = image.cols;
  const auto n = static_cast<std::size_t>(rows) * static_cast<std::size_t>(cols);
  std::vector<Colour> colour(n);
  std::vector<std::uint8_t> label(n);
  std::vector<Colour> fg_x;
  std::vector<Colour> bg_x;
  for (int y = 0; y < rows; ++y) {
    const cv::Vec3b* p = image.ptr<cv::Vec3b>(y);
    const std::uint8_t* l = labels.ptr<std::uint8_t>(y);
    for (int x = 0; x < cols; ++x) {
      const std::size_t i = static_cast<std::size_t>(y) * static_cast<std::size_t>(cols) + static_cast<std::size_t>(x);
      colour[i] = {static_cast<double>(p[x][0]), static_cast<double>(p[x][1]), static_cast<double>(p[x][2])};
      label[i] = l[x];
      (is_fg(l[x]) ? fg_x : bg_x).push_back(colour[i]);
    }
  }
  if (fg_x.size() < kComponents || bg_x.size() < kComponents) return result;

  // calcBeta: the mean squared colour difference over the left, up-left, up and up-right pairs.
  double beta = 0;
  for (int y = 0; y < rows; ++y) {
    for (int x = 0; x < cols; ++x) {
      const Colour& c = colour[static_cast<std::size_t>(y * cols + x)];
      if (x > 0) beta += dist2(c, colour[static_cast<std::size_t>(y * cols + x - 1)]);
      if (y > 0 && x > 0) beta += dist2(c, colour[static_cast<std::size_t>((y - 1) * cols + x - 1)]);
      if (y > 0) beta += dist2(c, colour[static_cast<std::size_t>((y - 1) * cols + x)]);
      if (y > 0 && x < cols - 1) beta += dist2(c, colour[static_cast<std::size_t>((y - 1) * cols + x + 1)]);
    }
  }
  if (beta <= std::numeric_limits<double>::epsilon()) {
    beta = 0;
  } else {
    beta = 1.0 / (2 * beta / (4.0 * cols * rows - 3.0 * cols - 3.0 * rows + 2.0));
  }
  const double gamma_diag = options.gamma / std::sqrt(2.0);

  // initGMMs: OpenCV clusters with k-means on its global RNG; here a deterministic, seed-free
  // clustering (Orchard–Bouman splits refined by Lloyd iterations) unless asked for OpenCV's.
  Gmm bg;
  Gmm fg;
  if (options.opencv_kmeans) {
    // OpenCV's initGMMs: float samples, background first, on the thread's cv::RNG.
    const auto cv_kmeans = [](const std::vector<Colour>& x) {
      cv::Mat1f samples(static_cast<int>(x.size()), 3);
      for (std::size_t i = 0; i < x.size(); ++i) {
        for (int d = 0; d < 3; ++d) {
          samples(static_cast<int>(i), d) = static_cast<float>(x[i][static_cast<std::size_t>(d)]);
        }
      }
      cv::Mat1i l;
      cv::kmeans(samples, kComponents, l, cv::TermCriteria(cv::TermCriteria::MAX_ITER, 10, 0.0), 0,
                 cv::KMEANS_PP_CENTERS);
      return std::vector<int>(l.begin(), l.end());
    };
    bg.learn(bg_x, cv_kmeans(bg_x));
    fg.learn(fg_x, cv_kmeans(fg_x));
  } else {
    bg.learn(bg_x, cluster_colours(bg_x, kComponents));
    fg.learn(fg_x, cluster_colours(fg_x, kComponents));
  }

  // Graph node of each pixel (−1: merged into a terminal).
  std::vector<int> node(n, -1);
  for (int round = 0; round < options.iterations; ++round) {
    // assignGMMsComponents + learnGMMs
    {
      std::vector<int> fg_c;
      std::vector<int> bg_c;
      fg_x.clear();
      bg_x.clear();
      for (std::size_t i = 0; i < n; ++i) {
        if (is_fg(label[i])) {
          fg_x.push_back(colour[i]);
          fg_c.push_back(fg.which_component(colour[i]));
        } else {
          bg_x.push_back(colour[i]);
          bg_c.push_back(bg.which_component(colour[i]));
        }
      }
      // The previous round gave every pixel to one side (only possible without definite pixels
      // of the other): that model has no samples, its −log density would be +∞ everywhere and the
      // next cut is the same labelling again. Stop at this fixed point.
      if (fg_x.empty() || bg_x.empty()) break;
      bg.learn(bg_x, bg_c);
      fg.learn(fg_x, fg_c);
    }

    // constructGCGraph, contracted
    int nodes = 0;
    for (std::size_t i = 0; i < n; ++i) {
      node[i] = (!options.contract_definite || is_probable(label[i])) ? nodes++ : -1;
    }
    MaxFlowGraph graph(nodes, 4 * static_cast<std::size_t>(nodes));
    std::vector<double> source(static_cast<std::size_t>(nodes), 0.0);
    std::vector<double> sink(static_cast<std::size_t>(nodes), 0.0);
    double constant = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const int v = node[i];
      if (v < 0) continue;
      if (is_probable(label[i])) {
        source[static_cast<std::size_t>(v)] += bg.neg_log_likelihood(colour[i]);
        sink[static_cast<std::size_t>(v)] += fg.neg_log_likelihood(colour[i]);
      } else if (label[i] == cv::GC_BGD) {
        sink[static_cast<std::size_t>(v)] += options.lambda;
      } else {
        source[static_cast<std::size_t>(v)] += options.lambda;
      }
    }
    const auto link = [&](std::size_t i, std::size_t j, double w) {
      const int vi = node[i];
      const int vj = node[j];
      if (vi >= 0 && vj >= 0) {
        graph.add_edge(vi, vj, w, w);
      } else if (vi >= 0 || vj >= 0) {
        const int v = vi >= 0 ? vi : vj;
        (is_fg(label[vi >= 0 ? j : i]) ? source : sink)[static_cast<std::size_t>(v)] += w;
      } else if (is_fg(label[i]) != is_fg(label[j])) {
        constant += w;
      }
    };
    for (int y = 0; y < rows; ++y) {
      for (int x = 0; x < cols; ++x) {
        const auto i = static_cast<std::size_t>(y * cols + x);
        const Colour& c = colour[i];
        // The weight is only needed where a node is involved or the pair is cut for sure.
        const auto pair = [&](std::size_t j, double scale) {
          if (node[i] < 0 && node[j] < 0 && is_fg(label[i]) == is_fg(label[j])) return;
          link(i, j, scale * std::exp(-beta * dist2(c, colour[j])));
        };
        if (x > 0) pair(i - 1, options.gamma);
        if (y > 0 && x > 0) pair(i - static_cast<std::size_t>(cols) - 1, gamma_diag);
        if (y > 0) pair(i - static_cast<std::size_t>(cols), options.gamma);
        if (y > 0 && x < cols - 1) pair(i - static_cast<std::size_t>(cols) + 1, gamma_diag);
      }
    }
    for (int v = 0; v < nodes; ++v) {
      graph.add_terminal(v, source[static_cast<std::size_t>(v)], sink[static_cast<std::size_t>(v)]);
    }
    result.energy = (nodes > 0 ? graph.max_flow() : 0.0) + constant;
    result.graph_nodes = nodes;

    // estimateSegmentation
    for (std::size_t i = 0; i < n; ++i) {
      if (!is_probable(label[i])) continue;
      label[i] = graph.in_source_segment(node[i]) ? cv::GC_PR_FGD : cv::GC_PR_BGD;
    }
  }
  for (int y = 0; y < rows; ++y) {
    std::uint8_t* l = labels.ptr<std::uint8_t>(y);
    for (int x = 0; x < cols; ++x) l[x] = label[static_cast<std::size_t>(y * cols + x)];
  }
  result.ok = true;
  return result;
}

}  // namespace snow::detail
