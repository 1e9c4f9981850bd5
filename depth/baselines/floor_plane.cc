#include "depth/baselines/floor_plane.h"

#include <algorithm>
#include <cmath>
#include <unordered_map>

#include <Eigen/Eigenvalues>

#include "core/error.h"

namespace dnd {

bool FloorHistogramOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(std::abs(up.norm() - 1.0) < 1e-6)) return fail("up must be a unit vector");
  if (!(cell_size > 0) || !(height_bin > 0)) return fail("cell_size and height_bin must be > 0");
  if (min_points_per_cell < 3) return fail("min_points_per_cell must be >= 3");
  if (!(min_peak_fraction > 0 && min_peak_fraction <= 1)) return fail("min_peak_fraction must be in (0, 1]");
  return true;
}

Plane3d DefaultFloorPlane() { return Plane3d(Eigen::Vector3d::UnitZ(), 0.0); }

namespace {

struct CellKey {
  int64_t x, y, z;
  bool operator==(const CellKey& o) const { return x == o.x && y == o.y && z == o.z; }
};
struct CellHash {
  size_t operator()(const CellKey& k) const {
    return static_cast<size_t>(k.x * 73856093LL ^ k.y * 19349663LL ^ k.z * 83492791LL);
  }
};

}  // namespace

std::optional<Eigen::Vector4d> EstimateFloorPlane(const std::vector<Eigen::Vector3d>& points_in_world,
                                                  const FloorHistogramOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("FloorHistogramOptions: " + why);
  // Local normals by PCA over cubic cells, at three scales so that sparse clouds
  // (an SfM map's floor) still give cells with enough points; a point is horizontal
  // when any of its cells is planar and level.
  const double cos_max = std::cos(options.max_normal_angle_deg * M_PI / 180.0);
  std::vector<uint8_t> horizontal(points_in_world.size(), 0);
  for (const double scale : {1.0, 2.0, 4.0}) {
    const double cell = options.cell_size * scale;
    std::unordered_map<CellKey, std::vector<int>, CellHash> cells;
    for (int i = 0; i < static_cast<int>(points_in_world.size()); ++i) {
      const Eigen::Vector3d& p = points_in_world[i];
      if (!p.allFinite()) continue;
      const CellKey key{static_cast<int64_t>(std::floor(p.x() / cell)), static_cast<int64_t>(std::floor(p.y() / cell)),
                        static_cast<int64_t>(std::floor(p.z() / cell))};
      cells[key].push_back(i);
    }
    for (const auto& [key, members] : cells) {
      if (static_cast<int>(members.size()) < options.min_points_per_cell) continue;
      Eigen::Vector3d mean = Eigen::Vector3d::Zero();
      for (int i : members) mean += points_in_world[i];
      mean /= members.size();
      Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
      for (int i : members) {
        const Eigen::Vector3d d = points_in_world[i] - mean;
        cov += d * d.transpose();
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(cov);
      // A planar patch: smallest eigenvalue well below the middle one.
      if (!(solver.eigenvalues()[0] < 0.1 * solver.eigenvalues()[1])) continue;
      if (std::abs(solver.eigenvectors().col(0).dot(options.up)) < cos_max) continue;
      for (int i : members) horizontal[i] = 1;
    }
  }
  std::vector<double> heights;
  for (size_t i = 0; i < points_in_world.size(); ++i)
    if (horizontal[i]) heights.push_back(points_in_world[i].dot(options.up));
  if (static_cast<int>(heights.size()) < options.min_support) return std::nullopt;

  const auto [lo_it, hi_it] = std::minmax_element(heights.begin(), heights.end());
  const double lo = *lo_it;
  const int bins = static_cast<int>((*hi_it - lo) / options.height_bin) + 1;
  std::vector<int> histogram(bins, 0);
  for (double h : heights) ++histogram[std::min(bins - 1, static_cast<int>((h - lo) / options.height_bin))];
  std::vector<int> smoothed(bins, 0);
  for (int b = 0; b < bins; ++b)
    for (int k = std::max(0, b - 1); k <= std::min(bins - 1, b + 1); ++k) smoothed[b] += histogram[k];
  const int strongest = *std::max_element(smoothed.begin(), smoothed.end());
  int floor_bin = -1;
  for (int b = 0; b < bins && floor_bin < 0; ++b) {
    const bool peak = (b == 0 || smoothed[b] >= smoothed[b - 1]) && (b == bins - 1 || smoothed[b] >= smoothed[b + 1]);
    if (peak && smoothed[b] >= options.min_peak_fraction * strongest) floor_bin = b;
  }
  const double peak_height = lo + (floor_bin + 0.5) * options.height_bin;

  // Refit to the points near the peak.
  std::vector<Eigen::Vector3d> near;
  for (const Eigen::Vector3d& p : points_in_world)
    if (p.allFinite() && std::abs(p.dot(options.up) - peak_height) < 2 * options.height_bin) near.push_back(p);
  double height = peak_height;
  Eigen::Vector3d normal = options.up;
  if (static_cast<int>(near.size()) >= options.min_support) {
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : near) mean += p;
    mean /= near.size();
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (const auto& p : near) cov += (p - mean) * (p - mean).transpose();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(cov);
    Eigen::Vector3d fitted = solver.eigenvectors().col(0);
    if (fitted.dot(options.up) < 0) fitted = -fitted;
    if (fitted.dot(options.up) > std::cos(5.0 * M_PI / 180.0)) normal = fitted.normalized();
    height = normal.dot(mean);
  }
  return Eigen::Vector4d(normal.x(), normal.y(), normal.z(), -height);
}

}  // namespace dnd
