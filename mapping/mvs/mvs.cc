#include "mapping/mvs.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "core/error.h"
#include "core/progress.h"
#include "core/timer.h"
#include "fusion/observing_views.h"
#include "mapping/mvs/internal.h"

namespace dnd {

bool MvsOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = "MVS: " + m;
    return false;
  };
  if (max_image_size < 0) return fail("max_image_size must be >= 0");
  if (num_neighbors < 1 || num_neighbors > 16) return fail("num_neighbors must be in [1, 16]");
  if (min_triangulation_angle_deg < 0 || min_triangulation_angle_deg >= 90)
    return fail("min_triangulation_angle_deg must be in [0, 90)");
  if (!(neighbor_diversity_deg >= 0 && neighbor_diversity_deg < 90))
    return fail("neighbor_diversity_deg must be in [0, 90)");
  if (!(min_depth > 0) || !(max_depth > min_depth)) return fail("need 0 < min_depth < max_depth");
  if (window_radius < 1 || window_step < 1 || window_step > window_radius)
    return fail("need window_radius >= 1 and 1 <= window_step <= window_radius");
  if (!(sigma_color > 0) || !(sigma_spatial > 0)) return fail("sigma_color and sigma_spatial must be > 0");
  if (!(min_texture_std >= 0) || !(min_center_texture_std >= 0))
    return fail("min_texture_std and min_center_texture_std must be >= 0");
  if (num_iterations < 1) return fail("num_iterations must be >= 1");
  if (num_best_views < 1) return fail("num_best_views must be >= 1");
  if (!(max_cost > 0 && max_cost <= 2)) return fail("max_cost must be in (0, 2]");
  if (!(geom_max_reproj_px > 0) || !(geom_max_rel_depth > 0)) return fail("geometric thresholds must be > 0");
  if (geom_min_views < 0) return fail("geom_min_views must be >= 0");
  if (geom_window_step < 0) return fail("geom_window_step must be >= 0");
  if (geom_iterations < 0 || geom_weight < 0 || !(geom_max_error_px > 0))
    return fail("need geom_iterations >= 0, geom_weight >= 0, geom_max_error_px > 0");
  if (!(seen_through_margin > 0 && seen_through_margin < 1)) return fail("seen_through_margin must be in (0, 1)");
  if (!fusion.Check(why) || !filter.Check(why)) return false;
  return true;
}

std::string MvsResult::Summary() const {
  double valid = 0;
  for (const auto& v : views) valid += v.valid_fraction;
  if (!views.empty()) valid /= views.size();
  return fmt::format(
      "MVS: {} views, {:.1f}% pixels with depth on average, {} fused points ({} seen through dropped; {:.1f} s stereo, "
      "{:.1f} s fusion)",
      views.size(), 100.0 * valid, points.size(), seen_through_removed, seconds_stereo, seconds_fusion);
}

namespace {

using mvs_internal::DepthNormalMap;
using mvs_internal::WorkingView;

std::vector<const WorkingView*> NeighborViews(const std::vector<WorkingView>& working,
                                              const std::vector<int>& neighbors) {
  std::vector<const WorkingView*> out;
  for (int j : neighbors) out.push_back(&working[j]);
  return out;
}

uint64_t ViewSeed(const MvsOptions& options, int i, int pass) {
  return options.seed * 0x9e3779b97f4a7c15ULL + static_cast<uint64_t>(i) * 1000003ULL + static_cast<uint64_t>(pass);
}

void DropExpensive(DepthNormalMap* m, double threshold) {
  if (m->depth.empty()) return;
  for (int y = 0; y < m->depth.rows; ++y)
    for (int x = 0; x < m->depth.cols; ++x)
      if (m->cost.at<float>(y, x) > threshold) m->depth.at<float>(y, x) = 0.f;
}

// Photometric pass. Views run one after the other; each sweep is parallel inside,
// which keeps memory at one view's window tables and the result thread-independent.
std::vector<DepthNormalMap> RunPhotometricPass(const std::vector<WorkingView>& working,
                                               const std::vector<std::vector<int>>& neighbors,
                                               const MvsOptions& options, std::vector<double>* seconds) {
  const int n = static_cast<int>(working.size());
  std::vector<DepthNormalMap> maps(n);
  ProgressBar bar("MVS photometric", static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    Timer t;
    if (!neighbors[i].empty())
      maps[i] = mvs_internal::RunPatchMatch(working[i], NeighborViews(working, neighbors[i]), options,
                                            ViewSeed(options, i, 0), options.num_iterations, nullptr, nullptr);
    (*seconds)[i] += t.ElapsedMs() / 1000.0;
    bar.Tick();
  }
  return maps;
}

// Jacobi style: every view reads its neighbours' photometric maps, so the
// result does not depend on the view order.
std::vector<DepthNormalMap> RunGeometricPass(const std::vector<WorkingView>& working,
                                             const std::vector<std::vector<int>>& neighbors,
                                             const std::vector<DepthNormalMap>& maps, const MvsOptions& options,
                                             std::vector<double>* seconds) {
  const int n = static_cast<int>(working.size());
  // The geometric pass polishes converged maps: a denser window there buys most
  // of the precision of a dense window everywhere at a fraction of its cost.
  MvsOptions polish = options;
  if (options.geom_window_step > 0) polish.window_step = std::min(options.geom_window_step, options.window_radius);
  std::vector<DepthNormalMap> refined(n);
  ProgressBar bar("MVS geometric", static_cast<size_t>(n));
  for (int i = 0; i < n; ++i) {
    Timer t;
    if (!neighbors[i].empty()) {
      mvs_internal::GeometricPrior prior;
      for (int j : neighbors[i]) prior.neighbor_maps.push_back(maps[j].depth.empty() ? nullptr : &maps[j]);
      prior.weight = options.geom_weight;
      prior.max_error_px = options.geom_max_error_px;
      refined[i] = mvs_internal::RunPatchMatch(working[i], NeighborViews(working, neighbors[i]), polish,
                                               ViewSeed(options, i, 1), options.geom_iterations, &maps[i], &prior);
    }
    (*seconds)[i] += t.ElapsedMs() / 1000.0;
    bar.Tick();
  }
  return refined;
}

// View i's output maps: depth kept where enough neighbours agree, with a
// confidence from the photometric cost and the share of agreeing neighbours.
void FillViewResult(int i, const std::vector<WorkingView>& working, const std::vector<std::vector<int>>& neighbors,
                    const std::vector<DepthNormalMap>& maps, const MvsOptions& options, double cost_threshold,
                    MvsViewResult* out_view) {
  MvsViewResult& out = *out_view;
  out.camera = working[i].camera;
  out.cam_from_world = working[i].cam_from_world;
  out.neighbors = neighbors[i];
  const int w = working[i].camera.width, h = working[i].camera.height;
  out.depth = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
  out.normal = cv::Mat(h, w, CV_32FC3, cv::Scalar(0, 0, 0));
  out.confidence = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
  if (maps[i].depth.empty()) return;
  cv::Mat consistent;
  const int needed = options.geometric_consistency ? options.geom_min_views : 0;
  if (needed > 0) {
    std::vector<const DepthNormalMap*> nbr_maps;
    for (int j : neighbors[i]) nbr_maps.push_back(&maps[j]);
    consistent = mvs_internal::CountConsistentViews(working[i], maps[i], NeighborViews(working, neighbors[i]),
                                                    nbr_maps, options.geom_max_reproj_px, options.geom_max_rel_depth);
  }
  int valid = 0;
  const double num_nbrs = std::max<size_t>(1, neighbors[i].size());
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float d = maps[i].depth.at<float>(y, x);
      if (!(d > 0.f)) continue;
      const int c = consistent.empty() ? static_cast<int>(num_nbrs) : consistent.at<uint8_t>(y, x);
      if (c < needed) continue;
      out.depth.at<float>(y, x) = d;
      out.normal.at<cv::Vec3f>(y, x) = maps[i].normal.at<cv::Vec3f>(y, x);
      // Photometric quality times the share of neighbours that agree.
      const double photo = std::clamp(1.0 - maps[i].cost.at<float>(y, x) / cost_threshold, 0.0, 1.0);
      out.confidence.at<float>(y, x) = static_cast<float>(photo * std::min(1.0, c / num_nbrs));
      ++valid;
    }
  out.valid_fraction = static_cast<double>(valid) / (static_cast<double>(w) * h);
}

// Fuses the views' maps into result->points, filters them and attaches observers.
void FuseViews(const std::vector<WorkingView>& working, const std::vector<std::vector<int>>& neighbors,
               const MvsOptions& options, MvsResult* result) {
  Timer fusion_timer;
  const int n = static_cast<int>(working.size());
  std::vector<FusionView> fusion_views(n);
  for (int i = 0; i < n; ++i) {
    FusionView& f = fusion_views[i];
    f.camera = result->views[i].camera;
    f.cam_from_world = result->views[i].cam_from_world;
    f.depth = result->views[i].depth;
    f.normal = result->views[i].normal;
    f.confidence = result->views[i].confidence;
    f.image = working[i].bgr;
    f.neighbors = neighbors[i];
  }
  result->fusion = FuseDepthMaps(fusion_views, options.fusion);
  result->points = FilterPointCloud(result->fusion.points, options.filter, &result->filter);
  if (options.max_seen_through >= 0) {
    const std::vector<int> seen_through = CountSeenThrough(fusion_views, options.seen_through_margin, result->points);
    std::vector<FusedPoint> kept;
    for (size_t k = 0; k < result->points.size(); ++k)
      if (seen_through[k] <= options.max_seen_through) kept.push_back(std::move(result->points[k]));
    result->seen_through_removed = result->points.size() - kept.size();
    result->points = std::move(kept);
  }
  // Which views see each point, from all views' maps, for visibility tests
  // downstream (a point seen from one side of a surface only).
  AttachObservingViews(fusion_views, options.fusion.max_relative_depth_error, &result->points);
  result->seconds_fusion = fusion_timer.ElapsedMs() / 1000.0;
}

}  // namespace

MvsResult ComputeMvs(const std::vector<MvsView>& views, const MvsOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  MvsResult result;
  Timer timer;
  const int n = static_cast<int>(views.size());
  std::vector<WorkingView> working(n);
  // Validation throws from inside the loop; do it serially (cheap next to stereo).
  for (int i = 0; i < n; ++i) working[i] = mvs_internal::PrepareWorkingView(views[i], options);
  const std::vector<std::vector<int>> neighbors = mvs_internal::SelectNeighbors(views, working, options);

  std::vector<double> seconds(n, 0.0);
  std::vector<DepthNormalMap> maps = RunPhotometricPass(working, neighbors, options, &seconds);
  for (auto& m : maps) DropExpensive(&m, options.max_cost);
  double cost_threshold = options.max_cost;
  if (options.geometric_consistency && options.geom_iterations > 0) {
    std::vector<DepthNormalMap> refined = RunGeometricPass(working, neighbors, maps, options, &seconds);
    // The cost now carries the geometric term too; allow for a consistent pixel's
    // sub-pixel reprojection error.
    cost_threshold = options.max_cost + options.geom_weight * options.geom_max_reproj_px;
    for (auto& m : refined) DropExpensive(&m, cost_threshold);
    maps = std::move(refined);
  }

  result.views.resize(n);
  tbb::parallel_for(0, n, [&](int i) {
    FillViewResult(i, working, neighbors, maps, options, cost_threshold, &result.views[i]);
    result.views[i].seconds = seconds[i];
  });
  result.seconds_stereo = timer.ElapsedMs() / 1000.0;
  if (options.fuse) FuseViews(working, neighbors, options, &result);
  return result;
}

}  // namespace dnd
