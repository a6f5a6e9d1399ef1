// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Boykov–Kolmogorov max-flow (PAMI 2004, §3): growth, augmentation and adoption stages with the
// distance/time-stamp heuristic of the paper's §3.3, followed by a residual-graph search for a
// canonical cut.
#include "detail/max_flow.hpp"

#include <algorithm>
#include <cassert>
#include <climits>
#include <cmath>

namespace snow::detail {
namespace {

constexpr int kNone = -1;      // free node (in no tree)
constexpr int kTerminal = -2;  // tree root: its parent is the terminal
constexpr int kOrphan = -3;

}  // namespace

MaxFlowGraph::MaxFlowGraph(int num_nodes, std::size_t expected_edges) {
  const auto n = static_cast<std::size_t>(std::max(num_nodes, 0));
  begin_.assign(n + 1, 0);
  terminal_.assign(n, 0.0);
  edges_.reserve(expected_edges);
}

void MaxFlowGraph::add_edge(int i, int j, double cap, double rev_cap) {
  assert(i >= 0 && j >= 0 && i < num_nodes() && j < num_nodes() && i != j);
  assert(cap >= 0 && rev_cap >= 0);
  edges_.push_back({i, j, cap, rev_cap});
}

void MaxFlowGraph::build_arcs() {
  // Arcs grouped by tail (counting sort over the edges in insertion order), each knowing its
  // sister: the scans of a node's arcs then read contiguous memory.
  const std::size_t n = terminal_.size();
  std::vector<int> degree(n + 1, 0);
  for (const Edge& e : edges_) {
    ++degree[static_cast<std::size_t>(e.i)];
    ++degree[static_cast<std::size_t>(e.j)];
  }
  begin_.assign(n + 1, 0);
  for (std::size_t v = 0; v < n; ++v) begin_[v + 1] = begin_[v] + degree[v];
  const auto arcs = static_cast<std::size_t>(begin_[n]);
  head_.assign(arcs, 0);
  sister_.assign(arcs, 0);
  cap_.assign(arcs, 0.0);
  std::vector<int> fill(begin_.begin(), begin_.end() - 1);
  for (const Edge& e : edges_) {
    const int a = fill[static_cast<std::size_t>(e.i)]++;
    const int b = fill[static_cast<std::size_t>(e.j)]++;
    head_[static_cast<std::size_t>(a)] = e.j;
    cap_[static_cast<std::size_t>(a)] = e.cap;
    sister_[static_cast<std::size_t>(a)] = b;
    head_[static_cast<std::size_t>(b)] = e.i;
    cap_[static_cast<std::size_t>(b)] = e.rev_cap;
    sister_[static_cast<std::size_t>(b)] = a;
  }
  edges_.clear();
  edges_.shrink_to_fit();
}

void MaxFlowGraph::add_terminal(int i, double source_cap, double sink_cap) {
  assert(i >= 0 && i < num_nodes() && std::isfinite(source_cap) && std::isfinite(sink_cap));
  double& t = terminal_[static_cast<std::size_t>(i)];
  // Merge with what the node already holds; the common part of the two arcs is always cut.
  if (t > 0) {
    source_cap += t;
  } else {
    sink_cap -= t;
  }
  flow_ += std::min(source_cap, sink_cap);
  t = source_cap - sink_cap;
}

double MaxFlowGraph::max_flow() {
  build_arcs();
  const std::size_t n = terminal_.size();
  double largest = 0;
  for (const double t : terminal_) largest = std::max(largest, std::abs(t));
  for (const double c : cap_) largest = std::max(largest, c);
  saturated_below_ = kTieTolerance * largest;
  // Saturate the paths source → i → j → sink first: cheap, and they carry much of the flow in
  // image graphs, which leaves the search trees far fewer augmentations.
  for (std::size_t a = 0; a < head_.size(); ++a) {
    const auto i = static_cast<std::size_t>(head_[static_cast<std::size_t>(sister_[a])]);
    const auto j = static_cast<std::size_t>(head_[a]);
    if (terminal_[i] > 0 && terminal_[j] < 0 && cap_[a] > 0) {
      const double f = std::min({terminal_[i], cap_[a], -terminal_[j]});
      terminal_[i] -= f;
      terminal_[j] += f;
      cap_[a] -= f;
      cap_[static_cast<std::size_t>(sister_[a])] += f;
      flow_ += f;
    }
  }
  parent_.assign(n, kNone);
  tree_.assign(n, 0);
  time_.assign(n, 0);
  dist_.assign(n, 0);
  active_.assign(n, 0);
  queue_.clear();
  queue_head_ = 0;
  for (std::size_t v = 0; v < n; ++v) {
    if (terminal_[v] == 0) continue;
    tree_[v] = terminal_[v] > 0 ? 0 : 1;
    parent_[v] = kTerminal;
    dist_[v] = 1;
    active_[v] = 1;
    queue_.push_back(static_cast<int>(v));
  }
  grow_and_augment();
  label_cut();
  return flow_;
}

void MaxFlowGraph::grow_and_augment() {
  const auto activate = [&](int u) {
    if (active_[static_cast<std::size_t>(u)] != 0) return;
    active_[static_cast<std::size_t>(u)] = 1;
    queue_.push_back(u);
  };
  while (queue_head_ < queue_.size()) {
    const int v = queue_[queue_head_];
    const auto vi = static_cast<std::size_t>(v);
    int meeting = -1;  // arc from a source-tree node to a sink-tree node
    if (parent_[vi] != kNone) {
      const std::uint8_t t = tree_[vi];
      for (int a = begin_[vi]; a < begin_[vi + 1]; ++a) {
        // Residual capacity in the tree's direction: away from the source, towards the sink.
        const double c = t == 0 ? cap_[static_cast<std::size_t>(a)] : cap_[sis(a)];
        if (c == 0) continue;
        const int u = head_[static_cast<std::size_t>(a)];
        const auto ui = static_cast<std::size_t>(u);
        if (parent_[ui] == kNone) {
          tree_[ui] = t;
          parent_[ui] = sister_[static_cast<std::size_t>(a)];
          time_[ui] = time_[vi];
          dist_[ui] = dist_[vi] + 1;
          activate(u);
        } else if (tree_[ui] != t) {
          meeting = t == 0 ? a : sister_[static_cast<std::size_t>(a)];
          break;
        } else if (time_[ui] <= time_[vi] && dist_[ui] > dist_[vi] + 1) {
          parent_[ui] = sister_[static_cast<std::size_t>(a)];  // a shorter path to the terminal
          time_[ui] = time_[vi];
          dist_[ui] = dist_[vi] + 1;
        }
      }
    }
    if (meeting < 0) {
      active_[vi] = 0;
      ++queue_head_;
      if (queue_head_ > 4096 && 2 * queue_head_ > queue_.size()) {
        queue_.erase(queue_.begin(), queue_.begin() + static_cast<std::ptrdiff_t>(queue_head_));
        queue_head_ = 0;
      }
      continue;
    }
    // v stays at the queue front: it is scanned again once the trees are repaired.
    augment(meeting);
    ++clock_;
    while (!orphans_.empty()) {
      const int o = orphans_.back();
      orphans_.pop_back();
      adopt(o);
    }
  }
}

void MaxFlowGraph::augment(int arc_st) {
  const auto as = static_cast<std::size_t>(arc_st);
  const int x = head_[sis(arc_st)];  // source-tree end
  const int y = head_[as];      // sink-tree end
  double b = cap_[as];
  int v = x;
  for (; parent_[static_cast<std::size_t>(v)] != kTerminal;
       v = head_[static_cast<std::size_t>(parent_[static_cast<std::size_t>(v)])]) {
    b = std::min(b, cap_[sis(parent_[static_cast<std::size_t>(v)])]);
  }
  b = std::min(b, terminal_[static_cast<std::size_t>(v)]);
  for (v = y; parent_[static_cast<std::size_t>(v)] != kTerminal;
       v = head_[static_cast<std::size_t>(parent_[static_cast<std::size_t>(v)])]) {
    b = std::min(b, cap_[static_cast<std::size_t>(parent_[static_cast<std::size_t>(v)])]);
  }
  b = std::min(b, -terminal_[static_cast<std::size_t>(v)]);
  assert(b > 0);

  cap_[as] -= b;
  cap_[sis(arc_st)] += b;
  // Source tree: flow runs parent → child along the sister of each parent arc.
  for (v = x;;) {
    const auto vi = static_cast<std::size_t>(v);
    const int a = parent_[vi];
    if (a == kTerminal) {
      terminal_[vi] -= b;
      if (terminal_[vi] == 0) {
        parent_[vi] = kOrphan;
        orphans_.push_back(v);
      }
      break;
    }
    const auto ai = static_cast<std::size_t>(a);
    cap_[sis(a)] -= b;
    cap_[ai] += b;
    v = head_[ai];
    if (cap_[sis(a)] == 0) {
      parent_[vi] = kOrphan;
      orphans_.push_back(static_cast<int>(vi));
    }
  }
  // Sink tree: flow runs child → parent along each parent arc.
  for (v = y;;) {
    const auto vi = static_cast<std::size_t>(v);
    const int a = parent_[vi];
    if (a == kTerminal) {
      terminal_[vi] += b;
      if (terminal_[vi] == 0) {
        parent_[vi] = kOrphan;
        orphans_.push_back(v);
      }
      break;
    }
    const auto ai = static_cast<std::size_t>(a);
    cap_[ai] -= b;
    cap_[sis(a)] += b;
    v = head_[ai];
    if (cap_[ai] == 0) {
      parent_[vi] = kOrphan;
      orphans_.push_back(static_cast<int>(vi));
    }
  }
  flow_ += b;
}

void MaxFlowGraph::adopt(int v) {
  const auto vi = static_cast<std::size_t>(v);
  const std::uint8_t t = tree_[vi];
  int best_arc = -1;
  int best_dist = INT_MAX;
  for (int a = begin_[vi]; a < begin_[vi + 1]; ++a) {
    // A new parent u must still carry flow to v (source tree) or take it from v (sink tree).
    const double c = t == 0 ? cap_[sis(a)] : cap_[static_cast<std::size_t>(a)];
    if (c == 0) continue;
    const int u = head_[static_cast<std::size_t>(a)];
    if (parent_[static_cast<std::size_t>(u)] == kNone || tree_[static_cast<std::size_t>(u)] != t) continue;
    // Distance of u to its root, or INT_MAX when u hangs below an orphan.
    int d = 0;
    for (int w = u;;) {
      const auto wi = static_cast<std::size_t>(w);
      if (time_[wi] == clock_) {
        d += dist_[wi];
        break;
      }
      const int p = parent_[wi];
      ++d;
      if (p == kTerminal) {
        time_[wi] = clock_;
        dist_[wi] = 1;
        break;
      }
      if (p == kOrphan) {
        d = INT_MAX;
        break;
      }
      w = head_[static_cast<std::size_t>(p)];
    }
    if (d == INT_MAX) continue;
    if (d + 1 < best_dist) {
      best_dist = d + 1;
      best_arc = a;
    }
    for (int w = u; time_[static_cast<std::size_t>(w)] != clock_;
         w = head_[static_cast<std::size_t>(parent_[static_cast<std::size_t>(w)])]) {
      time_[static_cast<std::size_t>(w)] = clock_;
      dist_[static_cast<std::size_t>(w)] = d--;
    }
  }
  if (best_arc >= 0) {
    parent_[vi] = best_arc;
    time_[vi] = clock_;
    dist_[vi] = best_dist;
    return;
  }
  // No valid parent: v leaves its tree; its neighbours that could reach it again become active,
  // and its children become orphans.
  for (int a = begin_[vi]; a < begin_[vi + 1]; ++a) {
    const int u = head_[static_cast<std::size_t>(a)];
    const auto ui = static_cast<std::size_t>(u);
    const int pu = parent_[ui];
    if (pu == kNone || tree_[ui] != t) continue;
    const double c = t == 0 ? cap_[sis(a)] : cap_[static_cast<std::size_t>(a)];
    if (c != 0 && active_[ui] == 0) {
      active_[ui] = 1;
      queue_.push_back(u);
    }
    if (pu >= 0 && head_[static_cast<std::size_t>(pu)] == v) {
      parent_[ui] = kOrphan;
      orphans_.push_back(u);
    }
  }
  parent_[vi] = kNone;
  time_[vi] = 0;
}

void MaxFlowGraph::label_cut() {
  // Sink side = the nodes that can still reach the sink in the residual graph. Residuals up to
  // `saturated_below_` count as saturated: what an exact tie between two cuts leaves on an arc when
  // the two cut values were summed in different orders (e.g. a flat region, where the contracted
  // and the uncontracted GrabCut graph would otherwise split a tie differently).
  const std::size_t n = terminal_.size();
  sink_side_.assign(n, 0);
  std::vector<int> stack;
  for (std::size_t v = 0; v < n; ++v) {
    if (terminal_[v] < -saturated_below_) {
      sink_side_[v] = 1;
      stack.push_back(static_cast<int>(v));
    }
  }
  while (!stack.empty()) {
    const auto x = static_cast<std::size_t>(stack.back());
    stack.pop_back();
    for (int a = begin_[x]; a < begin_[x + 1]; ++a) {
      const auto u = static_cast<std::size_t>(head_[static_cast<std::size_t>(a)]);
      if (sink_side_[u] == 0 && cap_[sis(a)] > saturated_below_) {  // residual u → x
        sink_side_[u] = 1;
        stack.push_back(static_cast<int>(u));
      }
    }
  }
}

}  // namespace snow::detail
