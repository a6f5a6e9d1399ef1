// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// Cluster extraction from an exact MST with the multiway rule (reference/hdbscan.md §2): all
// MST edges of exactly equal weight are merged at once, so the hierarchy is the same for every
// MST. Condensing, stability and selection then follow contrib `hdbscan` 0.8.x (§1, steps 6-10),
// with explicit stacks instead of recursion.
#include <algorithm>
#include <bit>
#include <cstdint>
#include <cmath>
#include <limits>
#include <numeric>

#include "detail/hdbscan.hpp"
#include "snow/error.hpp"

namespace snow::detail {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr std::uint32_t kNone = kNoIndex;

// Multiway single-linkage hierarchy. Node ids 0..n-1 are the points; internal node j has id
// n + j, children children[child_begin[j] .. child_begin[j + 1]).
struct Hierarchy {
  std::vector<double> weight;
  std::vector<std::uint32_t> size;
  std::vector<std::uint32_t> child_begin{0};
  std::vector<std::uint32_t> children;
};

class PlainUnionFind {
 public:
  explicit PlainUnionFind(std::size_t n) : parent_(n) {
    std::iota(parent_.begin(), parent_.end(), std::uint32_t{0});
  }
  std::uint32_t find(std::uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  void unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a != b) parent_[std::max(a, b)] = std::min(a, b);
  }

 private:
  std::vector<std::uint32_t> parent_;
};

// Sorts by (weight, a, b). Weights are non-negative, so their bit patterns order like the
// values: a stable LSD radix sort on the 64 weight bits (11-bit digits, passes whose digit is
// the same for every edge skipped), then each run of equal weights by (a, b).
void sort_edges(std::vector<MstEdge>& mst) {
  constexpr int kDigitBits = 11;
  constexpr std::size_t kBuckets = std::size_t{1} << kDigitBits;
  const std::size_t m = mst.size();
  std::vector<MstEdge> tmp(m);
  std::vector<std::uint32_t> count(kBuckets);
  for (int shift = 0; shift < 64; shift += kDigitBits) {
    std::fill(count.begin(), count.end(), 0U);
    for (const MstEdge& e : mst) {
      ++count[(std::bit_cast<std::uint64_t>(e.weight) >> shift) & (kBuckets - 1)];
    }
    if (std::find(count.begin(), count.end(), static_cast<std::uint32_t>(m)) != count.end()) {
      continue;  // one bucket holds everything: this pass would not move anything
    }
    std::uint32_t sum = 0;
    for (std::uint32_t& c : count) {
      const std::uint32_t c0 = c;
      c = sum;
      sum += c0;
    }
    for (const MstEdge& e : mst) {
      tmp[count[(std::bit_cast<std::uint64_t>(e.weight) >> shift) & (kBuckets - 1)]++] = e;
    }
    mst.swap(tmp);
  }
  const auto by_ends = [](const MstEdge& x, const MstEdge& y) {
    return x.a != y.a ? x.a < y.a : x.b < y.b;
  };
  for (std::size_t g = 0; g < m;) {
    std::size_t g_end = g + 1;
    while (g_end < m && mst[g_end].weight == mst[g].weight) ++g_end;
    if (g_end - g > 1) std::sort(mst.begin() + static_cast<std::ptrdiff_t>(g),
                                 mst.begin() + static_cast<std::ptrdiff_t>(g_end), by_ends);
    g = g_end;
  }
}

Hierarchy build_multiway_hierarchy(std::size_t n, std::vector<MstEdge>& mst) {
  sort_edges(mst);
  Hierarchy h;
  PlainUnionFind uf(n);
  std::vector<std::uint32_t> top(n);  // union-find root -> current hierarchy node
  std::iota(top.begin(), top.end(), std::uint32_t{0});
  std::vector<std::uint32_t> slot(n, kNone);  // new root -> index into this group's new nodes
  std::vector<std::uint8_t> involved_mark(n, 0);
  std::vector<std::uint32_t> involved;
  std::vector<std::pair<std::uint32_t, std::uint32_t>> pairs;
  std::vector<std::uint32_t> group_roots;
  std::vector<std::uint32_t> counts;
  const auto node_size = [&](std::uint32_t node) -> std::uint32_t {
    return node < n ? 1U : h.size[node - n];
  };

  h.weight.reserve(mst.size());
  h.size.reserve(mst.size());
  h.child_begin.reserve(mst.size() + 1);
  h.children.reserve(2 * mst.size());
  std::vector<std::uint32_t> offset;
  std::size_t g = 0;
  while (g < mst.size()) {
    std::size_t g_end = g + 1;
    while (g_end < mst.size() && mst[g_end].weight == mst[g].weight) ++g_end;
    const double w = mst[g].weight;
    if (g_end == g + 1) {  // a single edge (most groups): one node with two children
      const std::uint32_t ra = uf.find(mst[g].a);
      const std::uint32_t rb = uf.find(mst[g].b);
      SNOW_CHECK(ra != rb, "MST edges contain a cycle");
      const auto node = static_cast<std::uint32_t>(n + h.weight.size());
      h.children.push_back(top[ra]);
      h.children.push_back(top[rb]);
      h.weight.push_back(w);
      h.size.push_back(node_size(top[ra]) + node_size(top[rb]));
      h.child_begin.push_back(static_cast<std::uint32_t>(h.children.size()));
      uf.unite(ra, rb);
      top[uf.find(ra)] = node;
      g = g_end;
      continue;
    }
    involved.clear();
    pairs.clear();
    for (std::size_t e = g; e < g_end; ++e) {
      const std::uint32_t ra = uf.find(mst[e].a);
      const std::uint32_t rb = uf.find(mst[e].b);
      SNOW_CHECK(ra != rb, "MST edges contain a cycle");
      for (std::uint32_t r : {ra, rb}) {
        if (!involved_mark[r]) {
          involved_mark[r] = 1;
          involved.push_back(r);
        }
      }
      pairs.emplace_back(ra, rb);
    }
    for (const auto& [ra, rb] : pairs) uf.unite(ra, rb);
    // One new node per merged component, in order of first appearance.
    group_roots.clear();
    counts.clear();
    for (std::uint32_t r : involved) {
      const std::uint32_t root = uf.find(r);
      if (slot[root] == kNone) {
        slot[root] = static_cast<std::uint32_t>(group_roots.size());
        group_roots.push_back(root);
        counts.push_back(0);
      }
      ++counts[slot[root]];
    }
    const std::size_t first_child = h.children.size();
    offset.resize(group_roots.size());
    std::size_t acc = first_child;
    for (std::size_t s = 0; s < group_roots.size(); ++s) {
      offset[s] = static_cast<std::uint32_t>(acc);
      acc += counts[s];
    }
    h.children.resize(acc);
    for (std::uint32_t r : involved) {
      const std::uint32_t s = slot[uf.find(r)];
      h.children[offset[s]++] = top[r];
    }
    for (std::size_t s = 0; s < group_roots.size(); ++s) {
      const auto node = static_cast<std::uint32_t>(n + h.weight.size());
      const std::uint32_t begin = h.child_begin.back();
      const std::uint32_t end = begin + counts[s];
      std::uint32_t size = 0;
      for (std::uint32_t c = begin; c < end; ++c) size += node_size(h.children[c]);
      h.weight.push_back(w);
      h.size.push_back(size);
      h.child_begin.push_back(end);
      top[group_roots[s]] = node;
      slot[group_roots[s]] = kNone;
    }
    for (std::uint32_t r : involved) involved_mark[r] = 0;
    g = g_end;
  }
  return h;
}

// The condensed tree, stored per cluster and per point instead of as rows.
struct CondensedTree {
  std::vector<std::uint32_t> parent;  // cluster -> parent cluster (kNone for the root, 0)
  std::vector<double> birth;          // lambda at which the cluster appears (root: 0)
  std::vector<std::uint32_t> size;
  std::vector<double> stability;      // sum over own rows of (lambda - birth) * child_size
  std::vector<double> max_lambda;     // largest lambda among own rows (0 if none)
  std::vector<std::uint32_t> point_cluster;  // cluster the point falls out of
  std::vector<double> point_lambda;          // lambda at which it falls out
};

CondensedTree condense(std::size_t n, const Hierarchy& h, std::size_t min_cluster_size) {
  CondensedTree t;
  t.point_cluster.assign(n, 0);
  t.point_lambda.assign(n, 0.0);
  const auto node_size = [&](std::uint32_t node) -> std::size_t {
    return node < n ? 1U : h.size[node - n];
  };
  const auto new_cluster = [&](std::uint32_t parent, double birth, std::size_t size) {
    t.parent.push_back(parent);
    t.birth.push_back(birth);
    t.size.push_back(static_cast<std::uint32_t>(size));
    t.stability.push_back(0.0);
    t.max_lambda.push_back(0.0);
    return static_cast<std::uint32_t>(t.parent.size() - 1);
  };
  const auto add_row = [&](std::uint32_t cluster, double lambda, std::size_t child_size) {
    t.stability[cluster] += (lambda - t.birth[cluster]) * static_cast<double>(child_size);
    t.max_lambda[cluster] = std::max(t.max_lambda[cluster], lambda);
  };
  const auto root = static_cast<std::uint32_t>(n + h.weight.size() - 1);
  new_cluster(kNone, 0.0, n);

  std::vector<std::pair<std::uint32_t, std::uint32_t>> stack{{root, 0U}};  // (node, cluster)
  std::vector<std::uint32_t> shed;
  while (!stack.empty()) {
    const auto [node, cluster] = stack.back();
    stack.pop_back();
    if (node < n) {  // only reachable for a 1-point root
      t.point_cluster[node] = cluster;
      add_row(cluster, kInf, 1);
      t.point_lambda[node] = kInf;
      continue;
    }
    const std::size_t j = node - n;
    const double w = h.weight[j];
    const double lambda = w > 0.0 ? 1.0 / w : kInf;
    std::size_t big = 0;
    for (std::uint32_t c = h.child_begin[j]; c < h.child_begin[j + 1]; ++c) {
      if (node_size(h.children[c]) >= min_cluster_size) ++big;
    }
    for (std::uint32_t c = h.child_begin[j]; c < h.child_begin[j + 1]; ++c) {
      const std::uint32_t child = h.children[c];
      const std::size_t size = node_size(child);
      if (size >= min_cluster_size) {
        if (big >= 2) {
          const std::uint32_t k = new_cluster(cluster, lambda, size);
          add_row(cluster, lambda, size);
          stack.emplace_back(child, k);
        } else {
          stack.emplace_back(child, cluster);
        }
        continue;
      }
      // A runt: all its points leave the cluster at this lambda.
      shed.assign(1, child);
      while (!shed.empty()) {
        const std::uint32_t s = shed.back();
        shed.pop_back();
        if (s < n) {
          t.point_cluster[s] = cluster;
          t.point_lambda[s] = lambda;
          add_row(cluster, lambda, 1);
        } else {
          const std::size_t js = s - n;
          for (std::uint32_t cc = h.child_begin[js]; cc < h.child_begin[js + 1]; ++cc) {
            shed.push_back(h.children[cc]);
          }
        }
      }
    }
  }
  return t;
}

struct Selection {
  std::vector<std::uint8_t> selected;
};

// Nearest ancestor born above epsilon (contrib `traverse_upwards`).
std::uint32_t traverse_upwards(const CondensedTree& t, double epsilon, std::uint32_t leaf,
                               bool allow_single_cluster) {
  for (;;) {
    const std::uint32_t parent = t.parent[leaf];
    if (parent == 0) return allow_single_cluster ? 0U : leaf;
    if (1.0 / t.birth[parent] > epsilon) return parent;
    leaf = parent;
  }
}

std::vector<std::uint8_t> epsilon_search(const CondensedTree& t,
                                         const std::vector<std::uint32_t>& candidates,
                                         double epsilon, bool allow_single_cluster) {
  std::vector<std::uint8_t> selected(t.parent.size(), 0);
  for (std::uint32_t c : candidates) {
    if (1.0 / t.birth[c] < epsilon) {
      selected[traverse_upwards(t, epsilon, c, allow_single_cluster)] = 1;
    } else {
      selected[c] = 1;
    }
  }
  return selected;
}

std::vector<std::uint8_t> select_clusters(std::size_t n, const CondensedTree& t,
                                          const HdbscanConfig& config) {
  const std::size_t k = t.parent.size();
  std::vector<std::vector<std::uint32_t>> kids(k);
  for (std::uint32_t c = 1; c < k; ++c) kids[t.parent[c]].push_back(c);
  const double epsilon = config.cluster_selection_epsilon_m;
  std::vector<std::uint8_t> selected(k, 0);

  if (config.selection == ClusterSelection::kEom) {
    const std::size_t max_size = config.max_cluster_size == 0 ? n + 1 : config.max_cluster_size;
    std::vector<double> stability = t.stability;
    std::vector<std::uint8_t> keep(k, 0);
    const std::uint32_t last = config.allow_single_cluster ? 0U : 1U;
    for (std::uint32_t c = static_cast<std::uint32_t>(k); c-- > last;) {
      double sum = 0.0;
      for (std::uint32_t child : kids[c]) sum += stability[child];
      // contrib keeps this sum in a C float.
      const auto subtree = static_cast<double>(static_cast<float>(sum));
      std::size_t size = t.size[c];
      if (c == 0) {  // contrib sizes the root by its child clusters
        size = 0;
        for (std::uint32_t child : kids[c]) size += t.size[child];
      }
      if (subtree > stability[c] || size > max_size) {
        stability[c] = subtree;
      } else {
        keep[c] = 1;
      }
    }
    // A kept cluster deselects all its descendants: the selection is the set of kept clusters
    // without a kept ancestor. Ids are topological (parent < child).
    std::vector<std::uint8_t> covered(k, 0);
    for (std::uint32_t c = 0; c < k; ++c) {
      const bool above = c != 0 && (covered[t.parent[c]] != 0);
      selected[c] = (keep[c] != 0 && !above) ? 1 : 0;
      covered[c] = (above || keep[c] != 0) ? 1 : 0;
    }
    if (epsilon != 0.0 && k > 1) {
      std::vector<std::uint32_t> eom;
      for (std::uint32_t c = 0; c < k; ++c) {
        if (selected[c]) eom.push_back(c);
      }
      if (!(eom.size() == 1 && eom[0] == 0)) {
        selected = epsilon_search(t, eom, epsilon, config.allow_single_cluster);
      }
    }
  } else {
    std::vector<std::uint32_t> leaves;
    for (std::uint32_t c = 1; c < k; ++c) {
      if (kids[c].empty()) leaves.push_back(c);
    }
    if (epsilon != 0.0) {
      selected = epsilon_search(t, leaves, epsilon, config.allow_single_cluster);
    } else {
      for (std::uint32_t c : leaves) selected[c] = 1;
    }
  }
  return selected;
}

}  // namespace

std::size_t canonicalize_labels(std::vector<int>& labels) {
  int max_label = -1;
  for (int l : labels) max_label = std::max(max_label, l);
  std::vector<int> map(static_cast<std::size_t>(max_label + 1), -1);
  int next = 0;
  for (int& l : labels) {
    if (l < 0) continue;
    int& m = map[static_cast<std::size_t>(l)];
    if (m < 0) m = next++;
    l = m;
  }
  return static_cast<std::size_t>(next);
}

Extraction extract_clusters(std::size_t n, std::vector<MstEdge> mst, const HdbscanConfig& config) {
  Extraction out;
  out.labels.assign(n, -1);
  if (config.compute_probabilities) out.probabilities.assign(n, 0.0);
  if (n < 2) return out;
  SNOW_CHECK(mst.size() == n - 1, "a spanning tree of n points has n - 1 edges");
  const Hierarchy h = build_multiway_hierarchy(n, mst);
  const CondensedTree t = condense(n, h, config.min_cluster_size);
  const std::vector<std::uint8_t> selected = select_clusters(n, t, config);
  const std::size_t k = t.parent.size();

  // Each point belongs to its nearest selected ancestor-or-self cluster.
  std::vector<std::uint32_t> owner(k, kNone);
  std::size_t num_selected = 0;
  for (std::uint32_t c = 0; c < k; ++c) {
    if (selected[c]) {
      owner[c] = c;
      ++num_selected;
    } else if (c != 0) {
      owner[c] = owner[t.parent[c]];
    }
  }
  const double epsilon = config.cluster_selection_epsilon_m;
  for (std::size_t p = 0; p < n; ++p) {
    const std::uint32_t c = owner[t.point_cluster[p]];
    if (c == kNone) continue;
    const double lambda = t.point_lambda[p];
    if (c == 0) {
      // Only the root selected (allow_single_cluster): keep the points that stay at least
      // as long as the root's last split, or that are denser than 1 / epsilon.
      if (num_selected != 1 || !config.allow_single_cluster) continue;
      const bool member = epsilon != 0.0 ? lambda >= 1.0 / epsilon : lambda >= t.max_lambda[0];
      if (!member) continue;
    }
    out.labels[p] = static_cast<int>(c);
    if (config.compute_probabilities) {
      const double max_lambda = t.max_lambda[c];
      out.probabilities[p] = (max_lambda == 0.0 || !std::isfinite(lambda))
                                 ? 1.0
                                 : std::min(lambda, max_lambda) / max_lambda;
    }
  }
  out.num_clusters = canonicalize_labels(out.labels);
  return out;
}

}  // namespace snow::detail
