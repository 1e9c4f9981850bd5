#pragma once
// A picture of a map bundle's point cloud for the report: an oblique orthographic
// view (the venue seen from above and to the side), z-buffered, coloured by height
// (core ColorizeDepth's colour map, with a legend) or by the points' own colours,
// with the mapping cameras' centres drawn on top.
#include <opencv2/core.hpp>

#include "mapping/map_bundle.h"

namespace dnd {

struct MapPictureOptions {
  int width = 720;            // pixels
  int height = 480;           // pixels (plus the legend when colouring by height)
  double elevation_deg = 55;  // view direction below the horizon (90 = bird's eye)
  double azimuth_deg = 30;    // rotation about the up axis from the cloud's main horizontal axis
  bool color_by_height = true;  // false: the points' RGB colours
  int splat_radius = 1;       // pixels
  bool draw_cameras = true;   // mapping camera centres as white dots
  int max_points = 400000;    // larger clouds are subsampled with a fixed stride
};

// The venue's up axis in world coordinates, estimated from the database cameras
// (mean of their image-up directions, which suits upright mapping rigs); falls back
// to the cloud's direction of least spread when the map has no images.
Eigen::Vector3d EstimateUpAxis(const MapBundle& map);

// Renders sparse and dense points. Returns a BGR image; a map without points gives
// a grey picture that says so.
cv::Mat RenderMapPicture(const MapBundle& map, const MapPictureOptions& options = {});

}  // namespace dnd
