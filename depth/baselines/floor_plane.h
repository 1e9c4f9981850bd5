#pragma once
// The venue's floor plane, for ground-contact reasoning (people stand on it).
// Plane convention: n . x + d = 0 with n the unit up axis, so signed height of a
// point above the floor = n . x + d.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/plane3d.h"

namespace dnd {

struct FloorHistogramOptions {
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  // world up (the synthetic venue's convention)
  double cell_size = 0.25;         // metres; points are grouped in cubes for local normals
  int min_points_per_cell = 6;     // fewer: no normal for that cell
  double max_normal_angle_deg = 12.0;  // a cell is horizontal when its normal is this close to up
  double height_bin = 0.03;        // metres; height histogram resolution
  double min_peak_fraction = 0.3;  // the lowest height peak with at least this fraction of the
                                   // strongest one is the floor (ceilings and tables are above)
  int min_support = 20;            // horizontal points needed to trust an estimate
  bool Check(std::string* why) const;
};

// Estimates the floor from 3-D points in world coordinates: points whose local
// normal (PCA over their cell) is close to `up` vote for their height; the lowest
// well-supported height wins, and the plane is refitted (least squares) to the
// points near it, keeping the tilt only when it stays within 5 degrees of up.
// Returns nullopt when too few horizontal points exist.
std::optional<Eigen::Vector4d> EstimateFloorPlane(const std::vector<Eigen::Vector3d>& points_in_world,
                                                  const FloorHistogramOptions& options = {});

// The z = 0 plane with up = +z (the synthetic venue's convention).
Plane3d DefaultFloorPlane();

}  // namespace dnd
