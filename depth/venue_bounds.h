#pragma once
// The venue's ceiling bounds the depth of every pixel whose ray rises towards it:
// nothing is seen through a ceiling. Ceilings are mostly untextured and far, so
// the map covers little of them (tiny seed 1: 15 % of the query pixels that show
// the ceiling have a prior point), and a completion extrapolates there from
// whatever lies below, often metres too far. The ceiling plane comes from the map
// (mapping/floor_plane.h: the supported level plane with no points above it,
// manifest "ceiling_plane"); maps without one are left as they are.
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

}  // namespace dnd
