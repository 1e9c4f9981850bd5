#include "mapping/floor_plane.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "core/ransac.h"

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

namespace {

// Floor hypotheses for core/ransac.h: planes through 3 points whose normal lies
// within the cone about `up` and that leave at most `max_below` of the points more
// than 3 inlier distances below them (a floor has nothing beneath it).
class FloorEstimator {
 public:
  using Model = Plane3d;
  static constexpr int kMinSampleSize = 3;
  FloorEstimator(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up, const FloorPlaneOptions& o)
      : points_(points),
        up_(up),
        cos_max_(std::cos(o.max_normal_angle_deg * M_PI / 180.0)),
        below_m_(3 * o.inlier_distance_m),
        max_below_(o.max_fraction_below * static_cast<double>(points.size())) {}
  int NumData() const { return static_cast<int>(points_.size()); }
  void EstimateMinimal(const int* sample, std::vector<Plane3d>* models) const {
    const Eigen::Vector3d &a = points_[sample[0]], &b = points_[sample[1]], &c = points_[sample[2]];
    Eigen::Vector3d normal = (b - a).cross(c - a);
    if (normal.norm() < 1e-9) return;
    normal.normalize();
    if (normal.dot(up_) < 0) normal = -normal;
    if (normal.dot(up_) < cos_max_) return;
    const Plane3d plane = Plane3d::ThroughPoint(normal, a);
    int below = 0;
    for (const Eigen::Vector3d& p : points_) below += plane.SignedDistance(p) < -below_m_;
    if (below <= max_below_) models->push_back(plane);
  }
  bool EstimateNonMinimal(const std::vector<int>&, Plane3d*) const { return false; }  // refit after the search
  void SquaredResiduals(const Plane3d& plane, std::vector<double>* squared) const {
    squared->resize(points_.size());
    for (size_t i = 0; i < points_.size(); ++i) {
      const double d = plane.SignedDistance(points_[i]);
      (*squared)[i] = d * d;
    }
  }
  bool Distinct(const Plane3d&, const Plane3d&) const { return true; }  // no alternatives are asked for

 private:
  const std::vector<Eigen::Vector3d>& points_;
  Eigen::Vector3d up_;
  double cos_max_, below_m_, max_below_;
};

}  // namespace

std::optional<FloorPlane> EstimateFloorPlane(const std::vector<Eigen::Vector3d>& points, const Eigen::Vector3d& up,
                                             const FloorPlaneOptions& o) {
  const int n = static_cast<int>(points.size());
  if (n < std::max(3, o.min_inliers)) return std::nullopt;
  // A subsample keeps scoring cheap on large maps; the final fit uses all points.
  std::vector<Eigen::Vector3d> sample;
  const int stride = std::max(1, n / 20000);
  for (int i = 0; i < n; i += stride) sample.push_back(points[i]);
  const int min_support = std::max(3, o.min_inliers / stride);
  // Plain RANSAC, all o.iterations samples drawn: the most supported plane that
  // meets the constraints.
  RansacOptions ransac;
  ransac.max_error = o.inlier_distance_m;
  ransac.min_iterations = ransac.max_iterations = o.iterations;
  ransac.local_optimization_steps = 0;
  ransac.seed = o.seed;
  const RansacReport<Plane3d> found =
      LoRansac<FloorEstimator, InlierCountSupport>(FloorEstimator(sample, up, o), ransac).Estimate();
  if (!found.success || found.num_inliers < min_support) return std::nullopt;
  std::optional<FloorPlane> best = FloorPlane{found.model, found.num_inliers};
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

void SetVenuePlanes(const VenuePlanes& planes, MapBundle* map) {
  map->floor_in_world = planes.floor ? std::optional<Plane3d>(planes.floor->plane) : std::nullopt;
  map->ceiling_in_world = planes.ceiling ? std::optional<Plane3d>(planes.ceiling->plane) : std::nullopt;
}

}  // namespace dnd
