#include "localize/internal/gather_correspondences.h"

#include <unordered_map>

namespace dnd::internal {

GatheredCorrespondences MergeImageMatches(const std::vector<std::vector<DescriptorMatch>>& matches,
                                          const std::vector<const std::vector<int32_t>*>& point_ids,
                                          const std::vector<cv::KeyPoint>& keypoints,
                                          const std::vector<MapPoint>& map_points) {
  struct Candidate {
    int keypoint;
    float distance;
  };
  GatheredCorrespondences out;
  std::unordered_map<int32_t, Candidate> by_point;
  std::vector<int32_t> point_order;
  for (size_t r = 0; r < matches.size(); ++r) {
    out.matches_per_image.push_back(static_cast<int>(matches[r].size()));
    for (const DescriptorMatch& dm : matches[r]) {
      const int32_t point_id = (*point_ids[r])[dm.database_index];
      auto it = by_point.find(point_id);
      if (it == by_point.end()) {
        by_point.emplace(point_id, Candidate{dm.query_index, dm.distance});
        point_order.push_back(point_id);
      } else if (dm.distance < it->second.distance) {
        it->second = Candidate{dm.query_index, dm.distance};
      }
    }
  }
  out.pixels.reserve(point_order.size());
  out.points_in_world.reserve(point_order.size());
  for (int32_t id : point_order) {
    const cv::Point2f& pt = keypoints[by_point[id].keypoint].pt;
    out.pixels.emplace_back(pt.x, pt.y);
    out.points_in_world.push_back(map_points[id].point_in_world.cast<double>());
  }
  return out;
}

}  // namespace dnd::internal
