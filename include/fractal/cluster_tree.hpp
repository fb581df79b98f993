// Bounding-circle trees (BVHs) of every cluster's particles in body coordinates, kept in
// one pool of nodes. Leaf i is particle i (its centre is the particle's body offset);
// internal nodes are allocated after the leaves. Invariant: every node's circle encloses
// the disks (radius 1/2) of all particles below it; rotations keep the tree shallow (and the
// engine rebuilds a growing cluster's tree at each power of two).
#pragma once

#include <cstdint>
#include <vector>

#include "fractal/archive.hpp"
#include "fractal/vec.hpp"

namespace fractal {

class ClusterForest {
 public:
  static constexpr std::uint32_t kNull = UINT32_MAX;
  static constexpr double kParticleRadius = 0.5;

  // 40 bytes: centre 16, radius 8, links 12, height 4 (2 n nodes for n particles).
  struct Node {
    PackedVec2 centre = PackedVec2::Zero();
    double radius = kParticleRadius;
    std::uint32_t parent = kNull;
    std::uint32_t child1 = kNull;
    std::uint32_t child2 = kNull;
    std::int32_t height = 0;
  };

  explicit ClusterForest(std::size_t particles);

  std::size_t leaf_count() const { return leaf_count_; }
  std::size_t node_count() const { return nodes_.size(); }
  bool is_leaf(std::uint32_t node) const { return node < leaf_count_; }
  const Node& node(std::uint32_t index) const { return nodes_[index]; }
  // A hint (it changes nothing): the line or two of a node about to be read.
  void prefetch(std::uint32_t index) const {
    const char* at = reinterpret_cast<const char*>(&nodes_[index]);
    __builtin_prefetch(at);
    __builtin_prefetch(at + sizeof(Node) - 1);
  }
  // The body offset of particle p.
  Vec2 offset(std::uint32_t particle) const { return nodes_[particle].centre; }
  void set_offset(std::uint32_t particle, const Vec2& offset);

  // Moves every leaf of tree `from` into tree `into` after translating it by `shift`
  // (the change from the other cluster's body frame into this one's) and returns the root
  // of the merged tree. A tree `from` no taller than `into` goes in whole, as one subtree
  // (cost O(S_from + log S)); otherwise its internal nodes are recycled and its leaves go
  // in one by one (O(S_from log S)). Leaf offsets are translated the same way either way.
  std::uint32_t merge(std::uint32_t into, std::uint32_t from, const Vec2& shift);

  // Rebuilds the tree of `root` top-down (each node splits its leaves at the median along
  // the wider extent of their centres) and returns its new root. The internal nodes keep
  // the ids the tree held, handed out in ascending order depth-first (pre-order). The tree
  // stays balanced (height ceil(log2 S)); its leaves are unchanged. O(S log S).
  std::uint32_t rebuild(std::uint32_t root);

  // Appends the leaves (particle ids) below `root` to `out`, in depth-first order.
  void collect_leaves(std::uint32_t root, std::vector<std::uint32_t>& out) const;

  // Checks enclosure, parent links and heights below `root`; throws std::logic_error.
  void validate(std::uint32_t root) const;

  void save(ArchiveWriter& out) const;
  void load(ArchiveReader& in);

 private:
  std::uint32_t allocate_internal();
  void release_internal(std::uint32_t node);
  void insert_leaf(std::uint32_t& root, std::uint32_t leaf);
  std::uint32_t balance(std::uint32_t node, std::uint32_t& root);
  void refit(std::uint32_t node);
  // A leaf's centre next to its id, what a rebuild's median splits read.
  struct LeafCentre {
    PackedVec2 centre;
    std::uint32_t leaf;
  };
  std::uint32_t build(LeafCentre* leaves, std::size_t count, std::uint32_t parent,
                      const std::vector<std::uint32_t>& ids, std::size_t& next_id);

  std::size_t leaf_count_;
  std::vector<Node> nodes_;
  static_assert(sizeof(Node) == 40);
  std::vector<std::uint32_t> free_internal_;
  std::vector<std::uint32_t> scratch_;
  std::vector<std::uint32_t> stack_;
};

// The smallest circle enclosing two circles, grown by a tiny slack so that round-off can
// never make a parent fail to enclose its children.
struct Circle {
  Vec2 centre;
  double radius;
};
Circle enclose(const Circle& a, const Circle& b);

}  // namespace fractal
