#pragma once
// What a map's own observations say about where each of its points can be seen
// from (DESIGN.md §6, "Sparse prior"): the data behind ReprojectOptions'
// visibility tests, derived from the map once by whoever holds it for queries
// (MapReprojector, depth/reproject_map.h).
#include <cmath>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "depth/reproject_map.h"
#include "mapping/map_bundle.h"

namespace dnd::internal {

// The map's points as MapVisibility indexes them: map.points, then map.dense
// (index points.size() + j is map.dense[j]). Keeps a reference to `map`.
class MapPoints {
 public:
  explicit MapPoints(const MapBundle& map)
      : map_(map),
        num_sparse_(static_cast<int>(map.points.size())),
        size_(num_sparse_ + static_cast<int>(map.dense.size())) {}
  int size() const { return size_; }
  const Eigen::Vector3f& position(int i) const {
    return i < num_sparse_ ? map_.points[i].point_in_world : map_.dense[i - num_sparse_].point_in_world;
  }
  // Dense points without observing images (sensor depth fusion) stay out of the
  // visibility model: drawn as before, left to the z-buffer tests.
  bool modeled(int i) const { return i < num_sparse_ || !map_.dense[i - num_sparse_].views.empty(); }

 private:
  const MapBundle& map_;
  int num_sparse_, size_;
};

// What the map knows about where each point can be seen from, points indexed as
// MapPoints does. The centres of the database cameras that observed it
// (MapImage::point_ids for a sparse point, DensePoint::views for a dense one; a
// dense point without views is left out: no observers, no tangent plane, never
// seen through); where its neighbours in the map are locally flat, its tangent
// plane (normal facing those cameras) and the map's spacing there; and whether
// database images saw through it (free-space carving against their keypoints'
// points). Built once per map (0.15 s for the 21k points and 95 images of the TUM
// dev map, 2 loaded cores); it copies what it needs and keeps no reference to the
// map, but answers only for the map it was built from.
class MapVisibility {
 public:
  explicit MapVisibility(const MapBundle& map);
  // Whether the visibility test of ReprojectOptions passes for point `point` (index
  // as above), at `point_in_world`, seen from `query_center`. True for a point
  // nobody observed. Inline: it is asked once per point in view.
  bool Visible(int point, const Eigen::Vector3d& point_in_world, const Eigen::Vector3d& query_center,
               const ReprojectOptions& options) const;
  // Unit normal facing the observers, or zero where the neighbourhood is not flat
  // (or the point has no observers).
  const Eigen::Vector3f& normal(int point) const { return normals_[point]; }
  int num_points() const { return static_cast<int>(normals_.size()); }
  // Distance to the 4th nearest other map point, metres (0 when unknown): the map's
  // sampling spacing around the point.
  float spacing(int point) const { return spacing_[point]; }
  // Whether database images saw other points through this one, i.e. it is not
  // solid (someone who walked by while the venue was recorded, a lifting error):
  // such a point is neither drawn nor an occluder.
  bool seen_through(int point) const { return seen_through_[point] != 0; }

 private:
  void FitTangentPlanes(const MapPoints& points, const std::vector<int>& solid);

  std::vector<Eigen::Vector3d> centers_;  // per database image, world frame
  std::vector<int> begin_;                // per point, into image_of_; size points + 1
  std::vector<int> image_of_;             // observing image indices, grouped by point
  std::vector<Eigen::Vector3f> normals_;
  std::vector<float> spacing_;
  std::vector<uint8_t> seen_through_;
};

inline bool MapVisibility::Visible(int point, const Eigen::Vector3d& point_in_world,
                                   const Eigen::Vector3d& query_center, const ReprojectOptions& options) const {
  if (point < 0 || point >= num_points() || begin_[point] == begin_[point + 1]) return true;
  const Eigen::Vector3d to_query = query_center - point_in_world;
  const double query_distance = to_query.norm();
  if (!(query_distance > 0)) return false;
  const Eigen::Vector3f& normal = normals_[point];
  const bool flat = normal.squaredNorm() > 0.5f;
  if (flat && normal.cast<double>().dot(to_query) < std::sin(options.min_elevation_deg * M_PI / 180.0) * query_distance)
    return false;
  // On a flat patch every observer is on the query's side; elsewhere an observer
  // must look from near the query's direction.
  const double cos_max = flat ? -1.0 : std::cos(options.max_view_angle_deg * M_PI / 180.0);
  for (int k = begin_[point]; k < begin_[point + 1]; ++k) {
    const Eigen::Vector3d to_observer = centers_[image_of_[k]] - point_in_world;
    const double observer_distance = to_observer.norm();
    if (query_distance > options.max_distance_ratio * observer_distance) continue;
    if (to_query.dot(to_observer) >= cos_max * query_distance * observer_distance) return true;
  }
  return false;
}

}  // namespace dnd::internal
