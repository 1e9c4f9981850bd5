#pragma once
// The venue's floor plane, for ground-contact depth models: RANSAC (Fischler &
// Bolles 1981) over map points, restricted to planes whose normal is near the up
// direction implied by the mapping cameras (the mean of their -y axes in the world:
// image "up"), choosing the supported plane with (almost) no points below it.
// The ceiling is the highest supported level plane. Nothing is seen through a
// ceiling, so it bounds the depth of every pixel whose ray rises (depth/venue_bounds.h).
#include <cstdint>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "core/plane3d.h"
#include "core/rigid3.h"
#include "mapping/map_bundle.h"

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
  Plane3d plane;  // normal pointing into the venue (up for a floor, down for a ceiling)
  int num_inliers = 0;
};

// The up direction implied by the cameras (unit), or nullopt without cameras.
std::optional<Eigen::Vector3d> CameraUpDirection(const std::vector<Rigid3d>& cam_from_world);

// nullopt when no plane with enough support is found (e.g. the floor is not mapped).
std::optional<FloorPlane> EstimateFloorPlane(const std::vector<Eigen::Vector3d>& points_in_world,
                                             const Eigen::Vector3d& up, const FloorPlaneOptions& options = {});

// The ceiling: the highest level band of the points' heights above `floor` (bins of
// options.inlier_distance_m) that stands out of the walls' share: twice the median
// of the bins 0.06-0.18 m below it, and in it and the bin below at least
// max(min_inliers, 0.05 % of the points) more than the walls give. At most
// options.max_fraction_below of the points higher than min_height_m may lie above
// it (a kiosk roof is no ceiling); it lies at least `min_height_m` above the floor
// (desks, shelves and partition tops are lower, and a camera sees over them), is
// parallel to the floor at the median height of the points in and beside the
// band, and has every camera centre of `camera_centres` beneath it. nullopt when
// the ceiling is not mapped.
std::optional<FloorPlane> EstimateCeilingPlane(const std::vector<Eigen::Vector3d>& points_in_world,
                                               const FloorPlane& floor,
                                               const std::vector<Eigen::Vector3d>& camera_centres,
                                               double min_height_m = 2.2, const FloorPlaneOptions& options = {});

// The floor (EstimateFloorPlane, up from CameraUpDirection) and, with a floor, the
// ceiling (EstimateCeilingPlane under the camera centres) of a map: what a map build
// and a merge of partition maps record. Either is nullopt when not found.
struct VenuePlanes {
  std::optional<FloorPlane> floor, ceiling;
};
VenuePlanes FitVenuePlanes(const std::vector<Eigen::Vector3d>& points_in_world,
                           const std::vector<Rigid3d>& cam_from_world);

// The map manifest's keys of the venue's planes, [nx, ny, nz, d] (core/plane3d.h:
// PlaneToJson, PlaneFromJson), normal into the venue; MapBundle::Save and Load write
// and read them as MapBundle::floor_in_world and ceiling_in_world.
inline constexpr const char* kFloorPlaneKey = "floor_plane";
inline constexpr const char* kCeilingPlaneKey = "ceiling_plane";

// Records the planes found as the map's floor_in_world and ceiling_in_world; a plane
// not found is reset, so that a refit (a merge of partition maps) never keeps a stale one.
void SetVenuePlanes(const VenuePlanes& planes, MapBundle* map);

}  // namespace dnd
