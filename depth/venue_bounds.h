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
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/plane3d.h"
#include "core/rigid3.h"

namespace dnd {

// The ray r = (x, y, 1) through each pixel of `camera` (CV_32FC2 (x, y)), through its
// distortion model: both bounds need one per pixel, and inverting a distortion model
// pixel by pixel costs ~80 ms a 640x480 frame, so callers compute it once per camera.
cv::Mat PixelRays(const Camera& camera);

// Lowers every pixel of `depth` (CV_32F z-depth metres of `camera`) whose ray meets
// the ceiling plane nearer than its depth to the depth where it meets it. Pixels
// of 0 stay 0. A camera that is not beneath the ceiling (a wrong pose or plane)
// leaves the depth unchanged. Returns the number of pixels lowered. `rays`:
// PixelRays(camera), or empty to derive them here. Throws InputError when the depth
// (or given rays) does not have the camera's size.
int ClampDepthBelowCeiling(const Camera& camera, const Rigid3d& cam_from_world, const Plane3d& ceiling_in_world,
                           cv::Mat* depth, const cv::Mat& rays = cv::Mat());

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
  // The same test for points in one camera's frame, with the pose folded into the
  // cell axes once (the floor bound asks it for tens of thousands of pixels a frame).
  class InCamera {
   public:
    bool Contains(const Eigen::Vector3d& point_in_cam) const {
      return support_->ContainsCell(axis_u_.dot(point_in_cam) + offset_u_, axis_v_.dot(point_in_cam) + offset_v_);
    }

   private:
    friend class FloorSupport;
    const FloorSupport* support_ = nullptr;
    Eigen::Vector3d axis_u_, axis_v_;  // cell axes in the camera frame, over the cell size
    double offset_u_ = 0, offset_v_ = 0;
  };
  InCamera SeenFrom(const Rigid3d& cam_from_world) const;
  size_t NumCells() const { return num_cells_; }
  const Plane3d& plane() const { return plane_; }
  double tolerance_m() const { return tolerance_m_; }

 private:
  // The cell at plane coordinates (u, v) in cells (not yet floored).
  bool ContainsCell(double u, double v) const;
  Plane3d plane_;
  Eigen::Vector3d axis_u_ = Eigen::Vector3d::UnitX(), axis_v_ = Eigen::Vector3d::UnitY();
  double cell_m_ = 0.5;
  double tolerance_m_ = 0.1;
  // Floor cells as a bitmap over their bounding box (a lookup per bounded pixel);
  // a box too large for one (stray points kilometres away) keeps the sorted cell keys.
  int64_t i0_ = 0, j0_ = 0, rows_ = 0, cols_ = 0;
  std::vector<uint8_t> floor_;
  std::vector<int64_t> sorted_keys_;
  size_t num_cells_ = 0;
};

// Lowers every pixel of `depth` whose ray meets the floor plane, over a cell of
// `support`, nearer than its depth, and whose depth ends more than the support's
// tolerance below the plane, to the depth where it meets it. Pixels of 0 stay
// 0; a camera that is not above the floor leaves the depth unchanged. Returns the
// number of pixels lowered. `rays` and errors as ClampDepthBelowCeiling.
int ClampDepthAboveFloor(const Camera& camera, const Rigid3d& cam_from_world, const FloorSupport& support,
                         cv::Mat* depth, const cv::Mat& rays = cv::Mat());

}  // namespace dnd
