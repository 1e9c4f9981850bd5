#pragma once
// A step of the depth prior (MapReprojector::Reproject) between the z-buffer and
// the prior's images: the z-buffer's winners whose segment from the query camera
// crosses space the map's observations never saw, with carved space on both sides
// (FreeSpaceGrid::CrossesUnseen), are withheld: an obstacle the map did not
// capture stands in front of them.
#include <cstdint>

#include <opencv2/core.hpp>

#include "depth/internal/free_space_grid.h"
#include "depth/internal/project_candidates.h"
#include "mapping/map_bundle.h"

namespace dnd::internal {

// Clears (sets to 0) the pixels of `zbuffer` whose winner (`winner`, a candidate
// index) is behind unseen space; each distinct winner's segment is walked once.
// Only dense points with observing views (MVS) are tested unless `all_points`.
// Returns the number of pixels cleared.
int64_t WithholdBehindUnseen(const MapBundle& map, const QueryView& view, const Candidates& candidates,
                             const FreeSpaceGrid& grid, const UnseenTest& test, bool all_points, const cv::Mat& winner,
                             cv::Mat* zbuffer);

}  // namespace dnd::internal
