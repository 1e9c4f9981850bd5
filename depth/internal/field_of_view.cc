#include "depth/internal/field_of_view.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace dnd::internal {

FieldOfView ComputeFieldOfView(const Camera& camera) {
  FieldOfView fov{std::numeric_limits<double>::max(), std::numeric_limits<double>::lowest(),
                  std::numeric_limits<double>::max(), std::numeric_limits<double>::lowest()};
  const int steps = 32;
  const double w = camera.width - 1, h = camera.height - 1;
  for (int i = 0; i <= steps; ++i) {
    const double s = static_cast<double>(i) / steps;
    const Eigen::Vector2d border[4] = {{s * w, 0.0}, {s * w, h}, {0.0, s * h}, {w, s * h}};
    for (const auto& pixel : border) {
      const Eigen::Vector3d ray = camera.CamFromImg(pixel);
      // A border pixel beyond the distortion model's reach does not round-trip.
      if (!ray.allFinite() || (camera.ImgFromCam(ray) - pixel).norm() > 0.5) continue;
      fov.x_min = std::min(fov.x_min, ray.x());
      fov.x_max = std::max(fov.x_max, ray.x());
      fov.y_min = std::min(fov.y_min, ray.y());
      fov.y_max = std::max(fov.y_max, ray.y());
    }
  }
  if (fov.x_min > fov.x_max || fov.y_min > fov.y_max) {  // no usable border: no limit
    const double inf = std::numeric_limits<double>::infinity();
    return {-inf, inf, -inf, inf};
  }
  // 5 % margin: splatting reaches a pixel or two beyond the border anyway.
  const double mx = 0.05 * (fov.x_max - fov.x_min), my = 0.05 * (fov.y_max - fov.y_min);
  fov.x_min -= mx, fov.x_max += mx, fov.y_min -= my, fov.y_max += my;
  return fov;
}

FoldFreeCells::FoldFreeCells(const Camera& camera, const FieldOfView& fov) : fov_(fov) {
  if (!std::isfinite(fov.x_min) || !camera.HasDistortion()) return;
  const double step_x = (fov.x_max - fov.x_min) / (kCellsX * kSamples);
  const double step_y = (fov.y_max - fov.y_min) / (kCellsY * kSamples);
  const int nx = kCellsX * kSamples + 1, ny = kCellsY * kSamples + 1;
  std::vector<uint8_t> sample_ok(static_cast<size_t>(nx) * ny);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const Eigen::Vector3d point(fov.x_min + i * step_x, fov.y_min + j * step_y, 1.0);
      const Eigen::Vector3d ray = camera.CamFromImg(camera.ImgFromCam(point));
      sample_ok[j * nx + i] = ray.allFinite() && std::abs(ray.x() - point.x()) + std::abs(ray.y() - point.y()) <= 1e-6;
    }
  free_.assign(kCellsX * kCellsY, 1);
  for (int cy = 0; cy < kCellsY; ++cy)
    for (int cx = 0; cx < kCellsX; ++cx)
      for (int j = 0; j <= kSamples; ++j)
        for (int i = 0; i <= kSamples; ++i)
          if (!sample_ok[(cy * kSamples + j) * nx + cx * kSamples + i]) free_[cy * kCellsX + cx] = 0;
  scale_x_ = kCellsX / (fov.x_max - fov.x_min);
  scale_y_ = kCellsY / (fov.y_max - fov.y_min);
}

}  // namespace dnd::internal
