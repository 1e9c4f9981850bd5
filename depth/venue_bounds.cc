#include "depth/venue_bounds.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <unordered_map>
#include <unordered_set>
#include <utility>

#include <Eigen/Geometry>

#include "core/error.h"

namespace dnd {

namespace {

void CheckDepth(const Camera& camera, const cv::Mat* depth, const char* bound) {
  if (!depth || depth->type() != CV_32FC1 || depth->cols != camera.width || depth->rows != camera.height)
    throw InputError(std::string(bound) + ": depth must be CV_32F of the camera's size (" +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height) + ")");
}

// Lowers each pixel whose depth ends more than `excess_m` beyond `plane_in_cam` (the
// camera on its positive side) to the plane's intersection with its ray, where
// keep(ray, bound) says so; the ray is x = z r with r = (x, y, 1), so its parameter
// is the z-depth. Returns the pixels lowered.
template <class Keep>
int LowerToPlane(const Camera& camera, const Plane3d& plane_in_cam, double excess_m, const cv::Mat& given_rays,
                 cv::Mat* depth, Keep keep) {
  if (!given_rays.empty() && (given_rays.type() != CV_32FC2 || given_rays.size() != depth->size()))
    throw InputError("venue bound: pixel rays must be CV_32FC2 of the camera's size");
  // Without distortion the ray is linear in the pixel.
  const cv::Mat rays = !given_rays.empty() || !camera.HasDistortion() ? given_rays : PixelRays(camera);
  const double fx = camera.FocalX(), fy = camera.FocalY(), cx = camera.PrincipalX(), cy = camera.PrincipalY();
  const Eigen::Vector3d n = plane_in_cam.normal();
  const double d = plane_in_cam.offset(), beyond = d + excess_m;
  int lowered = 0;
  for (int v = 0; v < depth->rows; ++v) {
    float* row = depth->ptr<float>(v);
    const cv::Vec2f* ray_row = rays.empty() ? nullptr : rays.ptr<cv::Vec2f>(v);
    const double y = (v - cy) / fy;
    for (int u = 0; u < depth->cols; ++u) {
      // The end point z r lies n . (z r) + d from the plane: beyond it by more than
      // excess_m when z (-n . r) > d + excess_m (which needs n . r < 0: a ray towards it).
      const double rx = ray_row ? ray_row[u][0] : (u - cx) / fx, ry = ray_row ? ray_row[u][1] : y;
      const double toward = -(n.x() * rx + n.y() * ry + n.z());
      if (!(row[u] > 0 && row[u] * toward > beyond)) continue;  // no depth (0) stays none
      const Eigen::Vector3d r(rx, ry, 1.0);
      const double bound = d / toward;
      if (!keep(r, bound)) continue;
      row[u] = static_cast<float>(bound);
      ++lowered;
    }
  }
  return lowered;
}

}  // namespace

cv::Mat PixelRays(const Camera& camera) {
  cv::Mat rays(camera.height, camera.width, CV_32FC2);
  for (int v = 0; v < camera.height; ++v) {
    cv::Vec2f* row = rays.ptr<cv::Vec2f>(v);
    for (int u = 0; u < camera.width; ++u) {
      const Eigen::Vector3d r = camera.CamFromImg(Eigen::Vector2d(u, v));
      row[u] = cv::Vec2f(static_cast<float>(r.x() / r.z()), static_cast<float>(r.y() / r.z()));
    }
  }
  return rays;
}

int ClampDepthBelowCeiling(const Camera& camera, const Rigid3d& cam_from_world, const Plane3d& ceiling_in_world,
                           cv::Mat* depth, const cv::Mat& rays) {
  CheckDepth(camera, depth, "ceiling bound");
  const Plane3d ceiling_in_cam = cam_from_world * ceiling_in_world;
  // The camera centre's height beneath the ceiling.
  if (!(ceiling_in_cam.offset() > 0)) return 0;
  return LowerToPlane(camera, ceiling_in_cam, 0.0, rays, depth, [](const Eigen::Vector3d&, double) { return true; });
}

bool FloorSupportOptions::Check(std::string* why) const {
  auto fail = [&](const char* m) {
    if (why) *why = m;
    return false;
  };
  if (!(cell_m > 0) || !std::isfinite(cell_m)) return fail("floor support: cell_m must be > 0");
  if (!(on_plane_m > 0)) return fail("floor support: on_plane_m must be > 0");
  if (!(hole_below_m > on_plane_m)) return fail("floor support: hole_below_m must be > on_plane_m");
  if (min_points < 1) return fail("floor support: min_points must be >= 1");
  if (grow_cells < 0) return fail("floor support: grow_cells must be >= 0");
  if (!(tolerance_m >= 0) || !std::isfinite(tolerance_m)) return fail("floor support: tolerance_m must be >= 0");
  return true;
}

namespace {

// Cell (i, j) as one key; venues span far fewer than 2^31 cells a side.
int64_t CellKey(int64_t i, int64_t j) { return (i << 32) ^ (j & 0xffffffffLL); }
std::pair<int64_t, int64_t> CellIj(int64_t key) { return {key >> 32, static_cast<int32_t>(key & 0xffffffffLL)}; }

}  // namespace

FloorSupport FloorSupport::FromPoints(const Plane3d& floor_in_world, const std::vector<Eigen::Vector3f>& points_in_world,
                                      const FloorSupportOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  FloorSupport support;
  support.plane_ = floor_in_world;
  support.cell_m_ = options.cell_m;
  support.tolerance_m_ = options.tolerance_m;
  // Any two axes across the normal.
  const Eigen::Vector3d n = floor_in_world.normal();
  support.axis_u_ = n.unitOrthogonal();
  support.axis_v_ = n.cross(support.axis_u_).normalized();
  auto cell_of = [&](const Eigen::Vector3d& x) {
    return CellKey(static_cast<int64_t>(std::floor(support.axis_u_.dot(x) / support.cell_m_)),
                   static_cast<int64_t>(std::floor(support.axis_v_.dot(x) / support.cell_m_)));
  };
  std::unordered_map<int64_t, int> on_floor;
  std::unordered_set<int64_t> holes;
  for (const Eigen::Vector3f& p : points_in_world) {
    const Eigen::Vector3d x = p.cast<double>();
    if (!x.allFinite()) continue;
    const double height = floor_in_world.SignedDistance(x);
    if (std::abs(height) <= options.on_plane_m)
      ++on_floor[cell_of(x)];
    else if (height < -options.hole_below_m)
      holes.insert(cell_of(x));
  }
  std::unordered_set<int64_t> cells;
  for (const auto& [key, count] : on_floor) {
    if (count < options.min_points || holes.count(key)) continue;
    const auto [i, j] = CellIj(key);
    for (int64_t di = -options.grow_cells; di <= options.grow_cells; ++di)
      for (int64_t dj = -options.grow_cells; dj <= options.grow_cells; ++dj) {
        const int64_t k = CellKey(i + di, j + dj);
        if (!holes.count(k)) cells.insert(k);
      }
  }
  if (cells.empty()) return support;
  int64_t i1 = std::numeric_limits<int64_t>::min(), j1 = i1;
  support.i0_ = support.j0_ = std::numeric_limits<int64_t>::max();
  for (int64_t key : cells) {
    const auto [i, j] = CellIj(key);
    support.i0_ = std::min(support.i0_, i), support.j0_ = std::min(support.j0_, j);
    i1 = std::max(i1, i), j1 = std::max(j1, j);
  }
  support.rows_ = i1 - support.i0_ + 1;
  support.cols_ = j1 - support.j0_ + 1;
  support.num_cells_ = cells.size();
  constexpr int64_t kMaxBitmapCells = int64_t{1} << 24;  // 16 MB: 2 km x 2 km of 0.5 m cells
  if (support.rows_ > kMaxBitmapCells / support.cols_) {
    support.sorted_keys_.assign(cells.begin(), cells.end());
    std::sort(support.sorted_keys_.begin(), support.sorted_keys_.end());
    return support;
  }
  support.floor_.assign(static_cast<size_t>(support.rows_ * support.cols_), 0);
  for (int64_t key : cells) {
    const auto [i, j] = CellIj(key);
    support.floor_[static_cast<size_t>((i - support.i0_) * support.cols_ + (j - support.j0_))] = 1;
  }
  return support;
}

bool FloorSupport::ContainsCell(double u, double v) const {
  if (num_cells_ == 0) return false;
  const double fi = std::floor(u), fj = std::floor(v);
  if (!sorted_keys_.empty()) {
    if (!(std::abs(fi) < 2e9 && std::abs(fj) < 2e9)) return false;
    return std::binary_search(sorted_keys_.begin(), sorted_keys_.end(),
                              CellKey(static_cast<int64_t>(fi), static_cast<int64_t>(fj)));
  }
  const double i = fi - static_cast<double>(i0_), j = fj - static_cast<double>(j0_);
  if (!(i >= 0 && j >= 0 && i < static_cast<double>(rows_) && j < static_cast<double>(cols_))) return false;
  return floor_[static_cast<size_t>(i) * static_cast<size_t>(cols_) + static_cast<size_t>(j)] != 0;
}

bool FloorSupport::Contains(const Eigen::Vector3d& point_in_world) const {
  return ContainsCell(axis_u_.dot(point_in_world) / cell_m_, axis_v_.dot(point_in_world) / cell_m_);
}

FloorSupport::InCamera FloorSupport::SeenFrom(const Rigid3d& cam_from_world) const {
  // u(world point) = axis_u . (R^T p + C) / cell = (R axis_u / cell) . p + axis_u . C / cell.
  const Eigen::Matrix3d R = cam_from_world.RotationMatrix();
  const Eigen::Vector3d centre = cam_from_world.Inverse().translation;
  InCamera view;
  view.support_ = this;
  view.axis_u_ = R * axis_u_ / cell_m_;
  view.axis_v_ = R * axis_v_ / cell_m_;
  view.offset_u_ = axis_u_.dot(centre) / cell_m_;
  view.offset_v_ = axis_v_.dot(centre) / cell_m_;
  return view;
}

int ClampDepthAboveFloor(const Camera& camera, const Rigid3d& cam_from_world, const FloorSupport& support,
                         cv::Mat* depth, const cv::Mat& rays) {
  CheckDepth(camera, depth, "floor bound");
  if (support.NumCells() == 0) return 0;
  const Plane3d floor_in_cam = cam_from_world * support.plane();
  // The camera centre's height above the floor.
  if (!(floor_in_cam.offset() > 0)) return 0;
  const FloorSupport::InCamera floor = support.SeenFrom(cam_from_world);
  // Ends more than the tolerance below the plane, over floor the map shows.
  return LowerToPlane(camera, floor_in_cam, support.tolerance_m(), rays, depth,
                      [&](const Eigen::Vector3d& r, double bound) { return floor.Contains(r * bound); });
}

}  // namespace dnd
