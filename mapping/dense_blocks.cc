#include "mapping/dense_blocks.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <numeric>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/error.h"
#include "mapping/internal/bundle_bytes.h"
#include "mapping/map_bundle.h"

namespace dnd {

bool DenseBlockOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(block_size >= 0.01 && block_size <= 100)) return fail("block_size must be in [0.01, 100] m");
  if (levels < 1 || levels > kMaxDenseLevels)
    return fail(fmt::format("levels must be in [1, {}]", kMaxDenseLevels));
  return true;
}

namespace {

// Block coordinates are packed into 21 bits per axis (relative to the cloud's
// lowest block): 2^20 blocks of 0.32 m is 335 km, beyond any venue.
constexpr int kAxisBits = 21;
constexpr int64_t kMaxBlocksPerAxis = int64_t{1} << 20;

uint64_t Mix(uint64_t x) {  // splitmix64's finaliser
  x ^= x >> 30;
  x *= 0xBF58476D1CE4E5B9ull;
  x ^= x >> 27;
  x *= 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

uint64_t PositionBits(const Eigen::Vector3f& p) {
  uint32_t bits[3];
  std::memcpy(bits, p.data(), sizeof bits);
  return Mix(Mix(Mix(bits[0]) ^ bits[1]) ^ bits[2]);
}

// Orders one block's points (`slice`, already in rank order) by level of detail
// and fills the block's level ends. Among the points of a level-l cell, the first
// in rank order stands for it; being first in a cell it is first in each of its
// finer cells too, which makes the levels nested.
void OrderByLevel(const std::vector<DensePoint>& dense, const DenseBlockOptions& options,
                  const Eigen::Vector3d& block_origin, uint32_t begin, uint32_t* slice, size_t size,
                  DenseBlock* block) {
  const int fine = 1 << (options.levels - 1);  // finest cells per axis
  const double finest_cell = options.block_size / fine;
  std::vector<uint32_t> fine_cell(size);
  for (size_t j = 0; j < size; ++j) {
    const Eigen::Vector3d local = (dense[slice[j]].point_in_world.cast<double>() - block_origin) / finest_cell;
    uint32_t packed = 0;
    for (int c = 0; c < 3; ++c) {
      const int cell = std::clamp(static_cast<int>(std::floor(local[c])), 0, fine - 1);
      packed |= static_cast<uint32_t>(cell) << (8 * c);  // fine <= 128: 8 bits per axis
    }
    fine_cell[j] = packed;
  }
  std::vector<uint8_t> level(size, static_cast<uint8_t>(options.levels));  // levels = the rest
  std::vector<std::pair<uint32_t, uint32_t>> cell_of(size);               // (cell, rank position)
  for (int l = 0; l < options.levels; ++l) {
    const int shift = options.levels - 1 - l;
    const uint32_t mask = ((0xFFu >> shift) << shift) * 0x010101u;  // keep each axis' high bits
    for (size_t j = 0; j < size; ++j) cell_of[j] = {fine_cell[j] & mask, static_cast<uint32_t>(j)};
    std::sort(cell_of.begin(), cell_of.end());
    for (size_t j = 0; j < size; ++j)
      if ((j == 0 || cell_of[j].first != cell_of[j - 1].first) && level[cell_of[j].second] > l)
        level[cell_of[j].second] = static_cast<uint8_t>(l);
  }
  std::vector<uint32_t> rank_position(size);
  std::iota(rank_position.begin(), rank_position.end(), 0u);
  std::stable_sort(rank_position.begin(), rank_position.end(),
                   [&](uint32_t a, uint32_t b) { return level[a] < level[b]; });
  std::vector<uint32_t> reordered(size);
  for (size_t j = 0; j < size; ++j) reordered[j] = slice[rank_position[j]];
  std::copy(reordered.begin(), reordered.end(), slice);
  std::array<uint32_t, kMaxDenseLevels + 1> count{};
  for (uint8_t l : level) ++count[l];
  uint32_t end = begin;
  for (int l = 0; l < kMaxDenseLevels; ++l) {
    end += count[l];
    block->level_end[l] = l < options.levels ? end : begin + static_cast<uint32_t>(size);
  }
}

}  // namespace

DenseBlockIndex DenseBlockIndex::Build(const std::vector<DensePoint>& dense, const DenseBlockOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("DenseBlockOptions: " + why);
  if (dense.size() > UINT32_MAX) throw InputError("dense cloud of more than 2^32 points");
  DenseBlockIndex index;
  index.options_ = options;
  const size_t n = dense.size();
  std::vector<Eigen::Matrix<int64_t, 3, 1>> block_of(n);
  Eigen::Matrix<int64_t, 3, 1> lowest = Eigen::Matrix<int64_t, 3, 1>::Constant(INT64_MAX);
  Eigen::Matrix<int64_t, 3, 1> highest = Eigen::Matrix<int64_t, 3, 1>::Constant(INT64_MIN);
  for (size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c) {
      const double coordinate = std::floor(dense[i].point_in_world[c] / options.block_size);
      if (!(std::abs(coordinate) < 1e15))
        throw InputError(fmt::format("dense point {} has a coordinate that is not finite or beyond 1e14 m", i));
      block_of[i][c] = static_cast<int64_t>(coordinate);
    }
    lowest = lowest.cwiseMin(block_of[i]);
    highest = highest.cwiseMax(block_of[i]);
  }
  if (n > 0 && ((highest - lowest).array() >= kMaxBlocksPerAxis).any())
    throw InputError(fmt::format("dense cloud spans more than {} blocks of {} m along an axis", kMaxBlocksPerAxis,
                                 options.block_size));
  std::vector<uint64_t> key(n), rank(n);
  for (size_t i = 0; i < n; ++i) {
    const Eigen::Matrix<int64_t, 3, 1> b = block_of[i] - lowest;
    key[i] = static_cast<uint64_t>(b.z()) << (2 * kAxisBits) | static_cast<uint64_t>(b.y()) << kAxisBits |
             static_cast<uint64_t>(b.x());
    rank[i] = PositionBits(dense[i].point_in_world);
  }
  index.order_.resize(n);
  std::iota(index.order_.begin(), index.order_.end(), 0u);
  std::sort(index.order_.begin(), index.order_.end(), [&](uint32_t a, uint32_t b) {
    return key[a] != key[b] ? key[a] < key[b] : rank[a] != rank[b] ? rank[a] < rank[b] : a < b;
  });
  for (uint32_t begin = 0; begin < n;) {
    uint32_t end = begin + 1;
    while (end < n && key[index.order_[end]] == key[index.order_[begin]]) ++end;
    DenseBlock block;
    block.begin = begin;
    block.end = end;
    index.blocks_.push_back(block);
    begin = end;
  }
  cv::parallel_for_(cv::Range(0, static_cast<int>(index.blocks_.size())), [&](const cv::Range& range) {
    for (int b = range.start; b < range.end; ++b) {
      DenseBlock& block = index.blocks_[b];
      const Eigen::Vector3d origin = block_of[index.order_[block.begin]].cast<double>() * options.block_size;
      OrderByLevel(dense, options, origin, block.begin, index.order_.data() + block.begin, block.end - block.begin,
                   &block);
      block.min_corner = block.max_corner = dense[index.order_[block.begin]].point_in_world;
      for (uint32_t k = block.begin; k < block.end; ++k) {
        block.min_corner = block.min_corner.cwiseMin(dense[index.order_[k]].point_in_world);
        block.max_corner = block.max_corner.cwiseMax(dense[index.order_[k]].point_in_world);
      }
    }
  });
  index.FinishFrom(dense);
  return index;
}

void DenseBlockIndex::FinishFrom(const std::vector<DensePoint>& dense) {
  // A sorted permutation of 0 .. n-1 is the identity.
  if (std::is_sorted(order_.begin(), order_.end())) order_.clear();
  positions_.resize(dense.size());
  for (size_t k = 0; k < dense.size(); ++k) positions_[k] = dense[dense_index(static_cast<uint32_t>(k))].point_in_world;
  any_views_ = std::any_of(dense.begin(), dense.end(), [](const DensePoint& p) { return !p.views.empty(); });
  content_key_ = ContentKey(dense);
}

uint64_t DenseBlockIndex::ContentKey(const std::vector<DensePoint>& dense) {
  uint64_t hash = Mix(dense.size());
  for (const DensePoint& p : dense) {
    hash = Mix(hash ^ PositionBits(p.point_in_world));
    hash = Mix(hash ^ p.views.size());
    for (uint32_t view : p.views) hash = Mix(hash ^ view);
  }
  return hash;
}

DenseBlockIndex SortDenseIntoBlocks(std::vector<DensePoint>* dense, const DenseBlockOptions& options) {
  DenseBlockIndex index = DenseBlockIndex::Build(*dense, options);
  if (index.in_cloud_order()) return index;
  std::vector<DensePoint> sorted;
  sorted.reserve(dense->size());
  for (uint32_t k = 0; k < dense->size(); ++k) sorted.push_back(std::move((*dense)[index.dense_index(k)]));
  *dense = std::move(sorted);
  index.order_.clear();
  index.FinishFrom(*dense);
  return index;
}

namespace {

// One block on disk: bounds (6 float), begin, end, then `levels` level ends (uint32).
size_t BlockBytes(int levels) { return 6 * sizeof(float) + (2 + levels) * sizeof(uint32_t); }

}  // namespace

std::string DenseBlockIndex::Encode() const {
  if (!in_cloud_order()) throw InternalError("DenseBlockIndex::Encode: the cloud is not in block order");
  internal::BundleWriter out;
  out.Put(static_cast<uint32_t>(options_.levels));
  out.Put(options_.block_size);
  out.Put(static_cast<uint64_t>(positions_.size()));
  out.Put(static_cast<uint64_t>(blocks_.size()));
  for (const DenseBlock& block : blocks_) {
    out.PutBytes(block.min_corner.data(), 3 * sizeof(float));
    out.PutBytes(block.max_corner.data(), 3 * sizeof(float));
    out.Put(block.begin);
    out.Put(block.end);
    for (int l = 0; l < options_.levels; ++l) out.Put(block.level_end[l]);
  }
  return out.bytes();
}

DenseBlockIndex DenseBlockIndex::Decode(const std::string& payload, const std::vector<DensePoint>& dense,
                                        const std::string& file) {
  internal::BundleReader reader(payload, file);
  auto fail = [&](const std::string& why) { reader.Fail(why); };
  DenseBlockIndex index;
  const uint32_t levels = reader.Get<uint32_t>();
  index.options_.block_size = reader.Get<double>();
  index.options_.levels = static_cast<int>(std::min<uint32_t>(levels, 1000));
  std::string why;
  if (!index.options_.Check(&why)) fail("dense block index: " + why);
  const uint64_t num_points = reader.Get<uint64_t>();
  const uint64_t num_blocks = reader.Get<uint64_t>();
  if (num_points != dense.size())
    fail(fmt::format("dense block index covers {} points, dense.bin holds {}", num_points, dense.size()));
  if (num_blocks > reader.remaining() / BlockBytes(index.options_.levels) || num_blocks > num_points)
    fail("dense block count larger than the file");
  index.blocks_.resize(num_blocks);
  uint32_t expected_begin = 0;
  for (DenseBlock& block : index.blocks_) {
    reader.GetBytes(block.min_corner.data(), 3 * sizeof(float));
    reader.GetBytes(block.max_corner.data(), 3 * sizeof(float));
    block.begin = reader.Get<uint32_t>();
    block.end = reader.Get<uint32_t>();
    const size_t b = &block - index.blocks_.data();
    if (block.begin != expected_begin || block.end <= block.begin || block.end > num_points)
      fail(fmt::format("dense block {} does not continue the blocks before it", b));
    expected_begin = block.end;
    uint32_t previous = block.begin;
    for (int l = 0; l < kMaxDenseLevels; ++l) {
      if (l < index.options_.levels) block.level_end[l] = reader.Get<uint32_t>();
      else block.level_end[l] = block.end;
      if (block.level_end[l] < previous || block.level_end[l] > block.end)
        fail(fmt::format("dense block {} has levels out of order", b));
      previous = block.level_end[l];
    }
    // Culling trusts the bounds: a point outside them could vanish from the prior.
    const bool bounds_finite = block.min_corner.allFinite() && block.max_corner.allFinite();
    for (uint32_t k = block.begin; k < block.end && bounds_finite; ++k) {
      const Eigen::Vector3f& p = dense[k].point_in_world;
      if ((p.array() < block.min_corner.array()).any() || (p.array() > block.max_corner.array()).any())
        fail(fmt::format("dense point {} lies outside its block's bounds", k));
    }
    if (!bounds_finite) fail(fmt::format("dense block {} has non-finite bounds", b));
  }
  if (expected_begin != num_points) fail("dense blocks do not cover the dense cloud");
  if (!reader.AtEnd()) fail("trailing bytes in the dense block index");
  index.FinishFrom(dense);
  return index;
}

}  // namespace dnd
