#pragma once
// Planes in 3-D: the venue's floor and ceiling (the map manifest's "floor_plane" and
// "ceiling_plane"), local surface patches. A plane is n . x + d = 0 with n a unit
// normal; the side n points to has positive signed distance. The venue's planes
// point into the venue (up for a floor, down for a ceiling).
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "core/rigid3.h"

namespace dnd {

class Plane3d {
 public:
  Plane3d() = default;  // z = 0, normal +z
  // normal . x + offset = 0, both divided by |normal|. Throws InputError when the
  // normal is zero or either is not finite.
  Plane3d(const Eigen::Vector3d& normal, double offset);
  // (a, b, c, d) of a x + b y + c z + d = 0; throws as the constructor.
  static Plane3d FromCoefficients(const Eigen::Vector4d& coefficients);
  // The plane with `normal` (any length) through `point`.
  static Plane3d ThroughPoint(const Eigen::Vector3d& normal, const Eigen::Vector3d& point);

  const Eigen::Vector3d& normal() const { return normal_; }
  double offset() const { return offset_; }
  Eigen::Vector4d Coefficients() const { return {normal_.x(), normal_.y(), normal_.z(), offset_}; }

  // Metres along the normal: positive on the side it points to.
  double SignedDistance(const Eigen::Vector3d& point) const { return normal_.dot(point) + offset_; }
  // The same plane with the normal reversed.
  Plane3d Flipped() const;
  // The same plane, its normal on the side of `direction` (flipped when n . direction < 0).
  Plane3d OrientedTowards(const Eigen::Vector3d& direction) const;

  // The parameter s >= 0 at which origin + s * direction meets the plane (in units of
  // |direction|: with direction = (x, y, 1) in a camera frame, s is the z-depth).
  // nullopt when the ray runs parallel to the plane or the plane lies behind its origin.
  std::optional<double> IntersectRay(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) const;

 private:
  friend Plane3d operator*(const Rigid3d& b_from_a, const Plane3d& plane_in_a);
  Eigen::Vector3d normal_ = Eigen::Vector3d::UnitZ();
  double offset_ = 0.0;
};

// The plane in frame b from the plane in frame a, e.g.
// `plane_in_cam = cam_from_world * plane_in_world`: n_b = R n_a, d_b = d_a - n_b . t.
Plane3d operator*(const Rigid3d& b_from_a, const Plane3d& plane_in_a);

// A least-squares plane and how flat its points are.
struct PlaneFit {
  Plane3d plane;  // through the centroid, normal along the least spread (its sign as Eigen gives it)
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  // Eigenvalues of the points' scatter matrix (sum of (p - centroid)(p - centroid)^T),
  // ascending: [0] along the normal, [1] and [2] in the plane (m^2).
  Eigen::Vector3d scatter_eigenvalues = Eigen::Vector3d::Zero();
  // The points lie on a patch rather than in a blob: the spread along the normal is
  // at most `max_ratio` times the smaller in-plane one. (Points on a line pass, with
  // a normal arbitrary about it: scatter_eigenvalues[1] tells them apart.)
  bool IsFlat(double max_ratio) const { return scatter_eigenvalues[0] <= max_ratio * scatter_eigenvalues[1]; }
};

// The total least-squares plane (PCA: the normal is the scatter matrix's
// smallest-eigenvalue direction) of `points`. nullopt with fewer than 3 points or a
// non-finite one; collinear points give a normal arbitrary about their line.
std::optional<PlaneFit> FitPlane(const std::vector<Eigen::Vector3d>& points);

// [nx, ny, nz, d], as the map manifest stores a plane.
nlohmann::json PlaneToJson(const Plane3d& plane);
// The plane stored under `key` of a manifest (or its info object) as [a, b, c, d],
// normalised. nullopt when the key is absent; throws InputError naming the key when
// the value is not 4 numbers with a non-zero normal.
std::optional<Plane3d> PlaneFromJson(const nlohmann::json& info, const std::string& key);

}  // namespace dnd
