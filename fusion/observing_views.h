#pragma once
// Which views see each point of a fused cloud: view j sees point X when X projects
// inside j, in front of it, onto a pixel whose depth agrees with X's depth in j
// (relative tolerance). With the views' own depth maps this is visibility as the
// recording established it, occlusions included, for every view (not only the
// neighbours fusion compared against). Consumers use it like the observations of a
// sparse map point: a point observed only from one side of a wall is not seen
// through it from the other.
#include <vector>

#include "fusion/depth_fusion.h"

namespace dnd {

// Fills FusedPoint::views (ascending view indices) for every point; views whose
// depth map is empty are skipped. Same input -> same output; runs on the TBB pool.
// Throws InputError when a depth map does not match its camera.
void AttachObservingViews(const std::vector<FusionView>& views, double max_relative_depth_error,
                          std::vector<FusedPoint>* points);

}  // namespace dnd
