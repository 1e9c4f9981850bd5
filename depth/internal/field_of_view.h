#pragma once
// Where a camera's image reaches on the normalised image plane (FieldOfView), and
// where inside it the camera's distortion does not fold (FoldFreeCells): what the
// depth prior tests each point against before and after projecting it.
#include <algorithm>
#include <cstdint>
#include <vector>

#include "core/camera.h"

namespace dnd::internal {

// Bounds of the normalised image plane that the image covers, with a margin. High
// order distortion polynomials (FULL_OPENCV's rational model) fold back outside
// the calibrated field of view, so a point far outside it can land inside the
// image; comparing its undistorted coordinates against the field of view first
// keeps such points out.
struct FieldOfView {
  double x_min, x_max, y_min, y_max;
};

// From 32 samples along each border of the image, 5 % margin; unbounded (infinite
// limits) when no border pixel round-trips through the camera model.
FieldOfView ComputeFieldOfView(const Camera& camera);

// Where in the field of view the camera's distortion does not fold, so that points
// there need no per-point fold test (an iterative unprojection, most of the cost
// of projecting a point through a distorted camera). The field of view is cut into
// kCellsX x kCellsY cells of the normalised image plane; a cell is fold-free when
// each of its (kSamples + 1)^2 sample points, corners and edges included,
// unprojects to its own ray. The distortion polynomials are smooth, so a fold
// cannot pass between samples a few thousandths of the field of view apart and
// leave them all intact, except within about that distance of a fold line, where a
// neighbouring cell's samples fail. Building one costs ~13k unprojections.
class FoldFreeCells {
 public:
  FoldFreeCells(const Camera& camera, const FieldOfView& fov);
  // Whether normalised coordinates (x, y), inside the field of view, are in a
  // fold-free cell. False for every point of an undistorted camera (it needs no test).
  // Inline: it is asked once per point of a distorted camera.
  bool Contains(double x, double y) const {
    if (free_.empty()) return false;
    const int cx = std::clamp(static_cast<int>((x - fov_.x_min) * scale_x_), 0, kCellsX - 1);
    const int cy = std::clamp(static_cast<int>((y - fov_.y_min) * scale_y_), 0, kCellsY - 1);
    return free_[cy * kCellsX + cx] != 0;
  }

 private:
  static constexpr int kCellsX = 32, kCellsY = 24, kSamples = 4;
  FieldOfView fov_;
  std::vector<uint8_t> free_;  // per cell; empty: none known
  double scale_x_ = 0, scale_y_ = 0;
};

}  // namespace dnd::internal
