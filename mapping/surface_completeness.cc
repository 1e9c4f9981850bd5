#include "mapping/surface_completeness.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <flann/flann.hpp>
#include <fmt/format.h>
#include <opencv2/core.hpp>

#include "core/error.h"

namespace dnd {

bool SurfaceCompletenessOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = "accuracy / completeness: " + m;
    return false;
  };
  if (!(sample_spacing_m > 0)) return fail("sample_spacing_m must be > 0");
  if (thresholds_m.empty()) return fail("need at least one threshold");
  for (double t : thresholds_m)
    if (!(t > 0)) return fail("thresholds must be > 0");
  if (!(max_view_distance_m >= 0)) return fail("max_view_distance_m must be >= 0");
  return true;
}

namespace {

struct SurfaceSample {
  Eigen::Vector3d point;
  int surface;
};

// Cell centres of a grid of `spacing` over the rectangle [min, max] that is flat
// along `axis`.
void SampleRectangle(const Eigen::Vector3d& min, const Eigen::Vector3d& max, int axis, double spacing, int surface,
                     std::vector<SurfaceSample>* out) {
  const int a = (axis + 1) % 3, b = (axis + 2) % 3;
  // Less 1e-9: a side of an exact multiple of the spacing must not gain a column
  // from rounding (4.0 / 0.02 is 200.00000000000003).
  const int na = std::max(1, static_cast<int>(std::ceil((max[a] - min[a]) / spacing - 1e-9)));
  const int nb = std::max(1, static_cast<int>(std::ceil((max[b] - min[b]) / spacing - 1e-9)));
  for (int i = 0; i < na; ++i)
    for (int j = 0; j < nb; ++j) {
      Eigen::Vector3d p = min;
      p[a] = min[a] + (i + 0.5) * (max[a] - min[a]) / na;
      p[b] = min[b] + (j + 0.5) * (max[b] - min[b]) / nb;
      out->push_back({p, surface});
    }
}

std::vector<SurfaceSample> SampleSurfaces(const AnalyticScene& scene, double spacing) {
  std::vector<SurfaceSample> samples;
  for (size_t i = 0; i < scene.planes.size(); ++i) {
    const AnalyticScene::Rect& r = scene.planes[i];
    SampleRectangle(r.min, r.max, r.axis, spacing, static_cast<int>(i), &samples);
  }
  for (size_t i = 0; i < scene.boxes.size(); ++i) {
    const AnalyticScene::Box& box = scene.boxes[i];
    const int surface = static_cast<int>(scene.planes.size() + i);
    for (int axis = 0; axis < 3; ++axis)
      for (const double offset : {box.min[axis], box.max[axis]}) {
        Eigen::Vector3d lo = box.min, hi = box.max;
        lo[axis] = hi[axis] = offset;
        SampleRectangle(lo, hi, axis, spacing, surface, &samples);
      }
  }
  return samples;
}

// Whether the segment from `from` to `to` crosses a surface of the scene before it
// reaches `to` (within `slack` metres of it counts as reaching it).
bool Occluded(const AnalyticScene& scene, const Eigen::Vector3d& from, const Eigen::Vector3d& to, double slack) {
  const Eigen::Vector3d dir = to - from;
  const double t_max = 1.0 - slack / dir.norm();
  constexpr double kEps = 1e-9;
  for (const AnalyticScene::Rect& r : scene.planes) {
    if (std::abs(dir[r.axis]) < kEps) continue;
    const double t = (r.offset - from[r.axis]) / dir[r.axis];
    if (t <= 0 || t >= t_max) continue;
    const Eigen::Vector3d hit = from + t * dir;
    if ((hit.array() >= r.min.array() - 1e-9).all() && (hit.array() <= r.max.array() + 1e-9).all()) return true;
  }
  for (const AnalyticScene::Box& box : scene.boxes) {
    double t_enter = 0.0, t_exit = std::numeric_limits<double>::infinity();
    bool miss = false;
    for (int c = 0; c < 3 && !miss; ++c) {
      if (std::abs(dir[c]) < kEps) {
        miss = from[c] < box.min[c] || from[c] > box.max[c];
        continue;
      }
      double t0 = (box.min[c] - from[c]) / dir[c], t1 = (box.max[c] - from[c]) / dir[c];
      if (t0 > t1) std::swap(t0, t1);
      t_enter = std::max(t_enter, t0);
      t_exit = std::min(t_exit, t1);
      miss = t_enter > t_exit;
    }
    if (!miss && t_enter < t_max && t_exit > 0) return true;
  }
  return false;
}

struct PreparedSurfaceView {
  const SurfaceView* view;
  Eigen::Vector3d center_in_world;
};

bool SeenByAnyView(const AnalyticScene& scene, const std::vector<PreparedSurfaceView>& views,
                   const Eigen::Vector3d& point, double max_distance) {
  // Half a sample step of slack: a sample on a box face is reached, not occluded
  // by the face it lies on.
  constexpr double kSlack = 0.005;
  for (const PreparedSurfaceView& v : views) {
    const Eigen::Vector3d in_cam = v.view->cam_from_world * point;
    if (in_cam.z() <= 1e-6) continue;
    if (max_distance > 0 && (point - v.center_in_world).norm() > max_distance) continue;
    const Eigen::Vector2d px = v.view->camera.ImgFromCam(in_cam);
    if (!(px.x() >= 0 && px.y() >= 0 && px.x() < v.view->camera.width && px.y() < v.view->camera.height)) continue;
    if (!Occluded(scene, v.center_in_world, point, kSlack)) return true;
  }
  return false;
}

// Squared distance from each query to its nearest cloud point (infinity for an
// empty cloud).
std::vector<float> NearestSquaredDistances(const std::vector<Eigen::Vector3d>& cloud,
                                           const std::vector<Eigen::Vector3d>& queries) {
  std::vector<float> out(queries.size(), std::numeric_limits<float>::infinity());
  if (cloud.empty() || queries.empty()) return out;
  std::vector<float> xyz(3 * cloud.size()), q(3 * queries.size());
  for (size_t i = 0; i < cloud.size(); ++i)
    for (int c = 0; c < 3; ++c) xyz[3 * i + c] = static_cast<float>(cloud[i][c]);
  for (size_t i = 0; i < queries.size(); ++i)
    for (int c = 0; c < 3; ++c) q[3 * i + c] = static_cast<float>(queries[i][c]);
  const flann::Matrix<float> data(xyz.data(), cloud.size(), 3), query(q.data(), queries.size(), 3);
  flann::Index<flann::L2_Simple<float>> index(data, flann::KDTreeSingleIndexParams(12, false));
  index.buildIndex();
  std::vector<int> indices(queries.size());
  flann::Matrix<int> index_matrix(indices.data(), queries.size(), 1);
  flann::Matrix<float> distance_matrix(out.data(), queries.size(), 1);
  index.knnSearch(query, index_matrix, distance_matrix, 1, flann::SearchParams(flann::FLANN_CHECKS_UNLIMITED));
  return out;
}

double NearestRankQuantile(std::vector<double> values, double q) {
  if (values.empty()) return 0.0;
  const size_t rank = static_cast<size_t>(std::ceil(q * values.size())) - 1;
  std::nth_element(values.begin(), values.begin() + rank, values.end());
  return values[rank];
}

// Accuracy of `distances` (the points' distances to the surface) and completeness
// of `sample_distances` (the samples' distances to the cloud).
AccuracyCompleteness Summarise(const std::string& name, const std::vector<double>& distances,
                               const std::vector<double>& sample_distances, const std::vector<double>& thresholds) {
  AccuracyCompleteness s;
  s.surface = name;
  s.points = static_cast<int>(distances.size());
  s.samples = static_cast<int>(sample_distances.size());
  s.accuracy.assign(thresholds.size(), 0.0);
  s.completeness.assign(thresholds.size(), 0.0);
  double sum = 0;
  for (double d : distances) {
    sum += d;
    for (size_t t = 0; t < thresholds.size(); ++t) s.accuracy[t] += d <= thresholds[t];
  }
  for (double d : sample_distances)
    for (size_t t = 0; t < thresholds.size(); ++t) s.completeness[t] += d <= thresholds[t];
  for (size_t t = 0; t < thresholds.size(); ++t) {
    if (s.points > 0) s.accuracy[t] /= s.points;
    if (s.samples > 0) s.completeness[t] /= s.samples;
  }
  if (s.points > 0) s.accuracy_mean_m = sum / s.points;
  s.accuracy_p95_m = NearestRankQuantile(distances, 0.95);
  return s;
}

}  // namespace

nlohmann::json AccuracyCompleteness::ToJson(const std::vector<double>& thresholds_m) const {
  nlohmann::json accuracy_at = nlohmann::json::object(), completeness_at = nlohmann::json::object();
  for (size_t t = 0; t < thresholds_m.size(); ++t) {
    const std::string key = fmt::format("{:g}cm", thresholds_m[t] * 100.0);
    accuracy_at[key] = t < accuracy.size() ? accuracy[t] : 0.0;
    completeness_at[key] = t < completeness.size() ? completeness[t] : 0.0;
  }
  return {{"surface", surface},          {"points", points},       {"accuracy_mean_m", accuracy_mean_m},
          {"accuracy_p95_m", accuracy_p95_m}, {"accuracy", accuracy_at}, {"samples", samples},
          {"completeness", completeness_at}};
}

nlohmann::json SurfaceCompletenessReport::ToJson() const {
  nlohmann::json per_surface = nlohmann::json::array();
  for (const AccuracyCompleteness& s : surfaces) per_surface.push_back(s.ToJson(thresholds_m));
  return {{"thresholds_m", thresholds_m}, {"all", all.ToJson(thresholds_m)}, {"surfaces", per_surface}};
}

std::string SurfaceCompletenessReport::ToMarkdown() const {
  std::string head = "| surface | points | mean (m) | p95 (m) |", rule = "|---|---|---|---|";
  for (double t : thresholds_m) {
    head += fmt::format(" acc. {:g} cm |", t * 100);
    rule += "---|";
  }
  head += " samples |";
  rule += "---|";
  for (double t : thresholds_m) {
    head += fmt::format(" compl. {:g} cm |", t * 100);
    rule += "---|";
  }
  std::string out = head + "\n" + rule + "\n";
  auto row = [&](const AccuracyCompleteness& s) {
    out += fmt::format("| {} | {} | {:.4f} | {:.4f} |", s.surface, s.points, s.accuracy_mean_m, s.accuracy_p95_m);
    for (double a : s.accuracy) out += fmt::format(" {:.3f} |", a);
    out += fmt::format(" {} |", s.samples);
    for (double c : s.completeness) out += fmt::format(" {:.3f} |", c);
    out += "\n";
  };
  row(all);
  for (const AccuracyCompleteness& s : surfaces) row(s);
  return out;
}

SurfaceCompletenessReport MeasureAccuracyCompleteness(const std::vector<Eigen::Vector3d>& cloud,
                                                      const AnalyticScene& scene,
                                                      const std::vector<SurfaceView>& views,
                                                      const SurfaceCompletenessOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  std::vector<PreparedSurfaceView> prepared;
  for (size_t i = 0; i < views.size(); ++i) {
    views[i].camera.Validate(fmt::format("accuracy / completeness view {}", i));
    prepared.push_back({&views[i], CameraCenterInWorld(views[i].cam_from_world)});
  }
  const int num_surfaces = scene.NumSurfaces();

  // Accuracy: each point against its nearest surface.
  std::vector<double> distance(cloud.size());
  std::vector<int> nearest(cloud.size(), -1);
  cv::parallel_for_(cv::Range(0, static_cast<int>(cloud.size())), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i) distance[i] = scene.DistanceToSurface(cloud[i], &nearest[i]);
  });

  // Completeness: the visible samples against the cloud.
  const std::vector<SurfaceSample> samples = SampleSurfaces(scene, options.sample_spacing_m);
  std::vector<char> visible(samples.size(), 0);
  cv::parallel_for_(cv::Range(0, static_cast<int>(samples.size())), [&](const cv::Range& range) {
    for (int i = range.start; i < range.end; ++i)
      visible[i] = SeenByAnyView(scene, prepared, samples[i].point, options.max_view_distance_m);
  });
  std::vector<Eigen::Vector3d> visible_points;
  std::vector<int> visible_surface;
  for (size_t i = 0; i < samples.size(); ++i)
    if (visible[i]) {
      visible_points.push_back(samples[i].point);
      visible_surface.push_back(samples[i].surface);
    }
  const std::vector<float> squared = NearestSquaredDistances(cloud, visible_points);

  std::vector<std::vector<double>> point_distances(num_surfaces), sample_distances(num_surfaces);
  std::vector<double> all_samples(squared.size());
  for (size_t i = 0; i < cloud.size(); ++i)
    if (nearest[i] >= 0) point_distances[nearest[i]].push_back(distance[i]);
  for (size_t i = 0; i < squared.size(); ++i) {
    all_samples[i] = std::sqrt(static_cast<double>(squared[i]));
    sample_distances[visible_surface[i]].push_back(all_samples[i]);
  }
  SurfaceCompletenessReport report;
  report.thresholds_m = options.thresholds_m;
  report.all = Summarise("all", distance, all_samples, options.thresholds_m);
  for (int s = 0; s < num_surfaces; ++s)
    report.surfaces.push_back(
        Summarise(scene.SurfaceName(s), point_distances[s], sample_distances[s], options.thresholds_m));
  return report;
}

std::vector<SurfaceView> MapSurfaceViews(const MapBundle& map) {
  std::vector<SurfaceView> views;
  for (const MapImage& image : map.images) {
    const auto camera = map.cameras.find(image.camera_id);
    if (camera == map.cameras.end())
      throw InputError(fmt::format("map image '{}': camera '{}' not in the map", image.name, image.camera_id));
    views.push_back({camera->second, image.cam_from_world});
  }
  return views;
}

}  // namespace dnd
