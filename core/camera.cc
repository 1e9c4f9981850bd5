#include "core/camera.h"

#include <cmath>
#include <sstream>

#include <Eigen/LU>

#include "core/error.h"

namespace dnd {
namespace {

struct ModelInfo {
  CameraModel model;
  const char* name;
  int num_params;
};

constexpr ModelInfo kModels[] = {
    {CameraModel::kSimplePinhole, "SIMPLE_PINHOLE", 3}, {CameraModel::kPinhole, "PINHOLE", 4},
    {CameraModel::kSimpleRadial, "SIMPLE_RADIAL", 4},   {CameraModel::kRadial, "RADIAL", 5},
    {CameraModel::kOpenCV, "OPENCV", 8},                {CameraModel::kFullOpenCV, "FULL_OPENCV", 12},
};

bool SingleFocal(CameraModel m) {
  return m == CameraModel::kSimplePinhole || m == CameraModel::kSimpleRadial || m == CameraModel::kRadial;
}

}  // namespace

std::string CameraModelToString(CameraModel model) {
  for (const auto& info : kModels)
    if (info.model == model) return info.name;
  throw InternalError("unknown camera model enum");
}

CameraModel CameraModelFromString(const std::string& name) {
  for (const auto& info : kModels)
    if (name == info.name) return info.model;
  throw InputError("unknown camera model '" + name +
                   "' (expected SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV or FULL_OPENCV)");
}

int CameraModelNumParams(CameraModel model) {
  for (const auto& info : kModels)
    if (info.model == model) return info.num_params;
  throw InternalError("unknown camera model enum");
}

Camera Camera::Pinhole(int width, int height, double fx, double fy, double cx, double cy) {
  Camera camera;
  camera.model = CameraModel::kPinhole;
  camera.width = width;
  camera.height = height;
  camera.params = {fx, fy, cx, cy};
  return camera;
}

Camera Camera::FromModel(const std::string& model_name, int width, int height,
                         const std::vector<double>& params) {
  Camera camera;
  camera.model = CameraModelFromString(model_name);
  camera.width = width;
  camera.height = height;
  camera.params = params;
  camera.Validate(model_name + " camera");
  return camera;
}

double Camera::FocalX() const { return params.at(0); }
double Camera::FocalY() const { return SingleFocal(model) ? params.at(0) : params.at(1); }
double Camera::PrincipalX() const { return SingleFocal(model) ? params.at(1) : params.at(2); }
double Camera::PrincipalY() const { return SingleFocal(model) ? params.at(2) : params.at(3); }

bool Camera::HasDistortion() const {
  const size_t first = SingleFocal(model) ? 3 : 4;
  for (size_t i = first; i < params.size(); ++i)
    if (params[i] != 0.0) return true;
  return false;
}

Eigen::Vector2d Camera::Distort(const Eigen::Vector2d& uv) const {
  const double u = uv.x(), v = uv.y();
  const double u2 = u * u, v2 = v * v, uv_ = u * v, r2 = u2 + v2;
  switch (model) {
    case CameraModel::kSimplePinhole:
    case CameraModel::kPinhole:
      return uv;
    case CameraModel::kSimpleRadial: {
      const double radial = params[3] * r2;
      return uv * (1.0 + radial);
    }
    case CameraModel::kRadial: {
      const double radial = params[3] * r2 + params[4] * r2 * r2;
      return uv * (1.0 + radial);
    }
    case CameraModel::kOpenCV: {
      const double k1 = params[4], k2 = params[5], p1 = params[6], p2 = params[7];
      const double radial = 1.0 + k1 * r2 + k2 * r2 * r2;
      return {u * radial + 2.0 * p1 * uv_ + p2 * (r2 + 2.0 * u2),
              v * radial + 2.0 * p2 * uv_ + p1 * (r2 + 2.0 * v2)};
    }
    case CameraModel::kFullOpenCV: {
      const double k1 = params[4], k2 = params[5], p1 = params[6], p2 = params[7];
      const double k3 = params[8], k4 = params[9], k5 = params[10], k6 = params[11];
      const double r4 = r2 * r2, r6 = r4 * r2;
      const double radial = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6);
      return {u * radial + 2.0 * p1 * uv_ + p2 * (r2 + 2.0 * u2),
              v * radial + 2.0 * p2 * uv_ + p1 * (r2 + 2.0 * v2)};
    }
  }
  return uv;
}

namespace {
// Numeric Jacobian of Distort (central differences). The distortion functions
// are smooth polynomials/rationals, so a 1e-7 step gives ~1e-9 accuracy, which
// is all Newton and the pose refinement need.
Eigen::Matrix2d DistortionJacobian(const Camera& camera, const Eigen::Vector2d& uv) {
  constexpr double kStep = 1e-7;
  Eigen::Matrix2d J;
  for (int i = 0; i < 2; ++i) {
    Eigen::Vector2d d = Eigen::Vector2d::Zero();
    d[i] = kStep;
    J.col(i) = (camera.Distort(uv + d) - camera.Distort(uv - d)) / (2.0 * kStep);
  }
  return J;
}
}  // namespace

Eigen::Vector2d Camera::Undistort(const Eigen::Vector2d& distorted) const {
  if (!HasDistortion()) return distorted;
  // Newton on f(x) = Distort(x) - distorted, from x0 = distorted (COLMAP's
  // IterativeUndistortion does the same); converges in a few steps inside the
  // image, where the distortion is monotonic.
  Eigen::Vector2d x = distorted;
  for (int iter = 0; iter < 100; ++iter) {
    const Eigen::Vector2d residual = Distort(x) - distorted;
    if (residual.squaredNorm() < 1e-26) break;
    const Eigen::Matrix2d J = DistortionJacobian(*this, x);
    const Eigen::Vector2d step = J.fullPivLu().solve(residual);
    x -= step;
    if (step.squaredNorm() < 1e-28) break;
  }
  return x;
}

Eigen::Vector2d Camera::ImgFromCam(const Eigen::Vector3d& point_in_cam) const {
  const Eigen::Vector2d uv(point_in_cam.x() / point_in_cam.z(), point_in_cam.y() / point_in_cam.z());
  const Eigen::Vector2d d = Distort(uv);
  return {FocalX() * d.x() + PrincipalX(), FocalY() * d.y() + PrincipalY()};
}

Eigen::Vector2d Camera::ImgFromCam(const Eigen::Vector3d& p, Eigen::Matrix<double, 2, 3>* jacobian) const {
  const Eigen::Vector2d pixel = ImgFromCam(p);
  if (jacobian) {
    const double iz = 1.0 / p.z();
    const Eigen::Vector2d uv(p.x() * iz, p.y() * iz);
    Eigen::Matrix<double, 2, 3> duv_dp;
    duv_dp << iz, 0, -p.x() * iz * iz, 0, iz, -p.y() * iz * iz;
    const Eigen::Matrix2d J_dist = HasDistortion() ? DistortionJacobian(*this, uv) : Eigen::Matrix2d::Identity();
    Eigen::Matrix2d F = Eigen::Matrix2d::Zero();
    F(0, 0) = FocalX();
    F(1, 1) = FocalY();
    *jacobian = F * J_dist * duv_dp;
  }
  return pixel;
}

Eigen::Vector3d Camera::CamFromImg(const Eigen::Vector2d& pixel) const {
  const Eigen::Vector2d distorted((pixel.x() - PrincipalX()) / FocalX(), (pixel.y() - PrincipalY()) / FocalY());
  const Eigen::Vector2d uv = Undistort(distorted);
  return {uv.x(), uv.y(), 1.0};
}

Eigen::Matrix3d Camera::CalibrationMatrix() const {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity();
  K(0, 0) = FocalX();
  K(1, 1) = FocalY();
  K(0, 2) = PrincipalX();
  K(1, 2) = PrincipalY();
  return K;
}

Camera Camera::Scaled(int new_width, int new_height) const {
  Camera scaled = *this;
  const double sx = static_cast<double>(new_width) / width;
  const double sy = static_cast<double>(new_height) / height;
  scaled.width = new_width;
  scaled.height = new_height;
  // Pixel centres: x_new + 0.5 = (x_old + 0.5) * s, so c_new = (c_old + 0.5) * s - 0.5.
  if (SingleFocal(model)) {
    scaled.params[0] *= 0.5 * (sx + sy);
    scaled.params[1] = (params[1] + 0.5) * sx - 0.5;
    scaled.params[2] = (params[2] + 0.5) * sy - 0.5;
  } else {
    scaled.params[0] *= sx;
    scaled.params[1] *= sy;
    scaled.params[2] = (params[2] + 0.5) * sx - 0.5;
    scaled.params[3] = (params[3] + 0.5) * sy - 0.5;
  }
  return scaled;
}

void Camera::Validate(const std::string& what) const {
  if (width <= 0 || height <= 0)
    throw InputError(what + ": image size must be positive, got " + std::to_string(width) + "x" +
                     std::to_string(height));
  const int expected = CameraModelNumParams(model);
  if (static_cast<int>(params.size()) != expected)
    throw InputError(what + ": " + CameraModelToString(model) + " takes " + std::to_string(expected) +
                     " parameters, got " + std::to_string(params.size()));
  for (double p : params)
    if (!std::isfinite(p)) throw InputError(what + ": non-finite camera parameter");
  if (FocalX() <= 0 || FocalY() <= 0) throw InputError(what + ": focal length must be positive");
}

std::string Camera::ToString() const {
  std::ostringstream out;
  out.precision(17);
  out << CameraModelToString(model) << " " << width << " " << height;
  for (double p : params) out << " " << p;
  return out.str();
}

Camera ParseCameraLine(const std::string& line, const std::string& file, int line_number) {
  std::istringstream in(line);
  std::string model;
  int width = 0, height = 0;
  if (!(in >> model >> width >> height))
    throw InputError(file, line_number, "expected 'MODEL WIDTH HEIGHT PARAMS...', got '" + line + "'");
  std::vector<double> params;
  double value;
  while (in >> value) params.push_back(value);
  if (!in.eof()) throw InputError(file, line_number, "non-numeric camera parameter in '" + line + "'");
  try {
    return Camera::FromModel(model, width, height, params);
  } catch (const InputError& e) {
    throw InputError(file, line_number, e.what());
  }
}

}  // namespace dnd
