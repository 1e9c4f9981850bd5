#pragma once
// Image-to-image matches lifted to 2D-3D through the database keypoints' point ids
// and merged over the retrieved images (the localiser's first correspondences).
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "localize/matching.h"
#include "mapping/map_bundle.h"

namespace dnd::internal {

struct GatheredCorrespondences {
  std::vector<Eigen::Vector2d> pixels;           // the query keypoint
  std::vector<Eigen::Vector3d> points_in_world;  // the map point it sees
  std::vector<int> matches_per_image;            // 2D-2D matches per retrieved image
};

// `matches[r]` are the matches of the query against retrieved image r, whose
// indexed rows see the points `point_ids[r]` (rows of `map_points`). A point
// matched more than once keeps its closest descriptor (the earlier match on a
// tie); points come in first-seen order (retrieval order, then match order), so the
// result does not depend on which thread matched which image.
GatheredCorrespondences MergeImageMatches(const std::vector<std::vector<DescriptorMatch>>& matches,
                                          const std::vector<const std::vector<int32_t>*>& point_ids,
                                          const std::vector<cv::KeyPoint>& keypoints,
                                          const std::vector<MapPoint>& map_points);

}  // namespace dnd::internal
