#pragma once
// The sparse depth prior (DESIGN.md §6): the map's points projected at a pose
// through the camera model, z-buffered with a small splat radius, points seen
// through surfaces dropped: by a z-buffer over each point's footprint, and for
// points with observers (sparse points; dense points with DensePoint::views) by
// what the map's own observations say about where they can be seen from
// (MapVisibility). The dense cloud is projected block by block
// (MapBundle::dense_blocks, mapping/dense_blocks.h): blocks out of view are skipped
// and far blocks drawn from a level of detail (ReprojectOptions::cull_blocks,
// lod_points_per_px), so the cost follows what the query sees.
#include <cstdint>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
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
  // Visibility from the map's own observations (MapVisibility; sparse points and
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
  // disc_spacing_factor x the map's local spacing there (MapVisibility::spacing, at
  // least occlusion_footprint), instead of a square footprint: a wall sampled every
  // 20 cm still hides what is behind it, and a floor seen at a grazing angle does
  // not hide its own farther points. 0: square footprints for every point. Needs
  // test_visibility. A disc reaches at most max_disc_px from its point's pixel.
  double disc_spacing_factor = 2.5;
  int max_disc_px = 32;  // pixels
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

// Where the time of one ReprojectMap call went, and how much of the dense cloud it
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

// What the map knows about where each point can be seen from. Points are indexed
// map.points first, then map.dense (index points.size() + j is map.dense[j]).
// The centres of the database cameras that observed it (MapImage::point_ids for a
// sparse point, DensePoint::views for a dense one; a dense point without views is
// left out: no observers, no tangent plane, never seen through); where its
// neighbours in the map are locally flat, its tangent plane (normal facing those
// cameras) and the map's spacing there; and whether database images saw through it
// (free-space carving against their keypoints' points). Built once per map (0.15 s
// for the 21k points and 95 images of the TUM dev map, 2 loaded cores); the map
// must not change while this is used with it.
class MapVisibility {
 public:
  explicit MapVisibility(const MapBundle& map);
  // Whether the visibility test of ReprojectOptions passes for point `point` (index
  // as above), at `point_in_world`, seen from `query_center`. True for a point
  // nobody observed.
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
  std::vector<Eigen::Vector3d> centers_;  // per database image, world frame
  std::vector<int> begin_;                // per point, into image_of_; size points + 1
  std::vector<int> image_of_;             // observing image indices, grouped by point
  std::vector<Eigen::Vector3f> normals_;
  std::vector<float> spacing_;
  std::vector<uint8_t> seen_through_;
};

// `visibility` must be built from `map`. When it is null and the visibility test is
// on, ReprojectMap uses one it keeps for maps of the same content (a hash of the
// points, images and cameras, ~1 ms per 10^5 keypoints; the dense cloud's part is
// its block index's content_key; the last 4 maps are kept), so callers need not
// hold one; holding one skips the hash. A map without a usable dense block index
// (none, or one that does not fit map.dense) gets one built and kept the same way.
// Deterministic: the same map, pose and options give the same bytes.
SparsePrior ReprojectMap(const MapBundle& map, const Camera& camera,
                         const Rigid3d& cam_from_world, const ReprojectOptions& options = {},
                         const MapVisibility* visibility = nullptr);

}  // namespace dnd
