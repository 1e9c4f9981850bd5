#pragma once
// Which views of a recording can see a world position, without asking every view:
// a uniform grid of cubes over the positions to be looked up, each cube listing the
// views whose viewing volume touches it. The transient test puts each sample to the
// views that can vote on it; asking all N views made the test O(N^2) in the run's
// length (issue 22 item 1), the grid makes a look-up O(views listed there).
//
// The listing is conservative: a view whose volume holds a position is listed in the
// position's cube (the cube's box is tested against the volume's planes, so some
// views whose volume only passes near the cube are listed too). A dense run of one
// venue lists ever more views per cube; a cube that would list more than
// `max_cell_views` keeps only the views whose index is a multiple of its stride, the
// smallest power of two that brings it under the cap. Strides are powers of two so
// that the kept sets nest: a view kept at stride s is kept in every cube of a
// smaller stride.
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/rigid3.h"

namespace dnd::internal {

// A view's viewing volume: the pinhole frustum through its image widened by `margin`
// of the image size on each side (distortion moves pixels by less), from the camera
// centre to z-depth `max_depth_m` in the camera.
struct ViewVolume {
  Rigid3d cam_from_world;
  double fx = 1, fy = 1, cx = 0, cy = 0;  // pixels, fx and fy > 0
  int width = 1, height = 1;              // pixels
  double margin = 0.25;                   // share of the image size
  double max_depth_m = 10.0;
};

// The views listed in one cube: indices into the volumes, ascending.
struct ViewList {
  const int* begin_ = nullptr;
  const int* end_ = nullptr;
  const int* begin() const { return begin_; }
  const int* end() const { return end_; }
  int size() const { return static_cast<int>(end_ - begin_); }
};

class ViewGrid {
 public:
  // Cubes of `cell_m` metres over `bounds` (world; larger cubes when the box would
  // need more than 8 million; an empty box lists nothing). Throws InputError when
  // cell_m <= 0 or max_cell_views < 1.
  ViewGrid(const std::vector<ViewVolume>& volumes, const Eigen::AlignedBox3d& bounds, double cell_m,
           int max_cell_views);

  // The cube of a position; -1 outside the box.
  int CellOf(const Eigen::Vector3d& point_in_world) const;
  ViewList Views(int cell) const;  // empty for -1
  int Stride(int cell) const;      // 1 for -1

  double cell_m() const { return cell_m_; }

 private:
  std::vector<int> CellsTouched(const ViewVolume& volume) const;

  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  double cell_m_ = 1.0;
  Eigen::Vector3i dims_ = Eigen::Vector3i::Zero();
  std::vector<int64_t> start_;  // per cube, into views_ (one more than cubes)
  std::vector<int> views_;
  std::vector<int> stride_;     // per cube
};

}  // namespace dnd::internal
