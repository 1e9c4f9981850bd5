#pragma once
// The venue's ceiling bounds the depth of every pixel whose ray rises towards it:
// nothing is seen through a ceiling. Ceilings are mostly untextured and far, so
// the map covers little of them (tiny seed 1: 15 % of the query pixels that show
// the ceiling have a prior point), and a completion extrapolates there from
// whatever lies below, often metres too far. The ceiling plane comes from the map
// (mapping/floor_plane.h: the supported level plane with no points above it,
// manifest "ceiling_plane"); maps without one are left as they are.
//
// The floor bounds the depth in the same way where the map shows that the floor is
// there: a completion that lacks prior points on the floor (a map from images alone,
// whose MVS leaves plain or low-parallax floor empty) extrapolates it from what
// stands further away. A real floor has holes the plane does not show (the tracks
// beside a platform, a stairwell, an atrium), so the bound holds only over the cells
// of the plane that hold map points on it and none well below it (FloorSupport).
#include <cstdint>
#include <string>
#include <unordered_set>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/plane3d.h"
#include "core/rigid3.h"

namespace dnd {

// Lowers every pixel of `depth` (CV_32F z-depth metres of `camera`) whose ray meets
// the ceiling plane nearer than its depth to the depth where it meets it. Pixels
// of 0 stay 0. A camera that is not beneath the ceiling (a wrong pose or plane)
// leaves the depth unchanged. Returns the number of pixels lowered. Throws
// InputError when the depth does not have the camera's size.
int ClampDepthBelowCeiling(const Camera& camera, const Rigid3d& cam_from_world, const Plane3d& ceiling_in_world,
                           cv::Mat* depth);

struct FloorSupportOptions {
  double cell_m = 0.5;      // grid over the floor plane
  double on_plane_m = 0.05; // a map point this near the plane lies on the floor
  int min_points = 2;       // points on the floor that make a cell floor
  // A cell with a map point this far below the plane is a hole (tracks, stairs
  // down, the level below an atrium): never floor, and not grown into.
  double hole_below_m = 0.2;
  int grow_cells = 1;       // floor cells also cover this many cells around them
  // The plane is known to a few centimetres (the Bonn crowd's sensor map puts it 5 cm
  // above the floor): depth that ends less than this below it is left as it is.
  double tolerance_m = 0.1;
  bool Check(std::string* why) const;
};

// The cells of the floor plane where the map shows the floor.
class FloorSupport {
 public:
  FloorSupport() = default;  // no cell: bounds nothing
  // From the map's points (sparse and dense, world frame). Throws InputError when the
  // options fail Check.
  static FloorSupport FromPoints(const Plane3d& floor_in_world, const std::vector<Eigen::Vector3f>& points_in_world,
                                 const FloorSupportOptions& options = {});
  // Whether a point of the plane (world frame) lies over a floor cell.
  bool Contains(const Eigen::Vector3d& point_in_world) const;
  size_t NumCells() const { return cells_.size(); }
  const Plane3d& plane() const { return plane_; }
  double tolerance_m() const { return tolerance_m_; }

 private:
  int64_t CellOf(const Eigen::Vector3d& point_in_world) const;
  Plane3d plane_;
  Eigen::Vector3d axis_u_ = Eigen::Vector3d::UnitX(), axis_v_ = Eigen::Vector3d::UnitY();
  double cell_m_ = 0.5;
  double tolerance_m_ = 0.1;
  std::unordered_set<int64_t> cells_;
};

// Lowers every pixel of `depth` whose ray meets the floor plane, over a cell of
// `support`, nearer than its depth, and whose depth ends more than the support's
// tolerance below the plane, to the depth where it meets it. Pixels of 0 stay
// 0; a camera that is not above the floor leaves the depth unchanged. Returns the
// number of pixels lowered. Throws InputError when the depth does not have the
// camera's size.
int ClampDepthAboveFloor(const Camera& camera, const Rigid3d& cam_from_world, const FloorSupport& support,
                         cv::Mat* depth);

}  // namespace dnd
