#include <cmath>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "mapping/mvs/internal.h"

namespace dnd::mvs_internal {

cv::Mat CountConsistentViews(const WorkingView& ref, const DepthNormalMap& ref_map,
                             const std::vector<const WorkingView*>& neighbors,
                             const std::vector<const DepthNormalMap*>& neighbor_maps, double max_reproj_px,
                             double max_rel_depth) {
  const int w = ref.camera.width, h = ref.camera.height;
  cv::Mat count(h, w, CV_8UC1, cv::Scalar(0));
  struct Pair {
    Eigen::Matrix3d R;  // src_from_ref
    Eigen::Vector3d t;
    const WorkingView* view;
    const DepthNormalMap* map;
  };
  std::vector<Pair> pairs;
  const Eigen::Matrix3d R_ref = ref.cam_from_world.RotationMatrix();
  for (size_t k = 0; k < neighbors.size() && k < neighbor_maps.size(); ++k) {
    if (!neighbor_maps[k] || neighbor_maps[k]->depth.empty()) continue;
    const Eigen::Matrix3d R = neighbors[k]->cam_from_world.RotationMatrix() * R_ref.transpose();
    pairs.push_back({R, neighbors[k]->cam_from_world.translation - R * ref.cam_from_world.translation, neighbors[k],
                     neighbor_maps[k]});
  }
  const double max_err2 = max_reproj_px * max_reproj_px;
  tbb::parallel_for(tbb::blocked_range<int>(0, h), [&](const tbb::blocked_range<int>& r) {
    for (int y = r.begin(); y < r.end(); ++y)
      for (int x = 0; x < w; ++x) {
        const float d = ref_map.depth.at<float>(y, x);
        if (!(d > 0.f)) continue;
        const Eigen::Vector3d point = ref.K_inv * Eigen::Vector3d(x, y, 1.0) * d;
        int n = 0;
        for (const Pair& p : pairs) {
          const Eigen::Vector3d ps = p.R * point + p.t;
          if (ps.z() <= 1e-6) continue;
          const Eigen::Vector3d q = p.view->K * ps;
          const int u = static_cast<int>(std::lround(q.x() / q.z())), v = static_cast<int>(std::lround(q.y() / q.z()));
          if (u < 0 || v < 0 || u >= p.view->camera.width || v >= p.view->camera.height) continue;
          const float ds = p.map->depth.at<float>(v, u);
          if (!(ds > 0.f)) continue;
          const Eigen::Vector3d back = p.R.transpose() * (p.view->K_inv * Eigen::Vector3d(u, v, 1.0) * ds - p.t);
          if (back.z() <= 1e-6) continue;
          if (std::abs(back.z() - d) > max_rel_depth * d) continue;
          const Eigen::Vector3d pr = ref.K * back;
          const double ex = pr.x() / pr.z() - x, ey = pr.y() / pr.z() - y;
          if (ex * ex + ey * ey <= max_err2) ++n;
        }
        count.at<uint8_t>(y, x) = static_cast<uint8_t>(std::min(n, 255));
      }
  });
  return count;
}

}  // namespace dnd::mvs_internal
