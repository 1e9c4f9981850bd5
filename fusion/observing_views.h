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

// Free-space test: a view whose depth map, where the point projects, is farther
// than the point by more than `margin` (relative) looked through the point's
// position, so it saw that space empty. Returns per point the number of views that
// saw through it: points floating in front of surfaces (a foreground plane fattened
// over the background beside it, a person who walked by) collect such views, points
// on surfaces do not.
std::vector<int> CountSeenThrough(const std::vector<FusionView>& views, double margin,
                                  const std::vector<FusedPoint>& points);

}  // namespace dnd
