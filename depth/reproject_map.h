#pragma once
// The sparse depth prior (DESIGN.md §6): the map's points projected at a pose
// through the camera model, z-buffered with a small splat radius, points seen
// through surfaces dropped: by a z-buffer over each point's footprint, and for
// points with observers (sparse points; dense points with DensePoint::views) by
// what the map's own observations say about where they can be seen from (its
// visibility model, depth/internal/map_visibility.h). The dense cloud is projected
// block by block (MapBundle::dense_blocks, mapping/dense_blocks.h): blocks out of
// view are skipped and far blocks drawn from a level of detail
// (ReprojectOptions::cull_blocks, lod_points_per_px), so the cost follows what the
// query sees. What the map's projection needs beyond the map itself is built once,
// by a MapReprojector, and owned by it; nothing is kept between reprojectors.
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/plane3d.h"
#include "core/rigid3.h"
#include "depth/venue_bounds.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct ReprojectOptions {
  int splat_radius = 1;           // pixels; each point writes a (2r+1)^2 square, nearest wins
  double see_through_ratio = 0.1; // a point farther than (1+ratio) x the local minimum depth
                                  // in its neighbourhood is behind a surface: dropped
  int see_through_window = 7;     // pixels, neighbourhood for that test
  // Surfaces a sparse map samples coarsely still hide what is behind them: each
  // point also occludes a square of half-size focal * footprint / depth pixels
  // (capped at max_footprint_px), and points farther than (1+ratio) x the nearest
  // footprint covering them are dropped. 0 disables this test.
  double occlusion_footprint = 0.1;  // metres, about the map's point spacing on a surface
  int max_footprint_px = 16;         // pixels
  // Visibility from the map's own observations (the map's visibility model; sparse points and
  // dense points with observing images; dense points without them are left to the
  // tests above):
  // - points that database images saw other points through are dropped, and do not
  //   occlude either (people who walked by while the venue was recorded);
  // - a point on a locally flat patch is visible only from the side of its tangent
  //   plane its observers were on: the query must be at least min_elevation_deg
  //   above that plane (the far face of a wall or pillar was observed from behind);
  // - a point without a tangent plane needs an observer within max_view_angle_deg
  //   of the query's direction, as seen from the point;
  // - and the query may be at most max_distance_ratio x farther from the point than
  //   such an observer (a far query may look through surfaces nobody observed).
  // A point failing the last three is not drawn but still occludes: the back of a
  // pillar hides what is behind the pillar.
  bool test_visibility = true;
  double min_elevation_deg = 2.0;    // degrees above the tangent plane; may be negative
  double max_view_angle_deg = 60.0;  // degrees, (0, 180]
  double max_distance_ratio = 3.0;   // >= 1
  // Points on flat patches occlude as discs in their tangent plane, of radius
  // disc_spacing_factor x the map's local spacing there (the 4th nearest neighbour, at
  // least occlusion_footprint), instead of a square footprint: a wall sampled every
  // 20 cm still hides what is behind it, and a floor seen at a grazing angle does
  // not hide its own farther points. 0: square footprints for every point. Needs
  // test_visibility. A disc reaches at most max_disc_px from its point's pixel.
  double disc_spacing_factor = 2.5;
  int max_disc_px = 32;  // pixels
  // Free space (depth/internal/free_space_grid.h): the map's observations (sparse
  // and dense) carve a 10 cm voxel grid along their rays, once per map. A z-buffer
  // winner whose segment from the query camera crosses at least
  // free_space_min_unseen metres of space no mapping ray passed through, in one run
  // with carved space before and after it, is behind a surface the map never
  // captured (an untextured pillar that MVS gave no depth): withheld, its pixels
  // left empty. free_space_margin metres at both ends of the segment are not tested
  // (the query may stand where no mapping ray passed, and rays converge on a point
  // only near it). Tested are dense points with observing views (MVS), whose
  // thousands of rays per view carve the venue densely; free_space_all_points tests
  // sparse points and observer-less dense points too (docs/mapping.md, "A
  // free-space test at query time"). The grid exists only for maps whose dense
  // cloud has observing views: a sparse map's few hundred rays per image carve it
  // full of holes, and on the tiny `--dense` maps testing every point cost the
  // `dnd query` F+B 0.02-0.05.
  // Off by default: on the MVS maps it lowers the prior's AbsRel 3-4x where a pillar
  // was unmapped, but `dnd query` does not gain (mean F+B 0.1922 -> 0.1938 on tiny
  // seeds 1, 7, 11) while a reprojection costs ~2x (`dnd depth --free-space-test`).
  bool test_free_space = false;
  double free_space_margin = 0.3;      // metres, >= 0
  double free_space_min_unseen = 0.3;  // metres, > 0
  bool free_space_all_points = false;
  double min_depth = 0.1;         // metres
  double max_depth = 50.0;        // metres
  bool use_dense = true;          // also project map.dense when present
  // The dense cloud is projected block by block (MapBundle::dense_blocks):
  // - cull_blocks: blocks whose bounds lie wholly outside the field of view or the
  //   depth range are skipped (exact: none of their points would pass those tests);
  // - a block is drawn from its coarsest level of detail that has at least
  //   lod_points_per_px points per pixel of the rectangle its bounds project into
  //   (all of it when the bounds reach nearer than min_depth; 0: every point). The
  //   z-buffer splats (2 splat_radius + 1)^2 pixels per point, so a point every four
  //   pixels still leaves no gaps; more points add ties, and the layers of a fused
  //   sensor cloud (its depth noise, several centimetres thick: 97 % of the Bonn
  //   cloud's points in view land within 10 % behind the pixel's winner) fill the same
  //   pixels many times over. 0.25 (1 until issue 22 item 0) draws 54 % of the Bonn
  //   map's points in view, at AbsRel 0.0003 more against the GT and 0.3 % less
  //   coverage (docs/mapping.md, "Query latency on the Bonn dense map").
  // Both off is the cost of projecting every point (the baseline in bench/).
  bool cull_blocks = true;
  double lod_points_per_px = 0.25;  // >= 0
  bool Check(std::string* why) const;
};

// Where the time of one MapReprojector::Reproject call went, and how much of the dense cloud it
// touched.
struct ReprojectStats {
  int blocks = 0;            // dense blocks in the map
  int blocks_in_view = 0;    // not culled
  int64_t dense_points = 0;  // in the map
  int64_t dense_drawn = 0;   // projected (in-view blocks, at their level of detail)
  int64_t points_in_view = 0;  // candidates that passed the per-point tests, sparse included
  double project_ms = 0;     // culling, projection, per-point visibility
  double discs_ms = 0;       // disc occlusion
  double zbuffer_ms = 0;     // splats, see-through window, footprint occlusion
  double free_space_ms = 0;  // the free-space test of the winners
  int64_t withheld_px = 0;   // pixels the free-space test left empty
  double output_ms = 0;      // the prior's images
};

struct SparsePrior {
  cv::Mat depth;   // CV_32F metres, 0 = none
  cv::Mat mask;    // CV_8U 255 where depth > 0
  cv::Mat color;   // CV_8UC3 BGR colour of the map point that won the pixel
  cv::Mat point_id;  // CV_32S index into map.points (-1 none; dense points: -2)
  int num_points = 0;  // distinct map points that survived
  ReprojectStats stats;
};

namespace internal {
class MapVisibility;
class FreeSpaceGrid;
}

// A map prepared for depth priors: holds a reference to the map and owns what is
// derived from it for projection, built once here:
// - the dense cloud's block index: the map's own (MapBundle::dense_blocks) when it
//   fits map.dense (the same point count, a sample of positions equal), else one
//   built from map.dense (maps assembled or changed in code);
// - the visibility model, when the map has observed points (sparse points, or dense
//   points with views) and database images: observers, tangent planes, spacing,
//   free-space carving (0.15 s for the 21k points and 95 images of the TUM dev map,
//   2 loaded cores);
// - the free-space grid, carved along the same observations, when the dense cloud
//   has observing views (MVS): 2 s for tiny's 280k MVS points and 40 images;
// - per query camera with distortion, where its distortion does not fold, and its
//   pixels' rays for the venue bounds (the few cameras seen last, built at their
//   first query);
// - the floor cells of the floor bound (built at the first call that asks).
// Whoever holds the map for queries holds one (TrainDataset per source; DepthPipeline,
// or the pipelines of one map sharing one); two maps give two reprojectors that
// share nothing, and nothing is kept outside them.
class MapReprojector {
 public:
  // `map` must outlive the reprojector and must not change while it is used (a
  // changed point count is refused by Reproject). Throws InputError when the dense
  // block index cannot be built.
  explicit MapReprojector(const MapBundle& map);
  ~MapReprojector();
  MapReprojector(const MapReprojector&) = delete;
  MapReprojector& operator=(const MapReprojector&) = delete;

  // The sparse prior of the map at `cam_from_world` through `camera`. Throws
  // InputError for options that fail Check(), an invalid camera, or a map whose
  // point count changed since the reprojector was built. Deterministic: the same
  // map, pose and options give the same bytes. Safe to call from several threads.
  SparsePrior Reproject(const Camera& camera, const Rigid3d& cam_from_world,
                        const ReprojectOptions& options = {}) const;

  const MapBundle& map() const { return map_; }
  // Whether the map has a visibility model (observed points and database images);
  // without one, ReprojectOptions::test_visibility has no effect.
  bool has_visibility() const { return visibility_ != nullptr; }
  // Whether the map has a free-space grid (a dense cloud with observing views);
  // without one, ReprojectOptions::test_free_space has no effect. Carves the grid
  // if no call has yet.
  bool has_free_space() const { return FreeSpace() != nullptr; }

  // PixelRays(camera) (depth/venue_bounds.h), kept for the few cameras seen last: a
  // distorted camera's rays cost ~80 ms, and every pipeline of this map shares them.
  // Throws InputError for an invalid camera. Safe to call from several threads.
  cv::Mat PixelRays(const Camera& camera) const;
  // FloorSupport::FromPoints over the map's sparse and dense points, built at the
  // first call and kept for the calls with the same plane and options (a call with
  // others builds and keeps theirs). O(points): tens of ms for a million dense
  // points, paid once per map instead of once per pipeline. Throws InputError when
  // the options fail Check. Safe to call from several threads.
  std::shared_ptr<const FloorSupport> FloorSupportFor(const Plane3d& floor_in_world,
                                                      const FloorSupportOptions& options) const;

 private:
  class ByCamera;

  const MapBundle& map_;
  size_t num_points_ = 0, num_dense_ = 0;                      // map's counts when built
  std::shared_ptr<const DenseBlockIndex> blocks_;              // never null; empty without map.dense
  std::unique_ptr<const internal::MapVisibility> visibility_;  // null: none
  // The free-space grid, carved by the first call that asks for it (FreeSpace()).
  const internal::FreeSpaceGrid* FreeSpace() const;
  bool free_space_eligible_ = false;
  mutable std::once_flag free_space_once_;
  mutable std::unique_ptr<const internal::FreeSpaceGrid> free_space_;  // null: none (no observations)
  std::unique_ptr<ByCamera> by_camera_;
  mutable std::mutex floor_mutex_;
  mutable std::shared_ptr<const FloorSupport> floor_support_;  // the last one asked for
  mutable Eigen::Vector4d floor_plane_coefficients_ = Eigen::Vector4d::Zero();
  mutable FloorSupportOptions floor_options_;
};

}  // namespace dnd
