// SPDX-License-Identifier: MIT
// SPDX-FileCopyrightText: libsnow developers
// KD-tree, core distances and the exact Borůvka MST of the mutual reachability graph.
//
// Exactness: every pruning test below is conservative in floating point. A box distance is
// computed with the same operation order as a point distance, and IEEE rounding is monotone, so
// the squared box distance never exceeds the squared distance of any point in the box. Bounds on
// squared distances use the next double above bound^2, so "pruned" implies sqrt(d2) >= bound.
#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <numeric>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "detail/hdbscan.hpp"
#include "snow/error.hpp"

namespace snow::detail {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxStack = 128;
constexpr std::size_t kMaxLeafSize = 64;

// `a > b ? a : b` compiles to one maxsd; no branches in the box tests.
[[gnu::always_inline]] inline double max2(double a, double b) { return a > b ? a : b; }

// Per axis max(lo - p, p - hi, 0), which equals the branchy gap exactly.
[[gnu::always_inline]] inline double box_squared_distance(const KdTree::Node& node,
                                                          const Point3& p) {
  const double dx = max2(max2(node.lo[0] - p.x, p.x - node.hi[0]), 0.0);
  const double dy = max2(max2(node.lo[1] - p.y, p.y - node.hi[1]), 0.0);
  const double dz = max2(max2(node.lo[2] - p.z, p.z - node.hi[2]), 0.0);
  return dx * dx + dy * dy + dz * dz;
}

// box_squared_distance for m points given as coordinate arrays. GCC does not vectorise the
// scalar form (the max is a branch to it), so SSE2 does two points at a time: maxpd(a, b) is
// exactly `a > b ? a : b`, and the sum runs in the same order, so the values are identical.
inline void box_squared_distances(const KdTree::Node& node, const double* xs, const double* ys,
                                  const double* zs, std::size_t m, double* out) {
  std::size_t i = 0;
#if defined(__SSE2__)
  const __m128d lx = _mm_set1_pd(node.lo[0]);
  const __m128d ly = _mm_set1_pd(node.lo[1]);
  const __m128d lz = _mm_set1_pd(node.lo[2]);
  const __m128d hx = _mm_set1_pd(node.hi[0]);
  const __m128d hy = _mm_set1_pd(node.hi[1]);
  const __m128d hz = _mm_set1_pd(node.hi[2]);
  const __m128d zero = _mm_setzero_pd();
  for (; i + 2 <= m; i += 2) {
    const __m128d x = _mm_loadu_pd(xs + i);
    const __m128d y = _mm_loadu_pd(ys + i);
    const __m128d z = _mm_loadu_pd(zs + i);
    const __m128d dx = _mm_max_pd(_mm_max_pd(_mm_sub_pd(lx, x), _mm_sub_pd(x, hx)), zero);
    const __m128d dy = _mm_max_pd(_mm_max_pd(_mm_sub_pd(ly, y), _mm_sub_pd(y, hy)), zero);
    const __m128d dz = _mm_max_pd(_mm_max_pd(_mm_sub_pd(lz, z), _mm_sub_pd(z, hz)), zero);
    _mm_storeu_pd(out + i, _mm_add_pd(_mm_add_pd(_mm_mul_pd(dx, dx), _mm_mul_pd(dy, dy)),
                                      _mm_mul_pd(dz, dz)));
  }
#endif
  for (; i < m; ++i) {
    const double dx = max2(max2(node.lo[0] - xs[i], xs[i] - node.hi[0]), 0.0);
    const double dy = max2(max2(node.lo[1] - ys[i], ys[i] - node.hi[1]), 0.0);
    const double dz = max2(max2(node.lo[2] - zs[i], zs[i] - node.hi[2]), 0.0);
    out[i] = dx * dx + dy * dy + dz * dz;
  }
}

// Squared distance between two boxes; never above the squared distance of two of their points
// (same monotonicity argument as above).
[[gnu::always_inline]] inline double box_box_squared_distance(const KdTree::Node& a,
                                                              const KdTree::Node& b) {
  const double gx = max2(max2(b.lo[0] - a.hi[0], a.lo[0] - b.hi[0]), 0.0);
  const double gy = max2(max2(b.lo[1] - a.hi[1], a.lo[1] - b.hi[1]), 0.0);
  const double gz = max2(max2(b.lo[2] - a.hi[2], a.lo[2] - b.hi[2]), 0.0);
  return gx * gx + gy * gy + gz * gz;
}

// The two children of a node in visiting order: the nearer (by lower-bound distance) first; a
// tie visits the left one first.
struct ChildOrder {
  std::uint32_t near;
  std::uint32_t far;
  double d_near;
  double d_far;
};
[[gnu::always_inline]] inline ChildOrder order_children(std::uint32_t left, std::uint32_t right, double dl,
                                                        double dr) {
  return dl <= dr ? ChildOrder{left, right, dl, dr} : ChildOrder{right, left, dr, dl};
}

// A lower bound on the squared distance from p (inside `node`'s box) to any point outside the
// node's subtree. Such a point lies beyond a split plane of an ancestor, hence beyond one face
// of the node's tight box: |p.x - q.x| >= |p.x - face| on that axis, which rounding preserves
// (monotone), and a computed squared distance is at least each of its rounded squared terms.
[[gnu::always_inline]] inline double point_squared_margin(const KdTree::Node& node,
                                                          const Point3& p) {
  const double gx = std::min(p.x - node.lo[0], node.hi[0] - p.x);
  const double gy = std::min(p.y - node.lo[1], node.hi[1] - p.y);
  const double gz = std::min(p.z - node.lo[2], node.hi[2] - p.z);
  const double g = std::min({gx, gy, gz});
  return g * g;
}

// The same for every point of box `inner` (a descendant of `node`, or `node` itself): the
// smallest gap between the two boxes' faces bounds each point's gap from below.
[[gnu::always_inline]] inline double box_squared_margin(const KdTree::Node& node,
                                                        const KdTree::Node& inner) {
  const double gx = std::min(inner.lo[0] - node.lo[0], node.hi[0] - inner.hi[0]);
  const double gy = std::min(inner.lo[1] - node.lo[1], node.hi[1] - inner.hi[1]);
  const double gz = std::min(inner.lo[2] - node.lo[2], node.hi[2] - inner.hi[2]);
  const double g = std::min({gx, gy, gz});
  return g * g;
}

// Smallest double s with sqrt(x) >= bound for every x >= s (bound >= 0).
double squared_bound(double bound) {
  const double b2 = bound * bound;
  if (!(b2 < kInf)) return kInf;
  return std::bit_cast<double>(std::bit_cast<std::uint64_t>(b2) + 1);  // next double up (b2 >= 0)
}

// A point with its input index, sorted in place while the tree is built (contiguous, so the
// partitioning touches memory in order).
struct TreeItem {
  double c[3];
  std::uint32_t index;
};

void build_node(KdTree& tree, std::vector<TreeItem>& items, std::uint32_t begin,
                std::uint32_t end, std::uint32_t depth, std::size_t leaf_size) {
  const auto id = static_cast<std::uint32_t>(tree.nodes.size());
  tree.nodes.emplace_back();
  KdTree::Node node;
  node.begin = begin;
  node.end = end;
  node.depth = depth;
  for (int d = 0; d < 3; ++d) {
    node.lo[d] = kInf;
    node.hi[d] = -kInf;
  }
  for (std::uint32_t i = begin; i < end; ++i) {
    for (int d = 0; d < 3; ++d) {
      node.lo[d] = std::min(node.lo[d], items[i].c[d]);
      node.hi[d] = std::max(node.hi[d], items[i].c[d]);
    }
  }
  if (end - begin > leaf_size) {
    int dim = 0;
    for (int d = 1; d < 3; ++d) {
      if (node.hi[d] - node.lo[d] > node.hi[dim] - node.lo[dim]) dim = d;
    }
    const std::uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(items.begin() + begin, items.begin() + mid, items.begin() + end,
                     [dim](const TreeItem& a, const TreeItem& b) {
                       return a.c[dim] < b.c[dim] || (a.c[dim] == b.c[dim] && a.index < b.index);
                     });
    build_node(tree, items, begin, mid, depth + 1, leaf_size);
    node.right = static_cast<std::uint32_t>(tree.nodes.size());
    build_node(tree, items, mid, end, depth + 1, leaf_size);
  }
  tree.nodes[id] = node;
}

template <typename Body>
void for_each_point(std::size_t n, std::size_t threads, const Body& body) {
  if (threads <= 1 || n < 2048) {
    body(std::size_t{0}, n);
    return;
  }
  tbb::task_arena arena(static_cast<int>(threads));
  arena.execute([&] {
    tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, 512),
                      [&](const tbb::blocked_range<std::size_t>& r) { body(r.begin(), r.end()); });
  });
}

// k nearest neighbours of every point of one leaf, in one traversal: the leaf's own points
// first (tight initial bounds), then the other nodes, pruned by box-to-box distance against the
// largest current k-th distance. Rows of `dist2`/`ids` are the leaf's points in order.
void knn_leaf(const KdTree& tree, std::uint32_t leaf_id, std::size_t k, double* dist2,
              std::uint32_t* ids) {
  const KdTree::Node& leaf = tree.nodes[leaf_id];
  const std::uint32_t na = leaf.end - leaf.begin;
  std::fill(dist2, dist2 + std::size_t{na} * k, kInf);
  std::fill(ids, ids + std::size_t{na} * k, kNoIndex);
  // Rows fill from the front: `fill[i]` entries are set, the rest are +inf, so an insert
  // shifts only real entries (the result is the same sorted row).
  std::uint32_t fill[kMaxLeafSize] = {};
  const auto insert = [k](double* d, std::uint32_t* id, std::uint32_t& filled, double d2,
                          std::uint32_t j) {
    std::size_t s = filled < k ? filled++ : k - 1;
    while (s > 0 && d[s - 1] > d2) {
      d[s] = d[s - 1];
      id[s] = id[s - 1];
      --s;
    }
    d[s] = d2;
    id[s] = j;
  };
  const auto scan = [&](const KdTree::Node& node, bool own) {
    // Each query point's box distance to the node, for the whole leaf in one vectorisable
    // loop (the same operations as box_squared_distance).
    double box_d2[kMaxLeafSize];
    if (own) {
      std::fill(box_d2, box_d2 + na, 0.0);
    } else {
      box_squared_distances(node, tree.xs.data() + leaf.begin, tree.ys.data() + leaf.begin,
                            tree.zs.data() + leaf.begin, na, box_d2);
    }
    for (std::uint32_t i = 0; i < na; ++i) {
      const Point3& q = tree.points[leaf.begin + i];
      double* d = dist2 + std::size_t{i} * k;
      std::uint32_t* id = ids + std::size_t{i} * k;
      const double worst0 = d[k - 1];
      if (box_d2[i] >= worst0) continue;
      // Distances first (a vectorisable loop over the leaf's coordinate arrays), then a
      // branch-free compaction of the candidates below the current k-th distance, then the
      // scalar inserts (which re-test against the shrinking k-th distance, so the row is the
      // same as with one test per point). Same operation order as squared_distance, so the
      // distances are bit-identical.
      double d2s[kMaxLeafSize];
      std::uint32_t cand[kMaxLeafSize];
      const std::uint32_t m = node.end - node.begin;
      const double* xs = tree.xs.data() + node.begin;
      const double* ys = tree.ys.data() + node.begin;
      const double* zs = tree.zs.data() + node.begin;
      for (std::uint32_t t = 0; t < m; ++t) {
        const double dx = q.x - xs[t];
        const double dy = q.y - ys[t];
        const double dz = q.z - zs[t];
        d2s[t] = dx * dx + dy * dy + dz * dz;
      }
      std::uint32_t nc = 0;
      for (std::uint32_t t = 0; t < m; ++t) {
        cand[nc] = t;
        nc += d2s[t] < worst0 ? 1U : 0U;
      }
      for (std::uint32_t c = 0; c < nc; ++c) {
        const std::uint32_t t = cand[c];
        if (d2s[t] < d[k - 1]) insert(d, id, fill[i], d2s[t], node.begin + t);
      }
    }
  };
  const auto worst = [&] {
    double w = 0;
    for (std::uint32_t i = 0; i < na; ++i) w = std::max(w, dist2[std::size_t{i} * k + k - 1]);
    return w;
  };
  scan(leaf, true);
  double bound = worst();
  std::uint32_t stack_node[kMaxStack];
  double stack_d2[kMaxStack];
  int top = 0;
  std::uint32_t node_id = 0;
  for (;;) {
    const KdTree::Node& node = tree.nodes[node_id];
    bool descended = false;
    if (node.right == 0) {
      if (node_id != leaf_id) {
        scan(node, false);
        bound = worst();
      }
    } else {
      const std::uint32_t left = node_id + 1;
      const std::uint32_t right = node.right;
      const ChildOrder o = order_children(left, right, box_box_squared_distance(tree.nodes[left], leaf),
                                          box_box_squared_distance(tree.nodes[right], leaf));
      if (o.d_far < bound) {
        stack_node[top] = o.far;
        stack_d2[top] = o.d_far;
        ++top;
      }
      if (o.d_near < bound) {
        node_id = o.near;
        descended = true;
      }
    }
    if (descended) continue;
    bool found = false;
    while (top > 0) {
      --top;
      if (stack_d2[top] < bound) {
        node_id = stack_node[top];
        found = true;
        break;
      }
    }
    if (!found) return;
  }
}

class UnionFind {
 public:
  explicit UnionFind(std::size_t n) : parent_(n), size_(n, 1) {
    std::iota(parent_.begin(), parent_.end(), std::uint32_t{0});
  }
  std::uint32_t find(std::uint32_t x) {
    while (parent_[x] != x) {
      parent_[x] = parent_[parent_[x]];
      x = parent_[x];
    }
    return x;
  }
  bool unite(std::uint32_t a, std::uint32_t b) {
    a = find(a);
    b = find(b);
    if (a == b) return false;
    if (size_[a] < size_[b]) std::swap(a, b);
    parent_[b] = a;
    size_[a] += size_[b];
    return true;
  }

 private:
  std::vector<std::uint32_t> parent_;
  std::vector<std::uint32_t> size_;
};

std::uint64_t to_bits(double w) { return std::bit_cast<std::uint64_t>(w); }
double from_bits(std::uint64_t b) { return std::bit_cast<double>(b); }

// Lowers an atomic non-negative double (stored as bits: the order of non-negative doubles is
// the order of their bit patterns).
void atomic_min(std::atomic<std::uint64_t>& a, double w) {
  const std::uint64_t bits = to_bits(w);
  std::uint64_t cur = a.load(std::memory_order_relaxed);
  while (bits < cur && !a.compare_exchange_weak(cur, bits, std::memory_order_relaxed)) {
  }
}

// The Borůvka nearest-other-component search, shared by single-point and whole-leaf queries.
// It runs bottom-up: from the query's own leaf to the root, each sibling subtree is searched
// top-down (nearer child first), and the walk stops at the first ancestor whose box keeps every
// point outside it at least the bound away. Near answers then cost a few levels instead of a
// descent from the root. Subtrees wholly in component `c`, or whose smallest core distance
// reaches the bound, are skipped.
//   bound, bound2  the current pruning bound and its squared form; `scan` and `after_sibling`
//                  may lower them during the walk (read through the references)
//   node_d2(node)  squared distance from the query (point or box) to a node's box
//   margin2(node)  squared distance from the query to the outside of a node's box
//   scan(leaf)     visits the points of a leaf
//   live()         false once no edge lighter than the bound can exist (the query's core)
//   after_sibling  runs after each sibling subtree (e.g. to take a bound other threads lowered)
template <class NodeD2, class Margin2, class Scan, class Live, class AfterSibling>
[[gnu::always_inline]] inline void search_other_components(
    const KdTree& tree, const std::vector<std::uint32_t>& parent, const std::vector<std::uint32_t>& node_comp,
    const std::vector<double>& node_min_core, std::uint32_t c, std::uint32_t leaf_id, const double& bound,
    const double& bound2, NodeD2&& node_d2, Margin2&& margin2, Scan&& scan, Live&& live,
    AfterSibling&& after_sibling) {
  std::uint32_t stack_node[kMaxStack];
  double stack_d2[kMaxStack];
  const auto descend = [&](std::uint32_t start, double start_d2) {
    int top = 0;
    stack_node[top] = start;
    stack_d2[top] = start_d2;
    ++top;
    while (top > 0 && live()) {
      --top;
      if (stack_d2[top] >= bound2) continue;
      std::uint32_t node_id = stack_node[top];
      for (;;) {
        const KdTree::Node& node = tree.nodes[node_id];
        if (node.right == 0) {
          scan(node);
          break;
        }
        const std::uint32_t left = node_id + 1;
        const std::uint32_t right = node.right;
        const bool left_ok = node_comp[left] != c && node_min_core[left] < bound;
        const bool right_ok = node_comp[right] != c && node_min_core[right] < bound;
        const ChildOrder o = order_children(left, right, left_ok ? node_d2(tree.nodes[left]) : kInf,
                                            right_ok ? node_d2(tree.nodes[right]) : kInf);
        if (o.d_far < bound2) {
          stack_node[top] = o.far;
          stack_d2[top] = o.d_far;
          ++top;
        }
        if (o.d_near >= bound2) break;
        node_id = o.near;
      }
    }
  };
  if (node_comp[leaf_id] != c) scan(tree.nodes[leaf_id]);
  std::uint32_t cur = leaf_id;
  while (cur != 0 && live()) {
    if (margin2(tree.nodes[cur]) >= bound2) break;
    const std::uint32_t par = parent[cur];
    const std::uint32_t sib = cur == par + 1 ? tree.nodes[par].right : par + 1;
    if (node_comp[sib] != c && node_min_core[sib] < bound) {
      const double d2 = node_d2(tree.nodes[sib]);
      if (d2 < bound2) descend(sib, d2);
    }
    after_sibling();
    cur = par;
  }
}

}  // namespace

KdTree build_kdtree(std::span<const Point3> points, std::size_t leaf_size) {
  KdTree tree;
  const std::size_t n = points.size();
  if (n == 0) return tree;
  std::vector<TreeItem> items(n);
  for (std::size_t i = 0; i < n; ++i) {
    items[i] = {{points[i].x, points[i].y, points[i].z}, static_cast<std::uint32_t>(i)};
  }
  tree.nodes.reserve(4 * (n / std::max<std::size_t>(leaf_size, 1) + 1));
  build_node(tree, items, 0, static_cast<std::uint32_t>(n), 0, std::max<std::size_t>(leaf_size, 1));
  tree.points.resize(n);
  tree.index.resize(n);
  tree.xs.resize(n);
  tree.ys.resize(n);
  tree.zs.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    tree.points[i] = {items[i].c[0], items[i].c[1], items[i].c[2]};
    tree.index[i] = items[i].index;
    tree.xs[i] = items[i].c[0];
    tree.ys[i] = items[i].c[1];
    tree.zs[i] = items[i].c[2];
  }
  return tree;
}

CoreDistances core_distances(const KdTree& tree, std::size_t min_samples, std::size_t threads) {
  const std::size_t n = tree.size();
  const std::size_t k = min_samples + 1;
  CoreDistances out;
  out.core.assign(n, 0.0);
  out.seed.assign(n, kNoIndex);
  if (n == 0) return out;
  SNOW_CHECK(k <= n, "min_samples must be below the number of points");
  out.k = k;
  out.neighbours.assign(n * k, kNoIndex);
  std::vector<std::uint32_t>& neighbours = out.neighbours;
  std::vector<std::uint32_t> leaves;
  for (std::uint32_t i = 0; i < tree.nodes.size(); ++i) {
    if (tree.nodes[i].right == 0) leaves.push_back(i);
  }
  for_each_point(leaves.size(), threads, [&](std::size_t begin, std::size_t end) {
    std::vector<double> d2;
    for (std::size_t l = begin; l < end; ++l) {
      const KdTree::Node& leaf = tree.nodes[leaves[l]];
      d2.resize(std::size_t{leaf.end - leaf.begin} * k);
      knn_leaf(tree, leaves[l], k, d2.data(), neighbours.data() + std::size_t{leaf.begin} * k);
      for (std::uint32_t i = leaf.begin; i < leaf.end; ++i) {
        out.core[i] = std::sqrt(d2[std::size_t{i - leaf.begin} * k + k - 1]);
      }
    }
  });
  // First Borůvka round: any edge at p weighs at least core(p), and a k-NN neighbour q with
  // core(q) <= core(p) attains it (d(p, q) <= core(p)).
  for_each_point(n, threads, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const std::uint32_t* nb = neighbours.data() + i * k;
      for (std::size_t j = 0; j < k; ++j) {
        if (nb[j] != i && out.core[nb[j]] <= out.core[i]) {
          out.seed[i] = nb[j];
          break;
        }
      }
    }
  });
  return out;
}

std::vector<MstEdge> boruvka_mst(const KdTree& tree, const CoreDistances& cd, std::size_t threads) {
  const std::size_t n = tree.size();
  std::vector<MstEdge> edges;
  if (n < 2) return edges;
  edges.reserve(n - 1);
  const std::vector<double>& core = cd.core;
  UnionFind uf(n);
  const auto add_edge = [&](std::uint32_t p, std::uint32_t q, double w) {
    if (uf.unite(p, q)) edges.push_back({tree.index[p], tree.index[q], w});
  };
  for (std::uint32_t p = 0; p < n; ++p) {
    if (cd.seed[p] != kNoIndex) add_edge(p, cd.seed[p], core[p]);
  }

  const std::size_t num_nodes = tree.nodes.size();
  for (const KdTree::Node& node : tree.nodes) {
    SNOW_CHECK(node.right != 0 || node.end - node.begin <= kMaxLeafSize, "KD-tree leaf too large");
  }
  std::vector<double> node_min_core(num_nodes);
  for (std::size_t i = num_nodes; i-- > 0;) {
    const KdTree::Node& node = tree.nodes[i];
    if (node.right == 0) {
      double m = kInf;
      for (std::uint32_t j = node.begin; j < node.end; ++j) m = std::min(m, core[j]);
      node_min_core[i] = m;
    } else {
      node_min_core[i] = std::min(node_min_core[i + 1], node_min_core[node.right]);
    }
  }

  std::vector<std::uint32_t> parent(num_nodes, 0);
  for (std::uint32_t i = 0; i < num_nodes; ++i) {
    if (tree.nodes[i].right != 0) {
      parent[i + 1] = i;
      parent[tree.nodes[i].right] = i;
    }
  }

  // Per point: `lower[p]` bounds its lightest edge to another component from below. It stays
  // valid across rounds, because merging components only removes candidate edges. When
  // `exact[p]` is set, the edge to `hint[p]` attains it, so while hint[p] is still in another
  // component that edge is p's answer without a search.
  std::vector<std::uint32_t> comp(n);
  std::vector<std::uint32_t> node_comp(num_nodes);
  std::vector<std::atomic<std::uint64_t>> comp_bound(n);
  std::vector<double> lower(core);
  std::vector<std::uint32_t> hint(n, kNoIndex);
  std::vector<std::uint8_t> exact(n, 0);
  std::vector<std::uint8_t> settled(n, 0);
  std::vector<std::uint8_t> knn_open(n, 1);  // some k-NN neighbour may be in another component
  std::vector<std::uint8_t> listed(n, 1);    // in `active` (below)
  // Per worker: points outside `active` whose search found an edge this round.
  tbb::enumerable_thread_specific<std::vector<std::uint32_t>> fresh;
  const auto note_found = [&](std::uint32_t p) {
    if (!listed[p]) {
      listed[p] = 1;
      fresh.local().push_back(p);
    }
  };
  std::vector<double> found_w(n, kInf);
  std::vector<std::uint32_t> found_q(n, kNoIndex);
  std::vector<double> best_w(n, kInf);
  std::vector<std::uint32_t> best_from(n, kNoIndex);

  // One point's search (`search_other_components`), for points not searched with their leaf.
  const auto query = [&](std::uint32_t leaf_id, std::uint32_t p) {
    const std::uint32_t c = comp[p];
    const double cp = core[p];
    double bound = from_bits(comp_bound[c].load(std::memory_order_relaxed));
    if (lower[p] >= bound) return;
    const Point3& pt = tree.points[p];
    double w_best = found_w[p];  // the round's candidate edge, if any (>= bound)
    std::uint32_t q_best = found_q[p];
    double bound2 = squared_bound(bound);
    const auto scan = [&](const KdTree::Node& node) {
      for (std::uint32_t j = node.begin; j < node.end; ++j) {
        if (comp[j] == c) continue;
        const double cq = core[j];
        if (cq >= bound) continue;
        const double d2 = squared_distance(pt, tree.points[j]);
        if (d2 >= bound2) continue;
        const double w = std::max({cp, cq, std::sqrt(d2)});
        if (w < bound) {
          bound = w;
          bound2 = squared_bound(bound);
          w_best = w;
          q_best = j;
        }
      }
    };
    search_other_components(
        tree, parent, node_comp, node_min_core, c, leaf_id, bound, bound2,
        [&](const KdTree::Node& node) { return box_squared_distance(node, pt); },
        [&](const KdTree::Node& node) { return point_squared_margin(node, pt); }, scan,
        [&] { return cp < bound; },
        [&] {  // other points of the component may have found a lighter edge meanwhile
          const double shared = from_bits(comp_bound[c].load(std::memory_order_relaxed));
          if (shared < bound) {
            bound = shared;
            bound2 = squared_bound(bound);
          }
        });
    // Nothing lighter than `bound` was missed: every pruned subtree or point weighed at least
    // the bound in force when it was pruned, and bounds only decrease.
    lower[p] = std::max(lower[p], bound);
    if (q_best != kNoIndex) {
      found_w[p] = w_best;
      found_q[p] = q_best;
      note_found(p);
      atomic_min(comp_bound[c], w_best);
    }
  };

  // All points of a leaf that lies in one component, searched together: one traversal whose
  // node pruning must hold for every point (box-to-box distance, the largest per-point bound).
  const auto query_leaf = [&](std::uint32_t leaf_id, const std::uint32_t* act, std::size_t na) {
    const std::uint32_t c = comp[act[0]];
    const double shared0 = from_bits(comp_bound[c].load(std::memory_order_relaxed));
    double b[kMaxLeafSize];
    double b2[kMaxLeafSize];
    double w_best[kMaxLeafSize];
    std::uint32_t q_best[kMaxLeafSize];
    double min_core = kInf;
    double b_max = 0;
    double qx[kMaxLeafSize];
    double qy[kMaxLeafSize];
    double qz[kMaxLeafSize];
    double qc[kMaxLeafSize];
    for (std::size_t i = 0; i < na; ++i) {
      const std::uint32_t p = act[i];
      qc[i] = core[p];
      qx[i] = tree.points[p].x;
      qy[i] = tree.points[p].y;
      qz[i] = tree.points[p].z;
      b[i] = shared0;
      w_best[i] = found_w[p];  // the round's candidate edge, if any (>= the bound)
      q_best[i] = found_q[p];
      b2[i] = squared_bound(b[i]);
      min_core = std::min(min_core, core[p]);
      b_max = std::max(b_max, b[i]);
    }
    double b_max2 = squared_bound(b_max);
    // The box of the query points alone (often a few of the leaf's): node pruning and the
    // bottom-up stop test need only hold for them, and a smaller box prunes more.
    KdTree::Node qbox;
    for (int d = 0; d < 3; ++d) {
      qbox.lo[d] = kInf;
      qbox.hi[d] = -kInf;
    }
    for (std::size_t i = 0; i < na; ++i) {
      const Point3& p = tree.points[act[i]];
      qbox.lo[0] = std::min(qbox.lo[0], p.x);
      qbox.hi[0] = std::max(qbox.hi[0], p.x);
      qbox.lo[1] = std::min(qbox.lo[1], p.y);
      qbox.hi[1] = std::max(qbox.hi[1], p.y);
      qbox.lo[2] = std::min(qbox.lo[2], p.z);
      qbox.hi[2] = std::max(qbox.hi[2], p.z);
    }
    double last_shared = shared0;
    bool own_update = false;  // some b[i] went down in a scan since the last tighten
    const auto tighten = [&](double shared) {
      if (shared >= last_shared && !own_update) return;  // nothing to lower
      last_shared = std::min(last_shared, shared);
      own_update = false;
      b_max = 0;
      for (std::size_t i = 0; i < na; ++i) {
        if (shared < b[i]) {
          b[i] = shared;
          b2[i] = squared_bound(shared);
        }
        b_max = std::max(b_max, b[i]);
      }
      b_max2 = squared_bound(b_max);
    };
    // Which query points can reach this leaf at all (box test), and which of its points are
    // in another component with a core below the largest bound (gathered as arrays); then per
    // query point the distances to those in one vectorisable loop, and the scalar updates.
    // Per query point the references are visited in ascending order, as in a plain loop.
    const auto scan = [&](const KdTree::Node& node) {
      double box_d2[kMaxLeafSize];
      box_squared_distances(node, qx, qy, qz, na, box_d2);
      std::uint32_t near_i[kMaxLeafSize];
      std::size_t nn = 0;
      for (std::size_t i = 0; i < na; ++i) {
        near_i[nn] = static_cast<std::uint32_t>(i);
        nn += (qc[i] < b[i] && box_d2[i] < b2[i]) ? 1 : 0;
      }
      if (nn != 0) {
        double rx[kMaxLeafSize];
        double ry[kMaxLeafSize];
        double rz[kMaxLeafSize];
        double rc[kMaxLeafSize];
        std::uint32_t rj[kMaxLeafSize];
        std::size_t nr = 0;
        for (std::uint32_t j = node.begin; j < node.end; ++j) {
          rx[nr] = tree.xs[j];
          ry[nr] = tree.ys[j];
          rz[nr] = tree.zs[j];
          rc[nr] = core[j];
          rj[nr] = j;
          nr += (comp[j] != c && core[j] < b_max) ? 1 : 0;
        }
        for (std::size_t t = 0; t < nn && nr != 0; ++t) {
          const std::uint32_t i = near_i[t];
          double d2s[kMaxLeafSize];
          const double px = qx[i];
          const double py = qy[i];
          const double pz = qz[i];
          for (std::size_t r = 0; r < nr; ++r) {
            const double dx = px - rx[r];
            const double dy = py - ry[r];
            const double dz = pz - rz[r];
            d2s[r] = dx * dx + dy * dy + dz * dz;
          }
          for (std::size_t r = 0; r < nr; ++r) {
            if (rc[r] >= b[i] || d2s[r] >= b2[i]) continue;
            const double w = std::max({qc[i], rc[r], std::sqrt(d2s[r])});
            if (w < b[i]) {
              b[i] = w;
              b2[i] = squared_bound(w);
              w_best[i] = w;
              q_best[i] = rj[r];
              own_update = true;
            }
          }
        }
      }
      tighten(from_bits(comp_bound[c].load(std::memory_order_relaxed)));
    };
    search_other_components(
        tree, parent, node_comp, node_min_core, c, leaf_id, b_max, b_max2,
        [&](const KdTree::Node& node) { return box_box_squared_distance(node, qbox); },
        [&](const KdTree::Node& node) { return box_squared_margin(node, qbox); }, scan,
        [&] { return min_core < b_max; }, [] {});
    double lightest = kInf;
    for (std::size_t i = 0; i < na; ++i) {
      const std::uint32_t p = act[i];
      lower[p] = std::max(lower[p], b[i]);
      if (q_best[i] != kNoIndex) {
        found_w[p] = w_best[i];
        found_q[p] = q_best[i];
        note_found(p);
        lightest = std::min(lightest, w_best[i]);
      }
    }
    if (lightest < kInf) atomic_min(comp_bound[c], lightest);
  };

  // The points of one leaf that may still improve their component's bound, grouped by
  // component; groups of two or more are searched together.
  const auto process_leaf = [&](std::uint32_t leaf_id) {
    const KdTree::Node& leaf = tree.nodes[leaf_id];
    std::uint32_t act[kMaxLeafSize];
    std::size_t na = 0;
    for (std::uint32_t p = leaf.begin; p < leaf.end; ++p) {
      if (settled[p]) continue;
      const double bound = from_bits(comp_bound[comp[p]].load(std::memory_order_relaxed));
      if (lower[p] < bound) act[na++] = p;
    }
    if (na == 0) return;
    for (std::size_t i = 1; i < na; ++i) {  // insertion sort by (component, position)
      const std::uint32_t v = act[i];
      std::size_t j = i;
      while (j > 0 && (comp[act[j - 1]] > comp[v] ||
                       (comp[act[j - 1]] == comp[v] && act[j - 1] > v))) {
        act[j] = act[j - 1];
        --j;
      }
      act[j] = v;
    }
    for (std::size_t g = 0; g < na;) {
      std::size_t g_end = g + 1;
      while (g_end < na && comp[act[g_end]] == comp[act[g]]) ++g_end;
      if (g_end - g > 1) {
        query_leaf(leaf_id, act + g, g_end - g);
      } else {
        query(leaf_id, act[g]);
      }
      g = g_end;
    }
  };

  // True unless it is certain that no point of subtree `q_id` (all in component c) has an
  // edge lighter than `bound` to another component.
  const auto may_improve = [&](std::uint32_t q_id, std::uint32_t c, double bound) {
    const KdTree::Node& q = tree.nodes[q_id];
    if (node_min_core[q_id] >= bound) return false;
    const double bound2 = squared_bound(bound);
    std::uint32_t stack[kMaxStack];
    for (std::uint32_t cur = q_id; cur != 0;) {
      if (box_squared_margin(tree.nodes[cur], q) >= bound2) return false;
      const std::uint32_t par = parent[cur];
      const std::uint32_t sib = cur == par + 1 ? tree.nodes[par].right : par + 1;
      cur = par;
      int top = 0;
      stack[top++] = sib;
      while (top > 0) {
        const std::uint32_t r_id = stack[--top];
        const KdTree::Node& r = tree.nodes[r_id];
        if (node_comp[r_id] == c || node_min_core[r_id] >= bound ||
            box_box_squared_distance(q, r) >= bound2) {
          continue;
        }
        if (r.right != 0) {
          stack[top++] = r.right;
          stack[top++] = r_id + 1;
          continue;
        }
        for (std::uint32_t j = r.begin; j < r.end; ++j) {
          if (comp[j] != c && core[j] < bound &&
              box_squared_distance(q, tree.points[j]) < bound2) {
            return true;
          }
        }
      }
    }
    return false;
  };

  // A subtree inside one component: proven useless as a whole when no other component is
  // near enough (interior of a large component), else split until the leaves are searched.
  const auto process_unit = [&](std::uint32_t unit_id) {
    const std::uint32_t c = node_comp[unit_id];
    if (c == kNoIndex) {
      process_leaf(unit_id);
      return;
    }
    std::uint32_t stack[kMaxStack];
    int top = 0;
    stack[top++] = unit_id;
    while (top > 0) {
      const std::uint32_t q_id = stack[--top];
      const KdTree::Node& q = tree.nodes[q_id];
      if (q.right == 0) {
        process_leaf(q_id);
        continue;
      }
      const double bound = from_bits(comp_bound[c].load(std::memory_order_relaxed));
      if (may_improve(q_id, c, bound)) {
        stack[top++] = q.right;
        stack[top++] = q_id + 1;
        continue;
      }
      for (std::uint32_t p = q.begin; p < q.end; ++p) {
        if (!settled[p] && lower[p] < bound) lower[p] = bound;
      }
    }
  };

  std::vector<std::uint32_t> units;
  // Components by root, ascending; and the points that can hold a candidate edge without a
  // search (a live hint or an open k-NN list) or found one last round, ascending. Everyone
  // else has found_w = inf, found_q = none and settled = 0 already.
  std::vector<std::uint32_t> roots(n);
  std::iota(roots.begin(), roots.end(), std::uint32_t{0});
  std::vector<std::uint32_t> active(roots);
  std::vector<std::uint32_t> merged;

  while (edges.size() + 1 < n) {
    for (std::uint32_t p = 0; p < n; ++p) comp[p] = uf.find(p);
    roots.erase(std::remove_if(roots.begin(), roots.end(),
                               [&](std::uint32_t r) { return comp[r] != r; }),
                roots.end());
    for (std::size_t i = num_nodes; i-- > 0;) {
      const KdTree::Node& node = tree.nodes[i];
      if (node.right == 0) {
        std::uint32_t c = comp[node.begin];
        for (std::uint32_t j = node.begin + 1; j < node.end && c != kNoIndex; ++j) {
          if (comp[j] != c) c = kNoIndex;
        }
        node_comp[i] = c;
      } else {
        const std::uint32_t a = node_comp[i + 1];
        node_comp[i] = a == node_comp[node.right] ? a : kNoIndex;
      }
    }
    for (const std::uint32_t c : roots) {
      comp_bound[c].store(to_bits(kInf), std::memory_order_relaxed);
      best_w[c] = kInf;
      best_from[c] = kNoIndex;
    }
    // Candidate edges without a search, which set the component bounds: last round's edge
    // when its far end is still in another component, and the k-NN list (a neighbour q has
    // d(p, q) <= core(p), so the edge weighs max(core p, core q)). A candidate that reaches
    // the lower bound is p's answer ("settled").
    for (const std::uint32_t p : active) {
      const std::uint32_t c = comp[p];
      double w = kInf;
      std::uint32_t q = kNoIndex;
      const std::uint32_t h = hint[p];
      if (h != kNoIndex) {
        if (comp[h] != c) {
          w = exact[p] ? lower[p]
                       : std::max({core[p], core[h],
                                   std::sqrt(squared_distance(tree.points[p], tree.points[h]))});
          q = h;
        } else {
          hint[p] = kNoIndex;  // its far end joined p's component for good
        }
      }
      if (w > lower[p] && knn_open[p]) {
        const std::uint32_t* nb = cd.neighbours.data() + std::size_t{p} * cd.k;
        bool outside = false;
        for (std::size_t j = 0; j < cd.k; ++j) {
          const std::uint32_t r = nb[j];
          if (comp[r] == c) continue;
          outside = true;
          const double wr = std::max(core[p], core[r]);
          if (wr < w) {
            w = wr;
            q = r;
            // Every edge at p weighs at least lower[p], so nothing later in the list is
            // lighter, and the first edge to reach it is the one a full scan keeps.
            if (wr <= lower[p]) break;
          }
        }
        // Components only merge: a list inside p's component stays inside.
        if (!outside) knn_open[p] = 0;
      }
      found_w[p] = w;
      found_q[p] = q;
      settled[p] = (q != kNoIndex && w <= lower[p]) ? 1 : 0;
      if (q != kNoIndex && to_bits(w) < comp_bound[c].load(std::memory_order_relaxed)) {
        comp_bound[c].store(to_bits(w), std::memory_order_relaxed);
      }
    }
    units.clear();
    std::uint32_t stack[kMaxStack];
    int top = 0;
    stack[top++] = 0;
    while (top > 0) {
      const std::uint32_t id = stack[--top];
      if (node_comp[id] != kNoIndex || tree.nodes[id].right == 0) {
        units.push_back(id);
      } else {
        stack[top++] = tree.nodes[id].right;
        stack[top++] = id + 1;
      }
    }
    for (auto& f : fresh) f.clear();
    for_each_point(units.size(), threads, [&](std::size_t begin, std::size_t end) {
      for (std::size_t u = begin; u < end; ++u) process_unit(units[u]);
    });
    // Points whose search found an edge join the active list (ascending order, so that the
    // choice among equal-weight edges below does not depend on the thread count).
    std::size_t num_fresh = 0;
    for (const auto& f : fresh) num_fresh += f.size();
    if (num_fresh != 0) {
      merged.clear();
      for (const auto& f : fresh) merged.insert(merged.end(), f.begin(), f.end());
      std::sort(merged.begin(), merged.end());
      const std::size_t old_size = active.size();
      active.insert(active.end(), merged.begin(), merged.end());
      std::inplace_merge(active.begin(), active.begin() + static_cast<std::ptrdiff_t>(old_size),
                         active.end());
    }
    std::size_t kept = 0;
    for (const std::uint32_t p : active) {
      if (found_q[p] == kNoIndex) {  // no hint and a closed k-NN list: inactive until found
        exact[p] = 0;
        listed[p] = 0;
        continue;
      }
      active[kept++] = p;
      const std::uint32_t c = comp[p];
      if (found_w[p] < best_w[c]) {
        best_w[c] = found_w[p];
        best_from[c] = p;
      }
      hint[p] = found_q[p];
      exact[p] = found_w[p] <= lower[p] ? 1 : 0;
    }
    active.resize(kept);
    const std::size_t before = edges.size();
    for (const std::uint32_t c : roots) {
      if (best_from[c] == kNoIndex) continue;
      const std::uint32_t p = best_from[c];
      add_edge(p, found_q[p], best_w[c]);
    }
    SNOW_CHECK(edges.size() > before, "Borůvka round added no edge");
  }
  return edges;
}

}  // namespace snow::detail
