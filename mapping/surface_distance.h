#pragma once
// How far map points lie from the true surfaces of an analytic scene: the synthetic
// venue's scene.json (datasets/synth_venue.h), whose static geometry is axis-aligned
// rectangles ("planes") and solid axis-aligned boxes ("boxes"). People are not part
// of it, so map points on people who walked through the recording count as far
// from every surface. Metres, world frame.
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct AnalyticScene {
  struct Rect {  // {p : p[axis] = offset, min <= p <= max}
    std::string name;
    int axis = 2;
    double offset = 0.0;
    Eigen::Vector3d min = Eigen::Vector3d::Zero(), max = Eigen::Vector3d::Zero();
  };
  struct Box {  // solid; its surface is its six faces
    std::string name;
    Eigen::Vector3d min = Eigen::Vector3d::Zero(), max = Eigen::Vector3d::Zero();
  };
  std::vector<Rect> planes;
  std::vector<Box> boxes;

  // Parses scene.json's "planes" and "boxes"; throws InputError naming `source`
  // when they are missing or malformed.
  static AnalyticScene FromJson(const nlohmann::json& scene, const std::string& source = "scene.json");
  static AnalyticScene Load(const fs::path& scene_json);

  // Distance from `point` to the nearest surface (rectangle or box face); a point
  // inside a box is as far as that box's nearest face. Infinity without surfaces.
  double DistanceToSurface(const Eigen::Vector3d& point) const;
  // The same, and which surface is nearest: an index into planes, or planes.size()
  // + an index into boxes; -1 without surfaces.
  double DistanceToSurface(const Eigen::Vector3d& point, int* nearest) const;
  int NumSurfaces() const { return static_cast<int>(planes.size() + boxes.size()); }
  std::string SurfaceName(int surface) const;  // the rectangle's or the box's name
};

struct SurfaceDistanceStats {
  int points = 0;
  double median_m = 0, p90_m = 0, mean_m = 0;  // 0 when there are no points
  double within_1cm = 0, within_5cm = 0;       // fractions of the points
  nlohmann::json ToJson() const;
};

// Distances of every map point (and, separately, every dense point) to `scene`.
struct MapSurfaceDistance {
  SurfaceDistanceStats sparse, dense;
  bool has_dense = false;
  nlohmann::json ToJson() const;  // {"sparse": {...}, "dense": {...} (when present)}
  std::string ToMarkdown() const;
};

SurfaceDistanceStats MeasureSurfaceDistance(const std::vector<Eigen::Vector3d>& points,
                                            const AnalyticScene& scene);
MapSurfaceDistance MeasureSurfaceDistance(const MapBundle& map, const AnalyticScene& scene);

}  // namespace dnd
