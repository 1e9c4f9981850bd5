#include "core/plane3d.h"

#include <cmath>

#include <fmt/format.h>
#include <Eigen/Eigenvalues>

#include "core/error.h"

namespace dnd {

Plane3d::Plane3d(const Eigen::Vector3d& normal, double offset) {
  const double length = normal.norm();
  if (!(length > 1e-12) || !std::isfinite(length) || !std::isfinite(offset))
    throw InputError(fmt::format("plane: normal ({}, {}, {}) with offset {} is no plane", normal.x(), normal.y(),
                                 normal.z(), offset));
  normal_ = normal / length;
  offset_ = offset / length;
}

Plane3d Plane3d::FromCoefficients(const Eigen::Vector4d& coefficients) {
  return Plane3d(coefficients.head<3>(), coefficients[3]);
}

Plane3d Plane3d::ThroughPoint(const Eigen::Vector3d& normal, const Eigen::Vector3d& point) {
  const Plane3d unit(normal, 0.0);
  Plane3d plane = unit;
  plane.offset_ = -unit.normal_.dot(point);
  return plane;
}

Plane3d Plane3d::Flipped() const {
  Plane3d flipped = *this;
  flipped.normal_ = -normal_;
  flipped.offset_ = -offset_;
  return flipped;
}

Plane3d Plane3d::OrientedTowards(const Eigen::Vector3d& direction) const {
  return normal_.dot(direction) < 0 ? Flipped() : *this;
}

std::optional<double> Plane3d::IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) const {
  // Along the ray the signed distance changes by n . direction per unit of s.
  const double rate = normal_.dot(direction);
  if (!(std::abs(rate) > 1e-12 * direction.norm())) return std::nullopt;
  const double s = -SignedDistance(origin) / rate;
  if (!(s >= 0)) return std::nullopt;
  return s;
}

Plane3d operator*(const Rigid3d& b_from_a, const Plane3d& plane_in_a) {
  // x_a = R^T (x_b - t): n_a . x_a + d_a = (R n_a) . x_b + d_a - (R n_a) . t.
  // A rotation keeps the normal unit: not divided again, so that the plane in the
  // camera is the same to the bit as the formula's.
  Plane3d plane_in_b;
  plane_in_b.normal_ = b_from_a.RotationMatrix() * plane_in_a.normal();
  plane_in_b.offset_ = plane_in_a.offset() - plane_in_b.normal_.dot(b_from_a.translation);
  return plane_in_b;
}

std::optional<PlaneFit> FitPlane(const std::vector<Eigen::Vector3d>& points) {
  if (points.size() < 3) return std::nullopt;
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Eigen::Vector3d& p : points) mean += p;
  mean /= static_cast<double>(points.size());
  if (!mean.allFinite()) return std::nullopt;
  // Centred before the products: a single pass (sum p p^T - n m m^T) loses the
  // flat direction's few mm^2 to cancellation metres away from the origin.
  Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
  for (const Eigen::Vector3d& p : points) scatter += (p - mean) * (p - mean).transpose();
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(scatter);
  PlaneFit fit;
  fit.centroid = mean;
  fit.scatter_eigenvalues = solver.eigenvalues();
  fit.plane = Plane3d::ThroughPoint(solver.eigenvectors().col(0), mean);
  return fit;
}

nlohmann::json PlaneToJson(const Plane3d& plane) {
  return nlohmann::json::array({plane.normal().x(), plane.normal().y(), plane.normal().z(), plane.offset()});
}

std::optional<Plane3d> PlaneFromJson(const nlohmann::json& info, const std::string& key) {
  if (!info.is_object() || !info.contains(key)) return std::nullopt;
  const nlohmann::json& value = info.at(key);
  if (!value.is_array() || value.size() != 4)
    throw InputError("manifest: \"" + key + "\" must be an array [a, b, c, d]");
  Eigen::Vector4d coefficients;
  for (int i = 0; i < 4; ++i) {
    if (!value[i].is_number()) throw InputError("manifest: \"" + key + "\" must hold numbers");
    coefficients[i] = value[i].get<double>();
  }
  if (!(coefficients.head<3>().norm() > 1e-9)) throw InputError("manifest: \"" + key + "\" normal is zero");
  return Plane3d::FromCoefficients(coefficients);
}

}  // namespace dnd
