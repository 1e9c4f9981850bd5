#include "depth/internal/free_space_grid.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <opencv2/core.hpp>

#include "core/rigid3.h"

namespace dnd::internal {
namespace {

// Per axis, the range of `values` without its lowest and highest 0.1 %: one MVS
// outlier kilometres away would otherwise stretch the grid (and coarsen it).
void RobustRange(std::vector<float> values, float* lo, float* hi) {
  const size_t n = values.size();
  const size_t k = n / 1000;
  std::nth_element(values.begin(), values.begin() + k, values.end());
  *lo = values[k];
  std::nth_element(values.begin(), values.begin() + (n - 1 - k), values.end());
  *hi = values[n - 1 - k];
}

}  // namespace

FreeSpaceGrid::FreeSpaceGrid(const MapBundle& map) {
  std::vector<Eigen::Vector3d> centers;
  centers.reserve(map.images.size());
  for (const MapImage& image : map.images) centers.push_back(CameraCenterInWorld(image.cam_from_world));
  std::vector<float> axis[3];
  for (const MapPoint& p : map.points)
    for (int a = 0; a < 3; ++a) axis[a].push_back(p.point_in_world[a]);
  for (const DensePoint& p : map.dense)
    if (!p.views.empty())
      for (int a = 0; a < 3; ++a) axis[a].push_back(p.point_in_world[a]);
  if (centers.empty() || axis[0].empty()) return;
  Eigen::Vector3d lo, hi;
  for (int a = 0; a < 3; ++a) {
    float point_lo, point_hi;
    RobustRange(axis[a], &point_lo, &point_hi);
    lo[a] = point_lo, hi[a] = point_hi;
    for (const Eigen::Vector3d& c : centers) lo[a] = std::min(lo[a], c[a]), hi[a] = std::max(hi[a], c[a]);
  }
  const Eigen::Vector3d extent = hi - lo;
  voxel_ = std::max(kVoxelSize, std::cbrt(extent.prod() / static_cast<double>(kMaxVoxels)));
  // Whole voxels over the range, one more on every side; the cube root above keeps
  // the count near kMaxVoxels, the loop makes sure.
  for (;; voxel_ *= 1.05) {
    origin_ = lo - Eigen::Vector3d::Constant(voxel_);
    for (int a = 0; a < 3; ++a) size_[a] = static_cast<int>(std::ceil(extent[a] / voxel_)) + 2;
    if (num_voxels() <= kMaxVoxels) break;
  }
  const int64_t words = (num_voxels() + 63) / 64;
  bits_ = std::make_unique<std::atomic<uint64_t>[]>(words);
  for (int64_t w = 0; w < words; ++w) bits_[w].store(0, std::memory_order_relaxed);

  const int num_sparse = static_cast<int>(map.points.size());
  cv::parallel_for_(cv::Range(0, static_cast<int>(map.images.size())), [&](const cv::Range& range) {
    for (int k = range.start; k < range.end; ++k)
      for (int32_t id : map.images[k].point_ids)
        if (id >= 0 && id < num_sparse) Carve(centers[k], map.points[id].point_in_world.cast<double>());
  });
  cv::parallel_for_(cv::Range(0, static_cast<int>(map.dense.size())), [&](const cv::Range& range) {
    for (int d = range.start; d < range.end; ++d)
      for (uint32_t k : map.dense[d].views)
        if (k < centers.size()) Carve(centers[k], map.dense[d].point_in_world.cast<double>());
  });
  for (int64_t w = 0; w < words; ++w) num_free_ += __builtin_popcountll(bits_[w].load(std::memory_order_relaxed));
}

template <typename Visit>
void FreeSpaceGrid::Traverse(const Eigen::Vector3d& from, const Eigen::Vector3d& to, double t_begin, double t_end,
                             Visit&& visit) const {
  const Eigen::Vector3d delta = to - from;
  const double length = delta.norm();
  if (!(length > 0) || size_.x() == 0) return;
  const Eigen::Vector3d d = delta / length;
  // Clip to the grid's box (slabs).
  for (int a = 0; a < 3; ++a) {
    const double lo = origin_[a], hi = origin_[a] + size_[a] * voxel_;
    if (std::abs(d[a]) < 1e-12) {
      if (from[a] < lo || from[a] >= hi) return;
      continue;
    }
    double t0 = (lo - from[a]) / d[a], t1 = (hi - from[a]) / d[a];
    if (t0 > t1) std::swap(t0, t1);
    t_begin = std::max(t_begin, t0);
    t_end = std::min(t_end, t1);
  }
  if (!(t_begin < t_end)) return;
  Eigen::Vector3i cell, step;
  Eigen::Vector3d t_next, t_delta;
  const Eigen::Vector3d start = (from + t_begin * d - origin_) / voxel_;
  for (int a = 0; a < 3; ++a) {
    cell[a] = std::clamp(static_cast<int>(std::floor(start[a])), 0, size_[a] - 1);
    if (std::abs(d[a]) < 1e-12) {
      step[a] = 0, t_next[a] = std::numeric_limits<double>::infinity(), t_delta[a] = t_next[a];
      continue;
    }
    step[a] = d[a] > 0 ? 1 : -1;
    const double boundary = origin_[a] + (cell[a] + (d[a] > 0 ? 1 : 0)) * voxel_;
    t_next[a] = (boundary - from[a]) / d[a];
    t_delta[a] = voxel_ / std::abs(d[a]);
  }
  const int64_t stride_y = size_.x(), stride_z = static_cast<int64_t>(size_.x()) * size_.y();
  double t = t_begin;
  while (true) {
    int a = 0;
    if (t_next[1] < t_next[a]) a = 1;
    if (t_next[2] < t_next[a]) a = 2;
    const double exit = std::min(t_next[a], t_end);
    const int64_t index = cell.x() + cell.y() * stride_y + cell.z() * stride_z;
    if (!visit(index, t, exit) || exit >= t_end) return;
    cell[a] += step[a];
    if (cell[a] < 0 || cell[a] >= size_[a]) return;
    t = t_next[a];
    t_next[a] += t_delta[a];
  }
}

void FreeSpaceGrid::Carve(const Eigen::Vector3d& from, const Eigen::Vector3d& to) {
  // Stop a voxel short of the point: its own voxel holds the surface.
  const double end = (to - from).norm() - voxel_;
  Traverse(from, to, 0.0, end, [&](int64_t voxel, double, double) {
    Set(bits_.get(), voxel);
    return true;
  });
}

bool FreeSpaceGrid::IsFree(const Eigen::Vector3d& point_in_world) const {
  if (size_.x() == 0) return false;
  const Eigen::Vector3d at = (point_in_world - origin_) / voxel_;
  Eigen::Vector3i cell;
  for (int a = 0; a < 3; ++a) {
    if (!(at[a] >= 0 && at[a] < size_[a])) return false;
    cell[a] = static_cast<int>(at[a]);
  }
  return Free(cell.x() + cell.y() * static_cast<int64_t>(size_.x()) +
              cell.z() * static_cast<int64_t>(size_.x()) * size_.y());
}

bool FreeSpaceGrid::CrossesUnseen(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                                  const UnseenTest& test) const {
  if (num_free_ == 0) return false;
  const double length = (to - from).norm();
  bool seen_free = false, blocked = false;
  double unseen = 0;  // metres of the current uncarved run, after carved space
  Traverse(from, to, test.margin, length - test.margin, [&](int64_t voxel, double enter, double exit) {
    if (Free(voxel)) {
      if (seen_free && unseen >= test.min_unseen) blocked = true;
      seen_free = true;
      unseen = 0;
    } else if (seen_free) {
      unseen += exit - enter;
    }
    return !blocked;
  });
  return blocked;
}

}  // namespace dnd::internal
