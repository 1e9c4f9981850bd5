#include "mapping/floor_plane.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <utility>

namespace dnd {

namespace {
// A ceiling bin holds at least this many times the median of the bins 2 to 6 below
// it, the walls' share (tiny seeds 1 / 7 / 6 / 8: 1,717 / 1,188 / 882 / 575 points
// against 247 / 190 / 290 / 260).
constexpr double kMinCeilingSpike = 2.0;
constexpr std::pair<int, int> kSpikeBelow{2, 6};
}  // namespace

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
      best = FloorPlane{Plane3d(normal, offset), support};
    }
  }
  if (!best) return std::nullopt;
  // Least-squares refit on all inliers.
  for (int round = 0; round < 2; ++round) {
    std::vector<Eigen::Vector3d> inliers;
    for (const Eigen::Vector3d& p : points)
      if (std::abs(best->plane.SignedDistance(p)) <= o.inlier_distance_m) inliers.push_back(p);
    if (static_cast<int>(inliers.size()) < o.min_inliers) return std::nullopt;
    best->plane = FitPlane(inliers)->plane.OrientedTowards(up);
    best->num_inliers = static_cast<int>(inliers.size());
  }
  return best;
}

std::optional<FloorPlane> EstimateCeilingPlane(const std::vector<Eigen::Vector3d>& points, const FloorPlane& floor,
                                               const std::vector<Eigen::Vector3d>& camera_centres,
                                               double min_height_m, const FloorPlaneOptions& o) {
  // A ceiling holds a few per cent of the points at most (it is far and plain), so
  // three random points rarely all lie on it: instead of RANSAC, the highest level
  // band of the height histogram (above the floor) that has support.
  const double bin = o.inlier_distance_m;
  std::vector<double> heights;
  heights.reserve(points.size());
  for (const Eigen::Vector3d& p : points) {
    const double h = floor.plane.SignedDistance(p);
    if (std::isfinite(h) && h >= min_height_m) heights.push_back(h);
  }
  if (static_cast<int>(heights.size()) < o.min_inliers) return std::nullopt;
  const double top = *std::max_element(heights.begin(), heights.end());
  const int bins = static_cast<int>((top - min_height_m) / bin) + 1;
  std::vector<int> count(bins, 0);
  for (double h : heights) ++count[std::min(bins - 1, static_cast<int>((h - min_height_m) / bin))];
  const int support = std::max(o.min_inliers, static_cast<int>(5e-4 * points.size()));
  // A level surface is a spike in the histogram; walls, which reach up to it, add
  // a slowly changing count to every band, and where the ceiling is not mapped their
  // top would otherwise pass for one. Nothing may lie above a ceiling but a few
  // outliers: a mapped kiosk roof or signboard is a spike too, with the walls and
  // the ceiling above it.
  const int total = static_cast<int>(heights.size());
  int band = -1, above = 0;
  for (int b = bins - 1; b >= kSpikeBelow.second && band < 0; above += count[b--]) {
    if (above > o.max_fraction_below * total) break;
    std::vector<int> below(count.begin() + b - kSpikeBelow.second, count.begin() + b - kSpikeBelow.first + 1);
    std::nth_element(below.begin(), below.begin() + below.size() / 2, below.end());
    const int walls = below[below.size() / 2];
    const int excess = count[b] + count[b - 1] - 2 * walls;
    if (count[b] >= kMinCeilingSpike * walls && excess >= support) band = b;
  }
  if (band < 0) return std::nullopt;
  // Its height: the median over the band and its neighbours, which walls reach
  // too (a mean or a plane fit is pulled down by them); level with the floor.
  const double low = min_height_m + (band - 1) * bin, high = min_height_m + (band + 2) * bin;
  std::vector<double> near;
  for (double h : heights)
    if (h >= low && h < high) near.push_back(h);
  std::nth_element(near.begin(), near.begin() + near.size() / 2, near.end());
  const double height = near[near.size() / 2];
  const FloorPlane ceiling{Plane3d(-floor.plane.normal(), height - floor.plane.offset()),
                           static_cast<int>(near.size())};
  for (const Eigen::Vector3d& c : camera_centres)
    if (ceiling.plane.SignedDistance(c) <= 0) return std::nullopt;
  return ceiling;
}

VenuePlanes FitVenuePlanes(const std::vector<Eigen::Vector3d>& points_in_world,
                           const std::vector<Rigid3d>& cam_from_world) {
  VenuePlanes planes;
  const std::optional<Eigen::Vector3d> up = CameraUpDirection(cam_from_world);
  if (up) planes.floor = EstimateFloorPlane(points_in_world, *up);
  if (planes.floor) {
    std::vector<Eigen::Vector3d> centres;
    for (const Rigid3d& cam : cam_from_world) centres.push_back(cam.Inverse().translation);
    planes.ceiling = EstimateCeilingPlane(points_in_world, *planes.floor, centres);
  }
  return planes;
}

void WriteVenuePlanes(const VenuePlanes& planes, nlohmann::json* info) {
  for (const auto& [key, plane] :
       {std::pair{kFloorPlaneKey, &planes.floor}, std::pair{kCeilingPlaneKey, &planes.ceiling}}) {
    if (*plane)
      (*info)[key] = PlaneToJson((*plane)->plane);
    else
      info->erase(key);
  }
}

}  // namespace dnd
