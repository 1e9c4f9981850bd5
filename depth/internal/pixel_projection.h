#pragma once
// Camera::ImgFromCam for the depth prior's inner loop (depth/reproject_map.cc),
// which projects about a million points per query: the model's intrinsics read
// once, the distortion inlined. The same arithmetic as core/camera.cc, operation
// for operation, so the pixels are the same bits (tested against ImgFromCam in
// tests/depth/pixel_projection_test.cc); FULL_OPENCV goes through ImgFromCam.
#include <cmath>
#include <cstdint>

#include <Eigen/Core>

#include "core/camera.h"

namespace dnd::internal {

class PixelProjection {
 public:
  explicit PixelProjection(const Camera& camera)
      : camera_(&camera),
        fx_(camera.FocalX()),
        fy_(camera.FocalY()),
        cx_(camera.PrincipalX()),
        cy_(camera.PrincipalY()) {
    const auto param = [&](size_t i) { return i < camera.params.size() ? camera.params[i] : 0.0; };
    switch (camera.model) {
      case CameraModel::kSimplePinhole:
      case CameraModel::kPinhole:
        kind_ = kLinear;
        break;
      case CameraModel::kSimpleRadial:
        kind_ = kSimpleRadial, k1_ = param(3);
        break;
      case CameraModel::kRadial:
        kind_ = kRadial, k1_ = param(3), k2_ = param(4);
        break;
      case CameraModel::kOpenCV:
        kind_ = kOpenCV, k1_ = param(4), k2_ = param(5), p1_ = param(6), p2_ = param(7);
        break;
      default:
        kind_ = kGeneric;
    }
  }

  // The pixel of `point_in_cam` (z > 0), as Camera::ImgFromCam gives it.
  Eigen::Vector2d operator()(const Eigen::Vector3d& point_in_cam) const {
    if (kind_ == kGeneric) return camera_->ImgFromCam(point_in_cam);
    const double u = point_in_cam.x() / point_in_cam.z(), v = point_in_cam.y() / point_in_cam.z();
    double du = u, dv = v;
    if (kind_ != kLinear) {
      const double u2 = u * u, v2 = v * v, uv_ = u * v, r2 = u2 + v2;
      if (kind_ == kOpenCV) {
        const double radial = 1.0 + k1_ * r2 + k2_ * r2 * r2;
        du = u * radial + 2.0 * p1_ * uv_ + p2_ * (r2 + 2.0 * u2);
        dv = v * radial + 2.0 * p2_ * uv_ + p1_ * (r2 + 2.0 * v2);
      } else {
        const double radial = kind_ == kSimpleRadial ? k1_ * r2 : k1_ * r2 + k2_ * r2 * r2;
        du = u * (1.0 + radial), dv = v * (1.0 + radial);
      }
    }
    return {fx_ * du + cx_, fy_ * dv + cy_};
  }

 private:
  enum Kind : uint8_t { kLinear, kSimpleRadial, kRadial, kOpenCV, kGeneric };
  const Camera* camera_;
  Kind kind_ = kGeneric;
  double fx_, fy_, cx_, cy_;
  double k1_ = 0, k2_ = 0, p1_ = 0, p2_ = 0;
};

// std::lround for |x| < 2^31 (rounds halves away from zero), without the library
// call: x - trunc(x) is exact, so the comparison with 0.5 decides as lround does.
inline int RoundToPixel(double x) {
  const int whole = static_cast<int>(x);  // truncates
  const double rest = x - whole;
  return whole + (rest >= 0.5) - (rest <= -0.5);
}

}  // namespace dnd::internal
