#pragma once
// The venue's floor plane, for ground-contact depth models: RANSAC (Fischler &
// Bolles 1981) over map points, restricted to planes whose normal is near the up
// direction implied by the mapping cameras (the mean of their -y axes in the world:
// image "up"), choosing the supported plane with (almost) no points below it.
#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "core/rigid3.h"

namespace dnd {

struct FloorPlaneOptions {
  double max_normal_angle_deg = 15.0;  // candidate normal vs camera up
  double inlier_distance_m = 0.03;
  double max_fraction_below = 0.03;    // points more than 3 x inlier distance below the plane
  int min_inliers = 50;
  int iterations = 500;
  uint64_t seed = 0;
};

struct FloorPlane {
  Eigen::Vector3d normal;  // unit, pointing up (into the venue)
  double offset = 0.0;     // plane: normal . x + offset = 0, metres
  int num_inliers = 0;
};

// The up direction implied by the cameras (unit), or nullopt without cameras.
std::optional<Eigen::Vector3d> CameraUpDirection(const std::vector<Rigid3d>& cam_from_world);

// nullopt when no plane with enough support is found (e.g. the floor is not mapped).
std::optional<FloorPlane> EstimateFloorPlane(const std::vector<Eigen::Vector3d>& points_in_world,
                                             const Eigen::Vector3d& up, const FloorPlaneOptions& options = {});

}  // namespace dnd
