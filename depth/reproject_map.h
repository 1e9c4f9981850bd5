#pragma once
// The sparse depth prior (DESIGN.md §6): the map's points projected at a pose
// through the camera model, z-buffered with a small splat radius, points seen
// through surfaces dropped.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct ReprojectOptions {
  int splat_radius = 1;           // pixels; each point writes a (2r+1)^2 square, nearest wins
  double see_through_ratio = 0.1; // a point farther than (1+ratio) x the local minimum depth
                                  // in its neighbourhood is behind a surface: dropped
  int see_through_window = 7;     // pixels, neighbourhood for that test
  // Surfaces a sparse map samples coarsely still hide what is behind them: each
  // point also occludes a square of half-size focal * footprint / depth pixels
  // (capped at max_footprint_px), and points farther than (1+ratio) x the nearest
  // footprint covering them are dropped. 0 disables this test.
  double occlusion_footprint = 0.1;  // metres, about the map's point spacing on a surface
  int max_footprint_px = 16;         // pixels
  double min_depth = 0.1;         // metres
  double max_depth = 50.0;        // metres
  bool use_dense = true;          // also project map.dense when present
  bool Check(std::string* why) const;
};

struct SparsePrior {
  cv::Mat depth;   // CV_32F metres, 0 = none
  cv::Mat mask;    // CV_8U 255 where depth > 0
  cv::Mat color;   // CV_8UC3 BGR colour of the map point that won the pixel
  cv::Mat point_id;  // CV_32S index into map.points (-1 none; dense points: -2)
  int num_points = 0;  // distinct map points that survived
};

SparsePrior ReprojectMap(const MapBundle& map, const Camera& camera,
                         const Rigid3d& cam_from_world, const ReprojectOptions& options = {});

}  // namespace dnd
