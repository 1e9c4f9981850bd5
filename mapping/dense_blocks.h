#pragma once
// The dense cloud's spatial index (DESIGN.md §4, "dense_blocks.bin"): map.dense
// grouped into world-aligned cubic blocks, each with the bounds of its points and
// levels of detail, so that the depth prior (depth/reproject_map.h) projects only
// the blocks in the query's view, and far blocks from a subsample.
//
// Levels of detail: a block's points are ordered so that its first
// level_end[l] - begin points hold exactly one point of every occupied cell of edge
// cell_size(l) = block_size / 2^l (l = 0 .. levels - 1), nested (a point of level l
// is also the point of its cells at every finer level); the points after
// level_end[levels - 1] are the rest (more than one point in a finest cell). Which
// point stands for a cell is fixed by a hash of its coordinates, so that the
// subsample is spread over the cell and does not depend on the input order.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace dnd {

struct DensePoint;

inline constexpr int kMaxDenseLevels = 8;

struct DenseBlockOptions {
  double block_size = 0.32;  // metres, edge of a block
  int levels = 6;            // levels of detail; the finest cell is block_size / 2^(levels-1) (1 cm)
  bool Check(std::string* why) const;
};

struct DenseBlock {
  Eigen::Vector3f min_corner = Eigen::Vector3f::Zero();  // bounds of the block's points, world, metres
  Eigen::Vector3f max_corner = Eigen::Vector3f::Zero();
  uint32_t begin = 0, end = 0;  // the block's points: [begin, end) in block order
  // [begin, level_end[l]): one point per occupied cell of level l (see above).
  // Entries at and beyond DenseBlockOptions::levels equal `end`.
  std::array<uint32_t, kMaxDenseLevels> level_end{};
};

// Immutable once built. Thread-safe to read.
class DenseBlockIndex {
 public:
  // Groups `dense` into blocks; deterministic (the same points give the same index
  // whatever their order). Throws InputError when the options fail Check() or the
  // cloud spans more than 2^20 blocks along an axis.
  static DenseBlockIndex Build(const std::vector<DensePoint>& dense, const DenseBlockOptions& options = {});

  const DenseBlockOptions& options() const { return options_; }
  const std::vector<DenseBlock>& blocks() const { return blocks_; }
  // Edge of level l's cells, metres.
  double cell_size(int level) const { return options_.block_size / static_cast<double>(1 << level); }
  int num_points() const { return static_cast<int>(positions_.size()); }
  // The k-th point in block order: its index into the cloud it was built from, and
  // its position (a copy, contiguous in block order, so that reprojection streams it).
  uint32_t dense_index(uint32_t k) const { return order_.empty() ? k : order_[k]; }
  const Eigen::Vector3f& position(uint32_t k) const { return positions_[k]; }
  // Whether block order is the cloud's own order (it was sorted by SortDenseIntoBlocks).
  bool in_cloud_order() const { return order_.empty(); }
  // Whether any point of the cloud has observing images (DensePoint::views).
  bool any_views() const { return any_views_; }
  // 64-bit hash of the cloud's positions and observing images (not its colours or
  // normals), computed at build: whether the index still fits its cloud at Save.
  uint64_t content_key() const { return content_key_; }
  // The same hash of `dense` as it is now (O(n)): whether an index still fits its cloud.
  static uint64_t ContentKey(const std::vector<DensePoint>& dense);

  // The bundle's dense_blocks.bin payload (block options and blocks; the points are
  // those of dense.bin, already in block order). Throws InternalError when the
  // cloud was not sorted into block order.
  std::string Encode() const;
  // Reads a payload written by Encode for `dense` (dense.bin's points, in block
  // order) and checks it against them: blocks tile the cloud in order, levels are
  // nested, and every point lies inside its block's bounds. Throws InputError naming
  // `file` when it does not fit.
  static DenseBlockIndex Decode(const std::string& payload, const std::vector<DensePoint>& dense,
                                const std::string& file);

 private:
  friend DenseBlockIndex SortDenseIntoBlocks(std::vector<DensePoint>* dense, const DenseBlockOptions& options);
  // Drops an identity order, copies the positions in block order and hashes the cloud.
  void FinishFrom(const std::vector<DensePoint>& dense);

  DenseBlockOptions options_;
  std::vector<DenseBlock> blocks_;
  std::vector<uint32_t> order_;  // block order -> index into dense; empty = identity
  std::vector<Eigen::Vector3f> positions_;
  bool any_views_ = false;
  uint64_t content_key_ = 0;
};

// Reorders `dense` into block order (levels of detail included) and returns its
// index, whose order is then the cloud's own: what a bundle stores. Deterministic.
DenseBlockIndex SortDenseIntoBlocks(std::vector<DensePoint>* dense, const DenseBlockOptions& options = {});

}  // namespace dnd
