#include "fusion/observing_views.h"

#include <cmath>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/error.h"

namespace dnd {

namespace {

void ValidateDepths(const std::vector<FusionView>& views) {
  for (size_t j = 0; j < views.size(); ++j) {
    const FusionView& v = views[j];
    if (v.depth.empty()) continue;
    if (v.depth.type() != CV_32FC1 || v.depth.cols != v.camera.width || v.depth.rows != v.camera.height)
      throw InputError(fmt::format("observing views: view {} depth must be CV_32FC1 of its camera size", j));
  }
}

// Depth of view v at the pixel where x projects (0 when outside, behind or empty),
// and x's own depth in v.
float DepthAtProjection(const FusionView& v, const Eigen::Vector3d& x, double* z) {
  const Eigen::Vector3d pc = v.cam_from_world * x;
  *z = pc.z();
  if (pc.z() <= 1e-6) return 0.f;
  const Eigen::Vector2d px = v.camera.ImgFromCam(pc);
  if (!std::isfinite(px.x()) || !std::isfinite(px.y())) return 0.f;
  const long u = std::lround(px.x()), w = std::lround(px.y());
  if (u < 0 || w < 0 || u >= v.depth.cols || w >= v.depth.rows) return 0.f;
  return v.depth.at<float>(static_cast<int>(w), static_cast<int>(u));
}

}  // namespace

std::vector<int> CountSeenThrough(const std::vector<FusionView>& views, double margin,
                                  const std::vector<FusedPoint>& points) {
  ValidateDepths(views);
  std::vector<int> count(points.size(), 0);
  tbb::parallel_for(tbb::blocked_range<size_t>(0, points.size()), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      const Eigen::Vector3d x = points[k].point_in_world.cast<double>();
      for (const FusionView& v : views) {
        if (v.depth.empty()) continue;
        double z;
        const float d = DepthAtProjection(v, x, &z);
        if (d > 0.f && z < d * (1.0 - margin)) ++count[k];
      }
    }
  });
  return count;
}

void AttachObservingViews(const std::vector<FusionView>& views, double max_relative_depth_error,
                          std::vector<FusedPoint>* points) {
  ValidateDepths(views);
  const double tolerance = max_relative_depth_error;
  tbb::parallel_for(tbb::blocked_range<size_t>(0, points->size()), [&](const tbb::blocked_range<size_t>& r) {
    for (size_t k = r.begin(); k < r.end(); ++k) {
      FusedPoint& p = (*points)[k];
      p.views.clear();
      const Eigen::Vector3d x = p.point_in_world.cast<double>();
      for (size_t j = 0; j < views.size(); ++j) {
        const FusionView& v = views[j];
        if (v.depth.empty()) continue;
        double z;
        const float d = DepthAtProjection(v, x, &z);
        if (d > 0.f && std::abs(z - d) <= tolerance * d) p.views.push_back(static_cast<int>(j));
      }
    }
  });
}

}  // namespace dnd
