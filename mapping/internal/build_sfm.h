#pragma once
// dnd map --source sfm: COLMAP's database, matching, triangulation or mapping, and
// the model read back into map points (mapping/build_map.cc calls it).
#include <utility>
#include <vector>

#include "datasets/kapture.h"
#include "mapping/internal/build_image.h"

namespace dnd::internal {

// What COLMAP made of the database images, in metres.
struct SfmOutput {
  std::vector<MapPoint> points;
  std::vector<std::vector<int32_t>> point_ids;  // per build image
  std::vector<char> registered;                 // per build image: in COLMAP's model
  std::vector<Rigid3d> cam_from_world;          // per build image (metric)
  int64_t two_view_dropped = 0;                 // two-image points under min_two_view_angle_deg
};

// The largest angle (degrees) between the rays from `point` to any two of `centres`.
double TriangulationAngleDeg(const Eigen::Vector3d& point, const std::vector<Eigen::Vector3d>& centres);

SfmOutput RunSfm(std::vector<BuildImage>& images, const Kapture& kapture, const fs::path& kapture_dir, bool known,
                 const std::vector<std::pair<int, int>>& pairs, const MapBuildOptions& options,
                 MapBuildReport* report, StageClock* clock);

}  // namespace dnd::internal
