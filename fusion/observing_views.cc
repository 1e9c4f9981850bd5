#include "fusion/observing_views.h"

#include <cmath>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/error.h"

namespace dnd {

void AttachObservingViews(const std::vector<FusionView>& views, double max_relative_depth_error,
                          std::vector<FusedPoint>* points) {
  for (size_t j = 0; j < views.size(); ++j) {
    const FusionView& v = views[j];
    if (v.depth.empty()) continue;
    if (v.depth.type() != CV_32FC1 || v.depth.cols != v.camera.width || v.depth.rows != v.camera.height)
      throw InputError(fmt::format("observing views: view {} depth must be CV_32FC1 of its camera size", j));
  }
  const double tolerance = max_relative_depth_error;
  tbb::parallel_for(tbb::blocked_range<size_t>(0, points->size()), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      FusedPoint& p = (*points)[k];
      p.views.clear();
      const Eigen::Vector3d x = p.point_in_world.cast<double>();
      for (size_t j = 0; j < views.size(); ++j) {
        const FusionView& v = views[j];
        if (v.depth.empty()) continue;
        const Eigen::Vector3d pc = v.cam_from_world * x;
        if (pc.z() <= 1e-6) continue;
        const Eigen::Vector2d px = v.camera.ImgFromCam(pc);
        if (!std::isfinite(px.x()) || !std::isfinite(px.y())) continue;
        const long u = std::lround(px.x()), w = std::lround(px.y());
        if (u < 0 || w < 0 || u >= v.depth.cols || w >= v.depth.rows) continue;
        const float d = v.depth.at<float>(static_cast<int>(w), static_cast<int>(u));
        if (d > 0.f && std::abs(pc.z() - d) <= tolerance * d) p.views.push_back(static_cast<int>(j));
      }
    }
  });
}

}  // namespace dnd
