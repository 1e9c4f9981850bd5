#pragma once
// dnd map's transient test on --source depth recordings (fusion/transient_removal.h):
// mover masks, unlifted keypoints, removed sparse and dense points.
#include <vector>

#include <opencv2/core.hpp>

#include "mapping/internal/build_image.h"

namespace dnd::internal {

// The transient test's per-pixel part (fusion/transient_removal.h): each image's
// mover mask; then each lifted keypoint the recording saw through is unlifted (it
// would put the recording's people into the map). The test's views move to `views`, for the
// point test that follows.
void FindMovers(std::vector<BuildImage>* images, const MapBuildOptions& options,
                std::vector<TransientView>* views, MapBuildReport::Transients* report);

// Removes the sparse points the recording saw through, renumbering the keypoints'
// point ids. Returns how many were removed.
int64_t RemoveTransientPoints(const std::vector<TransientView>& views, const TransientTestOptions& options,
                              std::vector<MapPoint>* points, std::vector<std::vector<int32_t>>* point_ids);

int64_t RemoveTransientDense(const std::vector<TransientView>& views, const TransientTestOptions& options,
                             std::vector<DensePoint>* dense);

// A mover mask as the bundle stores it: 16-bit instances, one per connected region.
cv::Mat MoverInstances(const cv::Mat& mask);

}  // namespace dnd::internal
