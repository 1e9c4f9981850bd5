#pragma once
// Disjoint sets over 0..n-1 for joining observations into tracks (depth lifting)
// and the parts' copies of a point (bundle merging).
#include <cstddef>
#include <numeric>
#include <utility>
#include <vector>

namespace dnd::internal {

class UnionFind {
 public:
  explicit UnionFind(size_t n) : parent_(n) { std::iota(parent_.begin(), parent_.end(), size_t{0}); }
  size_t Find(size_t x) {
    while (parent_[x] != x) x = parent_[x] = parent_[parent_[x]];
    return x;
  }
  // The lower root stays the root, so that results do not depend on link order.
  void Join(size_t a, size_t b) {
    a = Find(a);
    b = Find(b);
    if (a == b) return;
    if (b < a) std::swap(a, b);
    parent_[b] = a;
  }

 private:
  std::vector<size_t> parent_;
};

}  // namespace dnd::internal
