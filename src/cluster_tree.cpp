// Bounding-circle trees: insertion by least enlargement with AVL rotations, the scheme of
// Box2D's dynamic tree with circles in place of boxes and radius as the cost.
#include "fractal/cluster_tree.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace fractal {

namespace {
// Absolute slack added to every parent circle: far above the round-off of coordinates
// up to ~1e6 (1e-10), far below anything that changes pruning.
constexpr double kEnclosureSlack = 1e-9;

// Depth-first over the tree of `root` (child1 first): leaf(n) for leaves in order,
// internal(n) for internal nodes in pre-order.
template <class Leaf, class Internal>
void walk(const ClusterForest& forest, std::uint32_t root, std::vector<std::uint32_t>& stack, Leaf&& leaf,
          Internal&& internal) {
  stack.clear();
  if (root != ClusterForest::kNull) stack.push_back(root);
  while (!stack.empty()) {
    const std::uint32_t n = stack.back();
    stack.pop_back();
    if (forest.is_leaf(n)) {
      leaf(n);
    } else {
      stack.push_back(forest.node(n).child2);
      stack.push_back(forest.node(n).child1);
      internal(n);
    }
  }
}
}  // namespace

Circle enclose(const Circle& a, const Circle& b) {
  const Vec2 delta = b.centre - a.centre;
  const double distance = delta.norm();
  if (distance + b.radius <= a.radius) return {a.centre, a.radius + kEnclosureSlack};
  if (distance + a.radius <= b.radius) return {b.centre, b.radius + kEnclosureSlack};
  const double radius = 0.5 * (distance + a.radius + b.radius);
  const Vec2 centre = a.centre + delta * ((radius - a.radius) / distance);
  return {centre, radius + kEnclosureSlack};
}

ClusterForest::ClusterForest(std::size_t particles) : leaf_count_(particles) {
  nodes_.resize(particles);
  nodes_.reserve(2 * particles);
}

void ClusterForest::set_offset(std::uint32_t particle, const Vec2& offset) {
  nodes_[particle].centre = offset;
}

std::uint32_t ClusterForest::allocate_internal() {
  if (!free_internal_.empty()) {
    const std::uint32_t node = free_internal_.back();
    free_internal_.pop_back();
    nodes_[node] = Node{};
    return node;
  }
  nodes_.emplace_back();
  return static_cast<std::uint32_t>(nodes_.size() - 1);
}

void ClusterForest::release_internal(std::uint32_t node) { free_internal_.push_back(node); }

void ClusterForest::collect_leaves(std::uint32_t root, std::vector<std::uint32_t>& out) const {
  std::vector<std::uint32_t> stack;
  walk(*this, root, stack, [&](std::uint32_t leaf) { out.push_back(leaf); }, [](std::uint32_t) {});
}

std::uint32_t ClusterForest::merge(std::uint32_t into, std::uint32_t from, const Vec2& shift) {
  if (into != kNull && from != kNull && !is_leaf(from) && nodes_[from].height <= nodes_[into].height) {
    // The whole tree of `from`, translated, goes in as one subtree where its circle costs
    // least. Translated circles still enclose their disks: the round-off of the shift
    // (1e-12 at coordinates of 10^4, once each time a cluster is absorbed) is far below
    // the slack every parent carries.
    walk(*this, from, stack_, [&](std::uint32_t leaf) { nodes_[leaf].centre += shift; },
         [&](std::uint32_t node) { nodes_[node].centre += shift; });
    insert_leaf(into, from);
    return into;
  }
  // Recycle the internal nodes of `from`, keep its leaves in order.
  std::vector<std::uint32_t>& leaves = scratch_;
  leaves.clear();
  walk(*this, from, stack_, [&](std::uint32_t leaf) { leaves.push_back(leaf); },
       [&](std::uint32_t node) { release_internal(node); });
  for (const std::uint32_t leaf : leaves) {
    Node& l = nodes_[leaf];
    l.centre += shift;
    l.parent = kNull;
    insert_leaf(into, leaf);
  }
  return into;
}

std::uint32_t ClusterForest::rebuild(std::uint32_t root) {
  if (root == kNull || is_leaf(root)) return root;
  if (nodes_[root].parent != kNull) throw std::logic_error("ClusterForest::rebuild: not a root");
  // Lists of the cluster's size, freed when done (a rebuild is rare; the peak memory is not).
  // The leaves' centres are copied next to their ids, so that the median splits read one
  // array in order instead of a node of the pool for every leaf at every level (a random
  // access each: the rebuilds took 13-17 % of an N = 10^6 aggregation).
  std::vector<LeafCentre> leaves;
  std::vector<std::uint32_t> ids;
  walk(*this, root, stack_, [&](std::uint32_t leaf) { leaves.push_back({nodes_[leaf].centre, leaf}); },
       [&](std::uint32_t node) { ids.push_back(node); });
  std::sort(ids.begin(), ids.end());
  std::size_t next_id = 0;
  return build(leaves.data(), leaves.size(), kNull, ids, next_id);
}

// The subtree over leaves[0, count), under `parent`: its root takes the next id, then the
// first half's subtree, then the second's (pre-order).
std::uint32_t ClusterForest::build(LeafCentre* leaves, std::size_t count, std::uint32_t parent,
                                   const std::vector<std::uint32_t>& ids, std::size_t& next_id) {
  if (count == 1) {
    nodes_[leaves[0].leaf].parent = parent;
    return leaves[0].leaf;
  }
  const std::uint32_t node = ids[next_id++];
  Vec2 lo = leaves[0].centre, hi = lo;
  for (std::size_t k = 1; k < count; ++k) {
    const Vec2 c = leaves[k].centre;
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  const int axis = hi.x() - lo.x() >= hi.y() - lo.y() ? 0 : 1;
  const std::size_t half = count / 2;
  std::nth_element(leaves, leaves + half, leaves + count, [axis](const LeafCentre& a, const LeafCentre& b) {
    const double ka = a.centre[axis], kb = b.centre[axis];
    return ka != kb ? ka < kb : a.leaf < b.leaf;
  });
  const std::uint32_t first = build(leaves, half, node, ids, next_id);
  const std::uint32_t second = build(leaves + half, count - half, node, ids, next_id);
  Node& n = nodes_[node];
  n.parent = parent;
  n.child1 = first;
  n.child2 = second;
  refit(node);
  return node;
}

void ClusterForest::refit(std::uint32_t n) {
  Node& node = nodes_[n];
  const Node& a = nodes_[node.child1];
  const Node& b = nodes_[node.child2];
  const Circle c = enclose({a.centre, a.radius}, {b.centre, b.radius});
  node.centre = c.centre;
  node.radius = c.radius;
  node.height = 1 + std::max(a.height, b.height);
}

// Inserts `leaf` (a particle, or the root of a whole tree) into the tree of `root`.
void ClusterForest::insert_leaf(std::uint32_t& root, std::uint32_t leaf) {
  if (root == kNull) {
    root = leaf;
    nodes_[leaf].parent = kNull;
    return;
  }
  const Circle leaf_circle{nodes_[leaf].centre, nodes_[leaf].radius};
  // Descend to the sibling whose enlargement (plus that of its ancestors) is least.
  std::uint32_t index = root;
  while (!is_leaf(index)) {
    const Node& n = nodes_[index];
    const double combined = enclose({n.centre, n.radius}, leaf_circle).radius;
    const double cost_here = combined;
    const double inheritance = combined - n.radius;
    auto descend_cost = [&](std::uint32_t child) {
      const Node& c = nodes_[child];
      const double grown = enclose({c.centre, c.radius}, leaf_circle).radius;
      return (is_leaf(child) ? grown : grown - c.radius) + inheritance;
    };
    const double cost1 = descend_cost(n.child1);
    const double cost2 = descend_cost(n.child2);
    if (cost_here < cost1 && cost_here < cost2) break;
    index = cost1 <= cost2 ? n.child1 : n.child2;
  }
  const std::uint32_t sibling = index;
  const std::uint32_t old_parent = nodes_[sibling].parent;
  const std::uint32_t new_parent = allocate_internal();
  {
    Node& p = nodes_[new_parent];
    p.parent = old_parent;
    p.child1 = sibling;
    p.child2 = leaf;
  }
  refit(new_parent);
  if (old_parent == kNull) {
    root = new_parent;
  } else if (nodes_[old_parent].child1 == sibling) {
    nodes_[old_parent].child1 = new_parent;
  } else {
    nodes_[old_parent].child2 = new_parent;
  }
  nodes_[sibling].parent = new_parent;
  nodes_[leaf].parent = new_parent;

  for (std::uint32_t n = nodes_[new_parent].parent; n != kNull; n = nodes_[n].parent) {
    n = balance(n, root);
    refit(n);
  }
}

// AVL rotation at node a when its children's heights differ by more than one; returns
// the node that now stands where a stood.
std::uint32_t ClusterForest::balance(std::uint32_t a, std::uint32_t& root) {
  if (is_leaf(a) || nodes_[a].height < 2) return a;
  const std::uint32_t b = nodes_[a].child1;
  const std::uint32_t c = nodes_[a].child2;
  const int difference = nodes_[c].height - nodes_[b].height;
  if (difference >= -1 && difference <= 1) return a;

  // Lift the taller child `up` into a's place; a keeps its shorter child and takes the
  // shorter grandchild; `up` keeps the taller grandchild.
  const bool lift_c = difference > 1;
  const std::uint32_t up = lift_c ? c : b;
  const std::uint32_t f = nodes_[up].child1;
  const std::uint32_t g = nodes_[up].child2;
  const std::uint32_t parent = nodes_[a].parent;

  nodes_[up].child1 = a;
  nodes_[up].parent = parent;
  nodes_[a].parent = up;
  if (parent == kNull) {
    root = up;
  } else if (nodes_[parent].child1 == a) {
    nodes_[parent].child1 = up;
  } else {
    nodes_[parent].child2 = up;
  }

  const bool keep_f = nodes_[f].height > nodes_[g].height;
  const std::uint32_t taller = keep_f ? f : g;
  const std::uint32_t shorter = keep_f ? g : f;
  nodes_[up].child2 = taller;
  if (lift_c) {
    nodes_[a].child2 = shorter;
  } else {
    nodes_[a].child1 = shorter;
  }
  nodes_[shorter].parent = a;
  refit(a);
  refit(up);
  return up;
}

void ClusterForest::validate(std::uint32_t root) const {
  if (root == kNull) return;
  if (nodes_[root].parent != kNull) throw std::logic_error("cluster tree: root has a parent");
  std::vector<std::uint32_t> stack{root};
  while (!stack.empty()) {
    const std::uint32_t n = stack.back();
    stack.pop_back();
    const Node& node = nodes_[n];
    if (is_leaf(n)) {
      if (node.height != 0 || node.radius != kParticleRadius)
        throw std::logic_error("cluster tree: malformed leaf " + std::to_string(n));
      continue;
    }
    for (const std::uint32_t child : {node.child1, node.child2}) {
      const Node& c = nodes_[child];
      if (c.parent != n)
        throw std::logic_error("cluster tree: broken parent link at node " + std::to_string(n));
      if ((c.centre - node.centre).norm() + c.radius > node.radius + 1e-9)
        throw std::logic_error("cluster tree: node " + std::to_string(n) +
                               " does not enclose child " + std::to_string(child));
      stack.push_back(child);
    }
    const int h1 = nodes_[node.child1].height, h2 = nodes_[node.child2].height;
    if (node.height != 1 + std::max(h1, h2))
      throw std::logic_error("cluster tree: wrong height at node " + std::to_string(n));
  }
}

void ClusterForest::save(ArchiveWriter& out) const {
  out.value<std::uint64_t>(leaf_count_);
  out.vector(nodes_);
  out.vector(free_internal_);
}

void ClusterForest::load(ArchiveReader& in) {
  if (in.value<std::uint64_t>() != leaf_count_) throw ArchiveError("cluster trees: wrong particle count");
  in.vector(nodes_);
  in.vector(free_internal_);
  if (nodes_.size() < leaf_count_) throw ArchiveError("cluster trees: too few nodes");
  std::vector<std::uint8_t> is_free(nodes_.size(), 0);
  for (const std::uint32_t f : free_internal_) {
    if (f < leaf_count_ || f >= nodes_.size() || is_free[f]) throw ArchiveError("cluster trees: bad free node");
    is_free[f] = 1;
  }
  // The links the searches follow without checks: every node a child or parent names is a
  // node in use, child and parent links name each other, and heights fall by at least one
  // along every child link (so that no walk down or up a tree can cycle), as validate() has
  // them.
  const auto in_use = [&](std::uint32_t k) { return k < nodes_.size() && !is_free[k]; };
  for (std::uint32_t k = 0; k < nodes_.size(); ++k) {
    if (is_free[k]) continue;
    const Node& node = nodes_[k];
    const bool well_formed = std::isfinite(node.centre.x()) && std::isfinite(node.centre.y()) &&
                             node.radius >= kParticleRadius && std::isfinite(node.radius) &&
                             (node.parent == kNull ||
                              (in_use(node.parent) && !is_leaf(node.parent) &&
                               (nodes_[node.parent].child1 == k || nodes_[node.parent].child2 == k)));
    if (!well_formed) throw ArchiveError("cluster trees: malformed node " + std::to_string(k));
    if (is_leaf(k)) {
      if (node.height != 0) throw ArchiveError("cluster trees: malformed leaf " + std::to_string(k));
      continue;
    }
    if (!in_use(node.child1) || !in_use(node.child2) || node.child1 == node.child2 ||
        nodes_[node.child1].parent != k || nodes_[node.child2].parent != k ||
        node.height != 1 + std::max(nodes_[node.child1].height, nodes_[node.child2].height) ||
        nodes_[node.child1].height < 0 || nodes_[node.child2].height < 0)
      throw ArchiveError("cluster trees: broken links at node " + std::to_string(k));
  }
}

}  // namespace fractal
