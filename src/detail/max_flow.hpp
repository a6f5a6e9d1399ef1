// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace snow::detail {

/// s–t min cut of a graph with non-negative arc capacities by the Boykov–Kolmogorov max-flow
/// ("An experimental comparison of min-cut/max-flow algorithms for energy minimization in vision",
/// PAMI 2004): two search trees grown from the terminals, augmentation along the path where they
/// meet, adoption of the orphans. Nodes are 0..n-1; each node has a source and a sink capacity.
///
/// The labelling is canonical: after `max_flow`, a node is on the sink side exactly when it can
/// still reach the sink in the residual graph, so among several minimum cuts the one with the
/// largest source side is reported, whatever the augmentation order. Residual capacities up to
/// `kTieTolerance` × the largest capacity count as saturated, so that cuts whose values differ
/// only by rounding (the same sum of capacities added in another order) are treated as the tie
/// they are; the reported cut is then minimal up to that tolerance per cut arc.
class MaxFlowGraph {
 public:
  /// Relative size (to the largest capacity) of a residual capacity that counts as saturated when
  /// the cut is labelled.
  static constexpr double kTieTolerance = 1e-9;

  /// A graph of `num_nodes` nodes without arcs; `expected_edges` reserves room for that many
  /// `add_edge` calls.
  explicit MaxFlowGraph(int num_nodes, std::size_t expected_edges = 0);

  /// Adds the arc pair i → j with capacity `cap` and j → i with `rev_cap` (both ≥ 0, i ≠ j).
  void add_edge(int i, int j, double cap, double rev_cap);
  /// Adds capacity `source_cap` to the arc source → i and `sink_cap` to i → sink. Only their
  /// difference enters the flow problem and min(source_cap, sink_cap) goes to the flow directly, so
  /// they may be any finite values (a constant added to both changes every cut alike; GrabCut's
  /// −log densities can be negative).
  void add_terminal(int i, double source_cap, double sink_cap);

  /// Computes a maximum flow (= the capacity of a minimum cut) and the cut. Call once.
  double max_flow();
  /// After `max_flow`: whether node i lies on the source side of the reported minimum cut.
  [[nodiscard]] bool in_source_segment(int i) const { return sink_side_[static_cast<std::size_t>(i)] == 0; }

  /// The number of nodes given to the constructor.
  [[nodiscard]] int num_nodes() const { return static_cast<int>(terminal_.size()); }

 private:
  struct Edge {
    int i, j;
    double cap, rev_cap;
  };
  void build_arcs();
  void grow_and_augment();
  void augment(int arc_st);
  void adopt(int v);
  void label_cut();
  [[nodiscard]] std::size_t sis(int a) const { return static_cast<std::size_t>(sister_[static_cast<std::size_t>(a)]); }

  std::vector<Edge> edges_;  // as added; turned into the arcs by max_flow
  // Arcs grouped by tail: node v's arcs are begin_[v] .. begin_[v + 1] - 1; head_[a] is the node
  // arc a points to, sister_[a] the reverse arc, cap_[a] its residual capacity.
  std::vector<int> begin_;
  std::vector<int> head_;
  std::vector<int> sister_;
  std::vector<double> cap_;
  // Per node: residual terminal capacity (> 0: from the source, < 0: to the sink), search-tree
  // state.
  std::vector<double> terminal_;
  std::vector<int> parent_;          // arc to the parent, kTerminal, kOrphan or kNone (free)
  std::vector<std::uint8_t> tree_;   // 0 source tree, 1 sink tree (valid when parent_ != kNone)
  std::vector<int> time_;            // BK distance-heuristic time stamp
  std::vector<int> dist_;            // distance to the terminal at time_
  std::vector<std::uint8_t> active_;
  std::vector<int> queue_;           // active nodes, FIFO (index queue_head_ is next)
  std::size_t queue_head_ = 0;
  std::vector<int> orphans_;
  std::vector<std::uint8_t> sink_side_;
  int clock_ = 0;
  double flow_ = 0;
  double saturated_below_ = 0;  // kTieTolerance × the largest capacity (label_cut)
};

}  // namespace snow::detail
