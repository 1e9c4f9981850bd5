#include "fusion/internal/view_grid.h"

#include <algorithm>
#include <array>
#include <cmath>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "core/error.h"

namespace dnd::internal {

namespace {

constexpr int64_t kMaxCells = 8'000'000;

struct Plane {
  Eigen::Vector3d normal;  // inside: normal . x + offset >= 0
  double offset;
};

// The volume's six planes in world coordinates.
std::array<Plane, 6> WorldPlanes(const ViewVolume& v, double* left, double* right, double* top, double* bottom) {
  *left = (-v.margin * v.width - v.cx) / v.fx;
  *right = ((1 + v.margin) * v.width - v.cx) / v.fx;
  *top = (-v.margin * v.height - v.cy) / v.fy;
  *bottom = ((1 + v.margin) * v.height - v.cy) / v.fy;
  const std::array<Plane, 6> in_cam = {{{Eigen::Vector3d(1, 0, -*left), 0.0},
                                        {Eigen::Vector3d(-1, 0, *right), 0.0},
                                        {Eigen::Vector3d(0, 1, -*top), 0.0},
                                        {Eigen::Vector3d(0, -1, *bottom), 0.0},
                                        {Eigen::Vector3d(0, 0, 1), 0.0},
                                        {Eigen::Vector3d(0, 0, -1), v.max_depth_m}}};
  // x_cam = R x_world + t, so n . x_cam + d = (R^T n) . x_world + (n . t + d).
  const Eigen::Matrix3d r = v.cam_from_world.RotationMatrix();
  const Eigen::Vector3d& t = v.cam_from_world.translation;
  std::array<Plane, 6> in_world;
  for (size_t k = 0; k < in_cam.size(); ++k)
    in_world[k] = {r.transpose() * in_cam[k].normal, in_cam[k].normal.dot(t) + in_cam[k].offset};
  return in_world;
}

}  // namespace

ViewGrid::ViewGrid(const std::vector<ViewVolume>& volumes, const Eigen::AlignedBox3d& bounds, double cell_m,
                   int max_cell_views)
    : cell_m_(cell_m) {
  if (!(cell_m > 0)) throw InputError(fmt::format("view grid: cell size must be > 0 m (got {})", cell_m));
  if (max_cell_views < 1)
    throw InputError(fmt::format("view grid: max_cell_views must be at least 1 (got {})", max_cell_views));
  if (bounds.isEmpty()) {
    start_.assign(1, 0);
    return;
  }
  origin_ = bounds.min();
  const Eigen::Vector3d size = bounds.max() - bounds.min();
  const double volume_cells = (size.array() / cell_m_ + 1.0).prod();
  if (volume_cells > kMaxCells) cell_m_ *= std::cbrt(volume_cells / kMaxCells) * 1.01;
  for (int a = 0; a < 3; ++a) dims_[a] = static_cast<int>(std::floor(size[a] / cell_m_)) + 1;
  const int64_t cells = static_cast<int64_t>(dims_[0]) * dims_[1] * dims_[2];

  std::vector<std::vector<int>> touched(volumes.size());
  tbb::parallel_for(size_t{0}, volumes.size(), [&](size_t v) { touched[v] = CellsTouched(volumes[v]); });
  // Counting sort by cube, views in index order: each cube's list comes out ascending.
  std::vector<int64_t> full_start(cells + 1, 0);
  for (const std::vector<int>& t : touched)
    for (int c : t) ++full_start[c + 1];
  for (int64_t c = 0; c < cells; ++c) full_start[c + 1] += full_start[c];
  std::vector<int> full(full_start[cells]);
  {
    std::vector<int64_t> fill(full_start.begin(), full_start.end() - 1);
    for (size_t v = 0; v < touched.size(); ++v) {
      for (int c : touched[v]) full[fill[c]++] = static_cast<int>(v);
      std::vector<int>().swap(touched[v]);
    }
  }
  start_.assign(cells + 1, 0);
  stride_.assign(cells, 1);
  views_.reserve(full.size());
  for (int64_t c = 0; c < cells; ++c) {
    const int* b = full.data() + full_start[c];
    const int* e = full.data() + full_start[c + 1];
    int stride = 1;
    int64_t kept = e - b;
    while (kept > max_cell_views) {
      stride *= 2;
      kept = std::count_if(b, e, [stride](int v) { return v % stride == 0; });
    }
    stride_[c] = stride;
    for (const int* v = b; v != e; ++v)
      if (*v % stride == 0) views_.push_back(*v);
    start_[c + 1] = static_cast<int64_t>(views_.size());
  }
}

std::vector<int> ViewGrid::CellsTouched(const ViewVolume& volume) const {
  double left, right, top, bottom;
  const std::array<Plane, 6> planes = WorldPlanes(volume, &left, &right, &top, &bottom);
  const Rigid3d world_from_cam = volume.cam_from_world.Inverse();
  const double z = volume.max_depth_m;
  Eigen::Vector3d lo = world_from_cam.translation, hi = lo;
  for (double x : {left * z, right * z})
    for (double y : {top * z, bottom * z}) {
      const Eigen::Vector3d corner = world_from_cam * Eigen::Vector3d(x, y, z);
      lo = lo.cwiseMin(corner);
      hi = hi.cwiseMax(corner);
    }
  Eigen::Vector3i first, last;
  for (int a = 0; a < 3; ++a) {
    first[a] = std::max(0, static_cast<int>(std::floor((lo[a] - origin_[a]) / cell_m_)));
    last[a] = std::min(dims_[a] - 1, static_cast<int>(std::floor((hi[a] - origin_[a]) / cell_m_)));
    if (first[a] > last[a]) return {};
  }
  std::vector<int> out;
  const double half = 0.5 * cell_m_;
  for (int iz = first[2]; iz <= last[2]; ++iz)
    for (int iy = first[1]; iy <= last[1]; ++iy)
      for (int ix = first[0]; ix <= last[0]; ++ix) {
        const Eigen::Vector3d centre = origin_ + cell_m_ * Eigen::Vector3d(ix + 0.5, iy + 0.5, iz + 0.5);
        // The box is outside when it lies wholly behind one plane.
        bool outside = false;
        for (const Plane& p : planes)
          if (p.normal.dot(centre) + p.offset + half * p.normal.cwiseAbs().sum() < 0) {
            outside = true;
            break;
          }
        if (!outside) out.push_back((iz * dims_[1] + iy) * dims_[0] + ix);
      }
  return out;
}

int ViewGrid::CellOf(const Eigen::Vector3d& point_in_world) const {
  if (stride_.empty()) return -1;
  int index[3];
  for (int a = 0; a < 3; ++a) {
    const double f = std::floor((point_in_world[a] - origin_[a]) / cell_m_);
    if (!(f >= 0 && f < dims_[a])) return -1;
    index[a] = static_cast<int>(f);
  }
  return (index[2] * dims_[1] + index[1]) * dims_[0] + index[0];
}

ViewList ViewGrid::Views(int cell) const {
  if (cell < 0) return {};
  return {views_.data() + start_[cell], views_.data() + start_[cell + 1]};
}

int ViewGrid::Stride(int cell) const { return cell < 0 ? 1 : stride_[cell]; }

}  // namespace dnd::internal
