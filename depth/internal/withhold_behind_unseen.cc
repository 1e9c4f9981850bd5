#include "depth/internal/withhold_behind_unseen.h"

#include <vector>

#include "depth/internal/map_visibility.h"

namespace dnd::internal {

int64_t WithholdBehindUnseen(const MapBundle& map, const QueryView& view, const Candidates& candidates,
                             const FreeSpaceGrid& grid, const UnseenTest& test, bool all_points, const cv::Mat& winner,
                             cv::Mat* zbuffer) {
  const MapPoints points(map);
  const int num_sparse = static_cast<int>(map.points.size());
  // Only the winners are walked: a point every pixel hides costs nothing.
  std::vector<uint8_t> is_winner(candidates.projected.size(), 0);
  std::vector<int> winners;
  for (int v = 0; v < zbuffer->rows; ++v) {
    const float* z_row = zbuffer->ptr<float>(v);
    const int* id_row = winner.ptr<int>(v);
    for (int u = 0; u < zbuffer->cols; ++u) {
      const int c = id_row[u];
      if (z_row[u] == 0.f || c < 0 || is_winner[c]) continue;
      is_winner[c] = 1;
      const int index = candidates.projected[c].index;
      if (all_points || (index >= num_sparse && points.modeled(index))) winners.push_back(c);
    }
  }
  std::vector<uint8_t> behind(candidates.projected.size(), 0);
  cv::parallel_for_(cv::Range(0, static_cast<int>(winners.size())), [&](const cv::Range& range) {
    for (int w = range.start; w < range.end; ++w) {
      const int c = winners[w];
      const Eigen::Vector3d point_in_world = points.position(candidates.projected[c].index).cast<double>();
      behind[c] = grid.CrossesUnseen(view.center, point_in_world, test) ? 1 : 0;
    }
  });
  int64_t cleared = 0;
  for (int v = 0; v < zbuffer->rows; ++v) {
    float* z_row = zbuffer->ptr<float>(v);
    const int* id_row = winner.ptr<int>(v);
    for (int u = 0; u < zbuffer->cols; ++u)
      if (z_row[u] != 0.f && id_row[u] >= 0 && behind[id_row[u]]) z_row[u] = 0.f, ++cleared;
  }
  return cleared;
}

}  // namespace dnd::internal
