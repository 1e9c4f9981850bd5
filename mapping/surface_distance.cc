#include "mapping/surface_distance.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/error.h"

namespace dnd {
namespace {

Eigen::Vector3d Vec3(const nlohmann::json& value, const std::string& what, const std::string& source) {
  if (!value.is_array() || value.size() != 3)
    throw InputError(source, 0, what + " is not a 3-vector");
  Eigen::Vector3d v;
  for (int c = 0; c < 3; ++c) {
    if (!value[c].is_number()) throw InputError(source, 0, what + " is not a 3-vector of numbers");
    v[c] = value[c].get<double>();
  }
  return v;
}

// Distance from `point` to the axis-aligned box [min, max] when outside it (0 inside).
double DistanceOutside(const Eigen::Vector3d& point, const Eigen::Vector3d& min, const Eigen::Vector3d& max) {
  return (min - point).cwiseMax(point - max).cwiseMax(0.0).norm();
}

}  // namespace

AnalyticScene AnalyticScene::FromJson(const nlohmann::json& scene, const std::string& source) {
  if (!scene.is_object() || !scene.contains("planes") || !scene.contains("boxes") ||
      !scene["planes"].is_array() || !scene["boxes"].is_array())
    throw InputError(source, 0, "no \"planes\" and \"boxes\" arrays (is this a dnd synth scene.json?)");
  AnalyticScene out;
  for (const auto& p : scene["planes"]) {
    Rect rect;
    rect.name = p.value("name", "");
    if (!p.contains("axis") || !p["axis"].is_number_integer() || p["axis"].get<int>() < 0 || p["axis"].get<int>() > 2)
      throw InputError(source, 0, "plane '" + rect.name + "': axis must be 0, 1 or 2");
    rect.axis = p["axis"].get<int>();
    rect.min = Vec3(p.value("min", nlohmann::json()), "plane '" + rect.name + "' min", source);
    rect.max = Vec3(p.value("max", nlohmann::json()), "plane '" + rect.name + "' max", source);
    rect.offset = p.contains("offset") && p["offset"].is_number() ? p["offset"].get<double>() : rect.min[rect.axis];
    // The rectangle lies in its plane: its extent along the normal is the offset.
    rect.min[rect.axis] = rect.max[rect.axis] = rect.offset;
    out.planes.push_back(rect);
  }
  for (const auto& b : scene["boxes"]) {
    Box box;
    box.name = b.value("name", "");
    box.min = Vec3(b.value("min", nlohmann::json()), "box '" + box.name + "' min", source);
    box.max = Vec3(b.value("max", nlohmann::json()), "box '" + box.name + "' max", source);
    if ((box.max.array() < box.min.array()).any()) throw InputError(source, 0, "box '" + box.name + "' has max < min");
    out.boxes.push_back(box);
  }
  return out;
}

AnalyticScene AnalyticScene::Load(const fs::path& scene_json) {
  if (!fs::is_regular_file(scene_json)) throw InputError(scene_json.string(), 0, "scene file not found");
  nlohmann::json scene;
  try {
    scene = nlohmann::json::parse(ReadTextFile(scene_json));
  } catch (const nlohmann::json::exception& e) {
    throw InputError(scene_json.string(), 0, std::string("not JSON: ") + e.what());
  }
  return FromJson(scene, scene_json.string());
}

double AnalyticScene::DistanceToSurface(const Eigen::Vector3d& point) const {
  int nearest;
  return DistanceToSurface(point, &nearest);
}

double AnalyticScene::DistanceToSurface(const Eigen::Vector3d& point, int* nearest) const {
  double best = std::numeric_limits<double>::infinity();
  *nearest = -1;
  auto consider = [&](double d, int surface) {
    if (d < best) {
      best = d;
      *nearest = surface;
    }
  };
  for (size_t i = 0; i < planes.size(); ++i)
    consider(DistanceOutside(point, planes[i].min, planes[i].max), static_cast<int>(i));
  for (size_t i = 0; i < boxes.size(); ++i) {
    const Box& box = boxes[i];
    const double outside = DistanceOutside(point, box.min, box.max);
    // Inside (outside == 0): the nearest face is the smallest gap to a side.
    const double inside = std::min((point - box.min).minCoeff(), (box.max - point).minCoeff());
    consider(outside > 0 ? outside : inside, static_cast<int>(planes.size() + i));
  }
  return best;
}

std::string AnalyticScene::SurfaceName(int surface) const {
  if (surface < 0 || surface >= NumSurfaces()) return "";
  const size_t s = static_cast<size_t>(surface);
  return s < planes.size() ? planes[s].name : boxes[s - planes.size()].name;
}

nlohmann::json SurfaceDistanceStats::ToJson() const {
  return {{"points", points}, {"median_m", median_m}, {"p90_m", p90_m}, {"mean_m", mean_m},
          {"within_1cm", within_1cm}, {"within_5cm", within_5cm}};
}

nlohmann::json MapSurfaceDistance::ToJson() const {
  nlohmann::json out = {{"sparse", sparse.ToJson()}};
  if (has_dense) out["dense"] = dense.ToJson();
  return out;
}

std::string MapSurfaceDistance::ToMarkdown() const {
  std::string out =
      "| points | count | median (m) | p90 (m) | mean (m) | within 1 cm | within 5 cm |\n"
      "|---|---|---|---|---|---|---|\n";
  auto row = [&](const char* name, const SurfaceDistanceStats& s) {
    out += fmt::format("| {} | {} | {:.4f} | {:.4f} | {:.4f} | {:.3f} | {:.3f} |\n", name, s.points, s.median_m,
                       s.p90_m, s.mean_m, s.within_1cm, s.within_5cm);
  };
  row("sparse", sparse);
  if (has_dense) row("dense", dense);
  return out;
}

SurfaceDistanceStats MeasureSurfaceDistance(const std::vector<Eigen::Vector3d>& points, const AnalyticScene& scene) {
  SurfaceDistanceStats stats;
  stats.points = static_cast<int>(points.size());
  if (points.empty()) return stats;
  std::vector<double> distance(points.size());
  cv::parallel_for_(cv::Range(0, stats.points), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) distance[i] = scene.DistanceToSurface(points[i]);
  });
  double sum = 0;
  int within_1cm = 0, within_5cm = 0;
  for (double d : distance) {
    sum += d;
    within_1cm += d <= 0.01;
    within_5cm += d <= 0.05;
  }
  stats.mean_m = sum / stats.points;
  stats.within_1cm = static_cast<double>(within_1cm) / stats.points;
  stats.within_5cm = static_cast<double>(within_5cm) / stats.points;
  // Quantiles as the nearest rank (no interpolation): the median of an even count
  // is the lower middle value.
  auto quantile = [&](double q) {
    const size_t rank = static_cast<size_t>(std::ceil(q * stats.points)) - 1;
    std::nth_element(distance.begin(), distance.begin() + rank, distance.end());
    return distance[rank];
  };
  stats.median_m = quantile(0.5);
  stats.p90_m = quantile(0.9);
  return stats;
}

MapSurfaceDistance MeasureSurfaceDistance(const MapBundle& map, const AnalyticScene& scene) {
  std::vector<Eigen::Vector3d> sparse, dense;
  sparse.reserve(map.points.size());
  for (const MapPoint& p : map.points) sparse.push_back(p.point_in_world.cast<double>());
  dense.reserve(map.dense.size());
  for (const DensePoint& p : map.dense) dense.push_back(p.point_in_world.cast<double>());
  MapSurfaceDistance out;
  out.sparse = MeasureSurfaceDistance(sparse, scene);
  out.has_dense = !map.dense.empty();
  if (out.has_dense) out.dense = MeasureSurfaceDistance(dense, scene);
  return out;
}

}  // namespace dnd
