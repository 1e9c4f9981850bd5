#include "depth/reproject_map.h"

#include <algorithm>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/timer.h"
#include "depth/internal/field_of_view.h"
#include "depth/internal/free_space_grid.h"
#include "depth/internal/map_visibility.h"
#include "depth/internal/pixel_projection.h"
#include "depth/internal/project_candidates.h"
#include "depth/internal/splat_zbuffer.h"
#include "depth/internal/withhold_behind_unseen.h"

namespace dnd {

bool ReprojectOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (splat_radius < 0 || splat_radius > 10) return fail("splat_radius must be in [0, 10] pixels");
  if (!(see_through_ratio > 0)) return fail("see_through_ratio must be > 0");
  if (see_through_window < 1) return fail("see_through_window must be >= 1 pixel");
  if (!(occlusion_footprint >= 0)) return fail("occlusion_footprint must be >= 0 m");
  if (max_footprint_px < 1 || max_footprint_px > 64) return fail("max_footprint_px must be in [1, 64]");
  if (!(min_elevation_deg > -90 && min_elevation_deg < 90))
    return fail("min_elevation_deg must be in (-90, 90)");
  if (!(max_view_angle_deg > 0 && max_view_angle_deg <= 180))
    return fail("max_view_angle_deg must be in (0, 180]");
  if (!(max_distance_ratio >= 1)) return fail("max_distance_ratio must be >= 1");
  if (!(disc_spacing_factor >= 0)) return fail("disc_spacing_factor must be >= 0");
  if (max_disc_px < 1 || max_disc_px > 256) return fail("max_disc_px must be in [1, 256]");
  if (!(free_space_margin >= 0)) return fail("free_space_margin must be >= 0 m");
  if (!(free_space_min_unseen > 0)) return fail("free_space_min_unseen must be > 0 m");
  if (!(lod_points_per_px >= 0)) return fail("lod_points_per_px must be >= 0");
  if (!(min_depth > 0) || !(max_depth > min_depth))
    return fail("depth range must satisfy 0 < min_depth < max_depth");
  return true;
}

namespace {

// The map's dense block index when it fits map.dense: the same point count, and a
// sample of its copied positions equal to the cloud's (a cloud changed after its
// index was built is caught here without hashing the whole cloud).
bool IndexFits(const DenseBlockIndex& index, const std::vector<DensePoint>& dense) {
  if (index.num_points() != static_cast<int>(dense.size())) return false;
  constexpr int kSamples = 64;
  const int64_t n = index.num_points();
  for (int s = 0; s < kSamples && n > 0; ++s) {
    const uint32_t k = static_cast<uint32_t>((n - 1) * s / std::max(1, kSamples - 1));
    if (index.position(k) != dense[index.dense_index(k)].point_in_world) return false;
  }
  return true;
}

bool SameCamera(const Camera& a, const Camera& b) {
  return a.model == b.model && a.width == b.width && a.height == b.height && a.params == b.params;
}

}  // namespace

// What is derived from each distorted query camera, built at the camera's first
// query and kept for the last kKept cameras: where its distortion does not fold
// (~13k unprojections) and its pixels' rays (~80 ms at 640x480). A venue's queries
// come from a few cameras, and what is kept only saves time (both are functions of
// the camera).
class MapReprojector::ByCamera {
 public:
  std::shared_ptr<const internal::FoldFreeCells> FoldFree(const Camera& camera, const internal::FieldOfView& fov) {
    std::lock_guard<std::mutex> lock(mutex_);
    if (auto* kept = Find(&fold_free_, camera)) return *kept;
    return Keep(&fold_free_, camera, std::make_shared<const internal::FoldFreeCells>(camera, fov));
  }
  cv::Mat Rays(const Camera& camera) {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (auto* kept = Find(&rays_, camera)) return *kept;
    }
    // Outside the lock: other cameras' queries need not wait ~80 ms. Two threads
    // meeting a new camera at once both compute it; the results are equal.
    cv::Mat rays = dnd::PixelRays(camera);
    std::lock_guard<std::mutex> lock(mutex_);
    if (auto* kept = Find(&rays_, camera)) return *kept;
    return Keep(&rays_, camera, rays);
  }

 private:
  static constexpr size_t kKept = 4;
  template <typename T>
  using Kept = std::vector<std::pair<Camera, T>>;  // most recent first

  template <typename T>
  static T* Find(Kept<T>* kept, const Camera& camera) {
    for (size_t i = 0; i < kept->size(); ++i) {
      if (!SameCamera((*kept)[i].first, camera)) continue;
      std::rotate(kept->begin(), kept->begin() + i, kept->begin() + i + 1);
      return &kept->front().second;
    }
    return nullptr;
  }
  template <typename T>
  static T Keep(Kept<T>* kept, const Camera& camera, T value) {
    kept->insert(kept->begin(), {camera, value});
    if (kept->size() > kKept) kept->pop_back();
    return value;
  }

  std::mutex mutex_;
  Kept<std::shared_ptr<const internal::FoldFreeCells>> fold_free_;
  Kept<cv::Mat> rays_;
};

MapReprojector::MapReprojector(const MapBundle& map)
    : map_(map),
      num_points_(map.points.size()),
      num_dense_(map.dense.size()),
      by_camera_(std::make_unique<ByCamera>()) {
  if (map.dense.empty())
    blocks_ = std::make_shared<const DenseBlockIndex>();
  else if (map.dense_blocks && IndexFits(*map.dense_blocks, map.dense))
    blocks_ = map.dense_blocks;
  else
    blocks_ = std::make_shared<const DenseBlockIndex>(DenseBlockIndex::Build(map.dense));
  if ((!map.points.empty() || blocks_->any_views()) && !map.images.empty())
    visibility_ = std::make_unique<const internal::MapVisibility>(map);
  // Only an MVS cloud's thousands of rays per view carve the venue densely enough
  // (see ReprojectOptions::test_free_space): sparse and sensor-depth maps skip it.
  free_space_eligible_ = visibility_ && blocks_->any_views();
}

const internal::FreeSpaceGrid* MapReprojector::FreeSpace() const {
  if (!free_space_eligible_) return nullptr;
  // Carved on first use: the test is off by default and the grid costs seconds.
  std::call_once(free_space_once_, [this] {
    auto grid = std::make_unique<const internal::FreeSpaceGrid>(map_);
    if (!grid->empty()) free_space_ = std::move(grid);
  });
  return free_space_.get();
}

MapReprojector::~MapReprojector() = default;

cv::Mat MapReprojector::PixelRays(const Camera& camera) const {
  camera.Validate("MapReprojector camera");
  return by_camera_->Rays(camera);
}

std::shared_ptr<const FloorSupport> MapReprojector::FloorSupportFor(const Plane3d& floor_in_world,
                                                                    const FloorSupportOptions& options) const {
  std::string why;
  if (!options.Check(&why)) throw InputError("FloorSupportOptions: " + why);
  const auto same_options = [](const FloorSupportOptions& a, const FloorSupportOptions& b) {
    return a.cell_m == b.cell_m && a.on_plane_m == b.on_plane_m && a.min_points == b.min_points &&
           a.hole_below_m == b.hole_below_m && a.grow_cells == b.grow_cells && a.tolerance_m == b.tolerance_m;
  };
  std::lock_guard<std::mutex> lock(floor_mutex_);
  if (floor_support_ && floor_plane_coefficients_ == floor_in_world.Coefficients() &&
      same_options(floor_options_, options))
    return floor_support_;
  std::vector<Eigen::Vector3f> points;
  points.reserve(map_.points.size() + map_.dense.size());
  for (const auto& p : map_.points) points.push_back(p.point_in_world);
  for (const auto& p : map_.dense) points.push_back(p.point_in_world);
  floor_support_ = std::make_shared<const FloorSupport>(FloorSupport::FromPoints(floor_in_world, points, options));
  floor_plane_coefficients_ = floor_in_world.Coefficients();
  floor_options_ = options;
  return floor_support_;
}

SparsePrior MapReprojector::Reproject(const Camera& camera, const Rigid3d& cam_from_world,
                                      const ReprojectOptions& options) const {
  std::string why;
  if (!options.Check(&why)) throw InputError("ReprojectOptions: " + why);
  camera.Validate("MapReprojector camera");
  if (map_.points.size() != num_points_ || map_.dense.size() != num_dense_)
    throw InputError("MapReprojector: the map changed since it was prepared (" + std::to_string(num_points_) +
                     " points and " + std::to_string(num_dense_) + " dense points then, " +
                     std::to_string(map_.points.size()) + " and " + std::to_string(map_.dense.size()) + " now)");
  Timer timer;
  const int num_sparse = static_cast<int>(map_.points.size());
  const internal::MapVisibility* visibility = options.test_visibility ? visibility_.get() : nullptr;
  const bool use_discs = visibility != nullptr && options.disc_spacing_factor > 0;

  internal::QueryView view;
  view.camera = &camera;
  view.options = &options;
  view.R = cam_from_world.RotationMatrix();
  view.t = cam_from_world.translation;
  view.fov = internal::ComputeFieldOfView(camera);
  view.distorted = camera.HasDistortion();
  std::shared_ptr<const internal::FoldFreeCells> fold_free;
  if (view.distorted) {
    fold_free = by_camera_->FoldFree(camera, view.fov);
    view.fold_free = fold_free.get();
  }
  view.focal = camera.FocalX();
  view.center = CameraCenterInWorld(cam_from_world);
  const internal::PixelProjection pixel(camera);
  view.pixel = &pixel;
  SparsePrior prior;
  ReprojectStats& stats = prior.stats;
  internal::Candidates candidates = internal::ProjectCandidates(
      map_, options.use_dense && !map_.dense.empty() ? blocks_.get() : nullptr, view, visibility, &stats);
  stats.project_ms = timer.ElapsedMs();
  timer.Restart();
  // Only points the visibility model holds can be discs or be hidden by them: dense
  // points without observers (sensor depth fusion) are never looked up.
  const int64_t modeled_end = blocks_->any_views() ? static_cast<int64_t>(candidates.projected.size()) : num_sparse;
  if (use_discs) internal::HideBehindDiscs(map_, view, *visibility, static_cast<size_t>(modeled_end), &candidates);
  stats.discs_ms = timer.ElapsedMs();
  timer.Restart();
  cv::Mat zbuffer, winner, local_min;
  const internal::DiscTest is_disc{use_discs ? visibility : nullptr, modeled_end};
  internal::SplatAndOcclude(view, candidates, is_disc, &zbuffer, &winner, &local_min);
  stats.zbuffer_ms = timer.ElapsedMs();
  timer.Restart();
  if (const internal::FreeSpaceGrid* grid = options.test_free_space ? FreeSpace() : nullptr) {
    const internal::UnseenTest test{options.free_space_margin, options.free_space_min_unseen};
    stats.withheld_px = internal::WithholdBehindUnseen(map_, view, candidates, *grid, test,
                                                       options.free_space_all_points, winner, &zbuffer);
  }
  stats.free_space_ms = timer.ElapsedMs();
  timer.Restart();
  internal::WritePrior(map_, candidates, zbuffer, winner, local_min, options.see_through_ratio, &prior);
  stats.output_ms = timer.ElapsedMs();
  return prior;
}

}  // namespace dnd
