#include "mapping/floor_plane.h"

#include <cmath>
#include <random>

#include <Eigen/Eigenvalues>

namespace dnd {

std::optional<Eigen::Vector3d> CameraUpDirection(const std::vector<Rigid3d>& cam_from_world) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const Rigid3d& pose : cam_from_world) sum += pose.rotation.conjugate() * Eigen::Vector3d(0, -1, 0);
  if (sum.norm() < 1e-6) return std::nullopt;
  return sum.normalized();
}

std::optional<FloorPlane> EstimateFloorPlane(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
                                             const FloorPlaneOptions& o) {
  const int n = static_cast<int>(points.size());
  if (n < std::max(3, o.min_inliers)) return std::nullopt;
  const double cos_max = std::cos(o.max_normal_angle_deg * M_PI / 180.0);
  std::mt19937_64 rng(o.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  // A subsample keeps scoring cheap on large maps; the final fit uses all points.
  std::vector<int> sample;
  const int stride = std::max(1, n / 20000);
  for (int i = 0; i < n; i += stride) sample.push_back(i);
  const int ns = static_cast<int>(sample.size());
  const int min_support = std::max(3, o.min_inliers / stride);

  std::optional<FloorPlane> best;
  int best_support = 0;
  for (int it = 0; it < o.iterations; ++it) {
    const Eigen::Vector3d& a = points[pick(rng)];
    const Eigen::Vector3d& b = points[pick(rng)];
    const Eigen::Vector3d& c = points[pick(rng)];
    Eigen::Vector3d normal = (b - a).cross(c - a);
    if (normal.norm() < 1e-9) continue;
    normal.normalize();
    if (normal.dot(up) < 0) normal = -normal;
    if (normal.dot(up) < cos_max) continue;
    const double offset = -normal.dot(a);
    int support = 0, below = 0;
    for (int i : sample) {
      const double d = normal.dot(points[i]) + offset;
      if (std::abs(d) <= o.inlier_distance_m) ++support;
      else if (d < -3 * o.inlier_distance_m) ++below;
    }
    if (support < min_support || below > o.max_fraction_below * ns) continue;
    if (support > best_support) {
      best_support = support;
      best = FloorPlane{normal, offset, support};
    }
  }
  if (!best) return std::nullopt;
  // Least-squares refit on all inliers (PCA: the smallest-eigenvalue direction).
  for (int round = 0; round < 2; ++round) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    std::vector<int> inliers;
    for (int i = 0; i < n; ++i)
      if (std::abs(best->normal.dot(points[i]) + best->offset) <= o.inlier_distance_m) inliers.push_back(i);
    if (static_cast<int>(inliers.size()) < o.min_inliers) return std::nullopt;
    for (int i : inliers) mean += points[i];
    mean /= static_cast<double>(inliers.size());
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (int i : inliers) cov += (points[i] - mean) * (points[i] - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    Eigen::Vector3d normal = eig.eigenvectors().col(0).normalized();
    if (normal.dot(up) < 0) normal = -normal;
    best->normal = normal;
    best->offset = -normal.dot(mean);
    best->num_inliers = static_cast<int>(inliers.size());
  }
  return best;
}

}  // namespace dnd
