#include "depth/venue_bounds.h"

#include <cmath>
#include <string>
#include <unordered_map>

#include <Eigen/Geometry>

#include "core/error.h"

namespace dnd {

namespace {

void CheckDepth(const Camera& camera, const cv::Mat* depth, const char* bound) {
  if (!depth || depth->type() != CV_32FC1 || depth->cols != camera.width || depth->rows != camera.height)
    throw InputError(std::string(bound) + ": depth must be CV_32F of the camera's size (" +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height) + ")");
}

// Lowers each pixel with depth to `plane_in_cam`'s intersection with its ray where
// that is nearer and keep(ray, depth, bound) says so; the ray is x = z r with
// r = (x, y, 1), so its parameter is the z-depth. Returns the pixels lowered.
template <class Keep>
int LowerToPlane(const Camera& camera, const Plane3d& plane_in_cam, cv::Mat* depth, Keep keep) {
  // Without distortion the ray is linear in the pixel; CamFromImg is the general path.
  const bool distorted = camera.HasDistortion();
  const double fx = camera.FocalX(), fy = camera.FocalY(), cx = camera.PrincipalX(), cy = camera.PrincipalY();
  int lowered = 0;
  for (int v = 0; v < depth->rows; ++v) {
    float* row = depth->ptr<float>(v);
    for (int u = 0; u < depth->cols; ++u) {
      if (!(row[u] > 0)) continue;
      const Eigen::Vector3d r = distorted ? camera.CamFromImg(Eigen::Vector2d(u, v))
                                          : Eigen::Vector3d((u - cx) / fx, (v - cy) / fy, 1.0);
      const std::optional<double> bound = plane_in_cam.IntersectRay(Eigen::Vector3d::Zero(), r);
      if (!bound || !(row[u] > *bound) || !keep(r, row[u], *bound)) continue;
      row[u] = static_cast<float>(*bound);
      ++lowered;
    }
  }
  return lowered;
}

}  // namespace

int ClampDepthBelowCeiling(const Camera& camera, const Rigid3d& cam_from_world, const Plane3d& ceiling_in_world,
                           cv::Mat* depth) {
  CheckDepth(camera, depth, "ceiling bound");
  const Plane3d ceiling_in_cam = cam_from_world * ceiling_in_world;
  // The camera centre's height beneath the ceiling.
  if (!(ceiling_in_cam.offset() > 0)) return 0;
  return LowerToPlane(camera, ceiling_in_cam, depth, [](const Eigen::Vector3d&, double, double) { return true; });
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

}  // namespace

int64_t FloorSupport::CellOf(const Eigen::Vector3d& point_in_world) const {
  const int64_t i = static_cast<int64_t>(std::floor(axis_u_.dot(point_in_world) / cell_m_));
  const int64_t j = static_cast<int64_t>(std::floor(axis_v_.dot(point_in_world) / cell_m_));
  return CellKey(i, j);
}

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
  std::unordered_map<int64_t, int> on_floor;
  std::unordered_set<int64_t> holes;
  for (const Eigen::Vector3f& p : points_in_world) {
    const Eigen::Vector3d x = p.cast<double>();
    if (!x.allFinite()) continue;
    const double height = floor_in_world.SignedDistance(x);
    if (std::abs(height) <= options.on_plane_m)
      ++on_floor[support.CellOf(x)];
    else if (height < -options.hole_below_m)
      holes.insert(support.CellOf(x));
  }
  auto ij = [](int64_t key) { return std::pair<int64_t, int64_t>(key >> 32, static_cast<int32_t>(key & 0xffffffffLL)); };
  for (const auto& [key, count] : on_floor) {
    if (count < options.min_points || holes.count(key)) continue;
    const auto [i, j] = ij(key);
    for (int64_t di = -options.grow_cells; di <= options.grow_cells; ++di)
      for (int64_t dj = -options.grow_cells; dj <= options.grow_cells; ++dj) {
        const int64_t k = CellKey(i + di, j + dj);
        if (!holes.count(k)) support.cells_.insert(k);
      }
  }
  return support;
}

bool FloorSupport::Contains(const Eigen::Vector3d& point_in_world) const {
  return !cells_.empty() && cells_.count(CellOf(point_in_world)) > 0;
}

int ClampDepthAboveFloor(const Camera& camera, const Rigid3d& cam_from_world, const FloorSupport& support,
                         cv::Mat* depth) {
  CheckDepth(camera, depth, "floor bound");
  if (support.NumCells() == 0) return 0;
  const Plane3d floor_in_cam = cam_from_world * support.plane();
  // The camera centre's height above the floor.
  if (!(floor_in_cam.offset() > 0)) return 0;
  const Rigid3d world_from_cam = cam_from_world.Inverse();
  return LowerToPlane(camera, floor_in_cam, depth, [&](const Eigen::Vector3d& r, double z, double bound) {
    // Ends more than the tolerance below the plane, over floor the map shows.
    return -floor_in_cam.SignedDistance(r * z) > support.tolerance_m() &&
           support.Contains(world_from_cam * (r * bound));
  });
}

}  // namespace dnd
