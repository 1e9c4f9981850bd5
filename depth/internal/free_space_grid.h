#pragma once
// The space the map's observations saw empty (DESIGN.md §6, "Sparse prior"): a
// coarse voxel grid carved along the rays from each database camera to the points
// it observed, built once per map by the MapReprojector that holds it. The prior
// asks it whether the segment from the query camera to a drawn map point crosses
// space no mapping ray passed through while carved space lies on both sides of it:
// an obstacle the map never captured (an untextured pillar MVS gave no depth), with
// the map's wall behind it showing through.
#include <atomic>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "mapping/map_bundle.h"

namespace dnd::internal {

// What the query-side test asks of a segment (ReprojectOptions::free_space_*).
struct UnseenTest {
  double margin = 0.3;      // metres skipped at both ends of the segment
  double min_unseen = 0.3;  // metres of uncarved space, between carved voxels, that block
};

class FreeSpaceGrid {
 public:
  // Carves along the rays from each database image's centre to its observed
  // sparse points (MapImage::point_ids) and to the dense points whose views
  // include it (DensePoint::views); dense points without views carve nothing.
  // The grid spans the cameras and the points (their 0.1-99.9 % range per axis,
  // outliers aside) at kVoxelSize, coarser when that would exceed kMaxVoxels.
  // Copies nothing of the map: answers only for the map it was built from.
  explicit FreeSpaceGrid(const MapBundle& map);

  // Whether any ray was carved (a map without observations carves nothing).
  bool empty() const { return num_free_ == 0; }
  double voxel_size() const { return voxel_; }
  int64_t num_free() const { return num_free_; }
  int64_t num_voxels() const { return static_cast<int64_t>(size_.x()) * size_.y() * size_.z(); }
  // Whether the voxel holding `point_in_world` was carved (false outside the grid).
  bool IsFree(const Eigen::Vector3d& point_in_world) const;

  // Whether the segment from `from` to `to` (world frame), without `test.margin`
  // at either end, crosses at least `test.min_unseen` metres of uncarved voxels in
  // one run that carved voxels bound on both sides. Parts outside the grid count
  // as neither. Deterministic, thread-safe.
  bool CrossesUnseen(const Eigen::Vector3d& from, const Eigen::Vector3d& to, const UnseenTest& test) const;

  static constexpr double kVoxelSize = 0.1;       // metres
  static constexpr int64_t kMaxVoxels = 1 << 27;  // 16 MiB of bits

 private:
  // Calls visit(voxel index, t_enter, t_exit) for the voxels the segment
  // from + t * (to - from), t in [t_begin, t_end] (metres along it), crosses, in
  // order, while visit returns true (Amanatides & Woo, "A fast voxel traversal
  // algorithm for ray tracing", Eurographics 1987).
  template <typename Visit>
  void Traverse(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double t_begin, double t_end,
                Visit&& visit) const;
  void Carve(const Eigen::Vector3d& from, const Eigen::Vector3d& to);
  static void Set(std::atomic<uint64_t>* bits, int64_t voxel) {
    // Most voxels a ray crosses near its camera are set already: the plain load
    // saves most of the locked writes.
    const uint64_t bit = uint64_t{1} << (voxel & 63);
    if (!(bits[voxel >> 6].load(std::memory_order_relaxed) & bit))
      bits[voxel >> 6].fetch_or(bit, std::memory_order_relaxed);
  }
  bool Free(int64_t voxel) const { return (bits_[voxel >> 6].load(std::memory_order_relaxed) >> (voxel & 63)) & 1; }

  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();  // world position of the grid's corner
  Eigen::Vector3i size_ = Eigen::Vector3i::Zero();    // voxels per axis
  double voxel_ = kVoxelSize;
  int64_t num_free_ = 0;
  std::unique_ptr<std::atomic<uint64_t>[]> bits_;  // carved voxels, x fastest
};

}  // namespace dnd::internal
