#pragma once
// ETH3D-style accuracy and completeness of a point cloud against the analytic
// surfaces of a synthetic scene (scene.json, mapping/surface_distance.h):
// - accuracy: each cloud point's distance to the nearest true surface (mean, 95th
//   percentile, share within each threshold);
// - completeness: the true surfaces are sampled on a regular grid, the samples that
//   at least one of the given views sees (inside its image, in front of it, not
//   hidden by another surface of the scene) are kept, and completeness at d is the
//   share of them with a cloud point within d.
// Both overall and per surface (a rectangle, or all faces of one box), so that the
// error can be pinned on the walls, the floor or a pillar. Metres, world frame; the
// views' poses must be in the scene's frame (known-pose maps of dnd synth are).
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "mapping/map_bundle.h"
#include "mapping/surface_distance.h"

namespace dnd {

struct SurfaceView {
  Camera camera;
  Rigid3d cam_from_world;
};

struct SurfaceCompletenessOptions {
  double sample_spacing_m = 0.02;                       // grid step of the surface samples
  std::vector<double> thresholds_m = {0.02, 0.05, 0.10};  // ETH3D's 2 / 5 / 10 cm
  // Samples farther than this from every view that sees them do not count (0 = no
  // limit): MVS at 320 px cannot resolve a wall 10 m away, a depth sensor has a range.
  double max_view_distance_m = 0.0;
  bool Check(std::string* why) const;
};

struct AccuracyCompleteness {
  std::string surface;        // "all" or the surface's name
  int points = 0;             // cloud points (nearest to this surface)
  double accuracy_mean_m = 0, accuracy_p95_m = 0;
  std::vector<double> accuracy;      // per threshold: share of the points within it
  int samples = 0;                   // visible surface samples
  std::vector<double> completeness;  // per threshold: share of the samples with a point within it
  nlohmann::json ToJson(const std::vector<double>& thresholds_m) const;
};

struct SurfaceCompletenessReport {
  std::vector<double> thresholds_m;
  AccuracyCompleteness all;
  std::vector<AccuracyCompleteness> surfaces;  // scene order: rectangles, then boxes
  nlohmann::json ToJson() const;
  std::string ToMarkdown() const;  // one row for "all", then one per surface
};

// Throws InputError when the options fail Check() or a view's camera is invalid.
SurfaceCompletenessReport MeasureAccuracyCompleteness(const std::vector<Eigen::Vector3d>& cloud,
                                                      const AnalyticScene& scene,
                                                      const std::vector<SurfaceView>& views,
                                                      const SurfaceCompletenessOptions& options);

// The map's database images as the views (their cameras and poses).
std::vector<SurfaceView> MapSurfaceViews(const MapBundle& map);

}  // namespace dnd
