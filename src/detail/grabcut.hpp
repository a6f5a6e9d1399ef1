// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstdint>

#include <opencv2/core.hpp>

namespace snow::detail {

/// Parameters of `grab_cut`. The defaults are OpenCV 4.6's (`cv::grabCut`).
struct GrabCutOptions {
  int iterations = 1;       ///< GMM re-estimation + graph-cut rounds
  double gamma = 50;        ///< n-link weight scale γ
  double lambda = 450;      ///< t-link of the definite pixels in the uncontracted graph (9 γ)
  /// true: only the probable pixels are graph nodes; each definite pixel is merged into its
  /// terminal (exact while λ > (4 + 2√2) γ, the largest sum of a pixel's n-links: a definite pixel
  /// is then on its own side in every minimum cut; λ itself is not used). false: every pixel is a
  /// node, as in OpenCV (reference for tests).
  bool contract_definite = true;
  /// true: initialise the GMMs with cv::kmeans (KMEANS_PP_CENTERS, 10 iterations) on
  /// cv::theRNG(), as cv::grabCut does, instead of the own deterministic clustering (for
  /// comparisons with OpenCV: with the same RNG state both give the same colour models).
  bool opencv_kmeans = false;
};

/// What `grab_cut` did.
struct GrabCutResult {
  bool ok = false;      ///< false: fewer than 5 fg or bg samples (no colour models); labels untouched
  double energy = 0;    ///< the last round's minimum energy (data + smoothness terms, equal for both graphs)
  int graph_nodes = 0;  ///< nodes of the last round's graph
};

/// GrabCut (Rother, Kolmogorov, Blake, SIGGRAPH 2004) with the model of OpenCV 4.6's
/// `cv::grabCut(..., GC_INIT_WITH_MASK)`: 5-component full-covariance RGB GMMs for foreground
/// and background, n-links γ·exp(−β‖Δc‖²)/dist over the 8-neighbourhood with β = 1/(2·mean of
/// ‖Δc‖² over the neighbour pairs), data terms −log p(c | GMM) on the probable pixels, minimised
/// by an s–t min cut (`MaxFlowGraph`). `labels` holds cv::GC_BGD / GC_FGD / GC_PR_BGD / GC_PR_FGD
/// per pixel of `image`; the probable ones are replaced by the segmentation.
///
/// Differences to OpenCV, all deterministic: the GMMs' initial components are Orchard–Bouman
/// clusters (repeatedly split the cluster of largest colour variance along its principal axis at
/// its mean, the clustering of the GrabCut paper) refined by at most 10 Lloyd iterations, instead
/// of k-means++ on OpenCV's global RNG; a pixel's component is chosen in the log domain and −log p
/// is a log-sum-exp (OpenCV's exp underflows to p = 0 for colours far from every component);
/// minimum cuts are reported with the largest source side (`MaxFlowGraph`); γ/√2 in double
/// precision (OpenCV: γ / std::sqrt(2.0f)); the iterations stop early when a round leaves a colour
/// model without samples (the labelling is then a fixed point). Cost: O(pixels) for the models and
/// the graph, plus the max-flow on the probable pixels only.
GrabCutResult grab_cut(const cv::Mat3b& image, cv::Mat1b& labels, const GrabCutOptions& options = {});

}  // namespace snow::detail
