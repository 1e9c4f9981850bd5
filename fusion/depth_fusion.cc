#include "fusion/depth_fusion.h"

#include <algorithm>
#include <cmath>
#include <numeric>

#include <fmt/format.h>
#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include "core/error.h"
#include "core/timer.h"

namespace dnd {

bool DepthFusionOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = "depth fusion: " + m;
    return false;
  };
  if (min_consistent_views < 1) return fail("min_consistent_views must be >= 1");
  if (!(max_relative_depth_error > 0)) return fail("max_relative_depth_error must be > 0");
  if (!(max_normal_angle_deg > 0 && max_normal_angle_deg <= 180)) return fail("max_normal_angle_deg must be in (0, 180]");
  if (min_depth < 0) return fail("min_depth must be >= 0");
  if (max_depth < 0 || (max_depth > 0 && max_depth <= min_depth)) return fail("max_depth must be 0 or > min_depth");
  if (pixel_step < 1) return fail("pixel_step must be >= 1");
  if (max_neighbors < 0) return fail("max_neighbors must be >= 0");
  if (min_overlap < 0 || min_overlap > 1) return fail("min_overlap must be in [0, 1]");
  return true;
}

std::string DepthFusionResult::Summary() const {
  return fmt::format("fused {} points from {} candidate pixels ({} inconsistent, {} duplicates) in {:.2f} s",
                     points.size(), candidate_pixels, inconsistent_pixels, duplicate_pixels, seconds);
}

namespace {

// Per-view data prepared once: rays through pixel centres (undistorted, z = 1),
// float transforms.
struct PreparedView {
  int width = 0, height = 0;
  std::vector<Eigen::Vector3f> rays;  // row-major, normalised camera coords
  Eigen::Matrix3f R_cam_from_world, R_world_from_cam;
  Eigen::Vector3f t_cam_from_world, center_in_world;
  bool has_normal = false, has_confidence = false, has_image = false, color_image = false;
};

void ValidateView(const FusionView& v, int index) {
  const std::string what = fmt::format("fusion view {}", index);
  v.camera.Validate(what);
  const cv::Size size(v.camera.width, v.camera.height);
  if (v.depth.empty() || v.depth.type() != CV_32FC1 || v.depth.size() != size)
    throw InputError(fmt::format("{}: depth must be CV_32FC1 of the camera size {}x{}", what, size.width, size.height));
  if (!v.normal.empty() && (v.normal.type() != CV_32FC3 || v.normal.size() != size))
    throw InputError(what + ": normal must be CV_32FC3 of the camera size");
  if (!v.confidence.empty() && (v.confidence.type() != CV_32FC1 || v.confidence.size() != size))
    throw InputError(what + ": confidence must be CV_32FC1 of the camera size");
  if (!v.image.empty() && ((v.image.type() != CV_8UC3 && v.image.type() != CV_8UC1) || v.image.size() != size))
    throw InputError(what + ": image must be CV_8UC3 or CV_8UC1 of the camera size");
}

PreparedView Prepare(const FusionView& v) {
  PreparedView p;
  p.width = v.camera.width;
  p.height = v.camera.height;
  p.rays.resize(static_cast<size_t>(p.width) * p.height);
  const bool distorted = v.camera.HasDistortion();
  const double fx = v.camera.FocalX(), fy = v.camera.FocalY(), cx = v.camera.PrincipalX(), cy = v.camera.PrincipalY();
  tbb::parallel_for(tbb::blocked_range<int>(0, p.height), [&](const tbb::blocked_range<int>& r) {
    for (int y = r.begin(); y < r.end(); ++y) {
      for (int x = 0; x < p.width; ++x) {
        Eigen::Vector3d ray = distorted ? v.camera.CamFromImg(Eigen::Vector2d(x, y))
                                        : Eigen::Vector3d((x - cx) / fx, (y - cy) / fy, 1.0);
        p.rays[static_cast<size_t>(y) * p.width + x] = ray.cast<float>();
      }
    }
  });
  p.R_cam_from_world = v.cam_from_world.RotationMatrix().cast<float>();
  p.R_world_from_cam = p.R_cam_from_world.transpose();
  p.t_cam_from_world = v.cam_from_world.translation.cast<float>();
  p.center_in_world = CameraCenterInWorld(v.cam_from_world).cast<float>();
  p.has_normal = !v.normal.empty();
  p.has_confidence = !v.confidence.empty();
  p.has_image = !v.image.empty();
  p.color_image = p.has_image && v.image.type() == CV_8UC3;
  return p;
}

bool DepthUsable(float d, const DepthFusionOptions& o) {
  return d > 0.f && std::isfinite(d) && d >= o.min_depth && (o.max_depth <= 0 || d <= o.max_depth);
}

float ConfidenceAt(const FusionView& v, const PreparedView& p, int x, int y) {
  return p.has_confidence ? v.confidence.at<float>(y, x) : 1.f;
}

Eigen::Vector3f ColorAt(const FusionView& v, const PreparedView& p, int x, int y) {
  if (p.color_image) {
    const cv::Vec3b bgr = v.image.at<cv::Vec3b>(y, x);
    return {static_cast<float>(bgr[2]), static_cast<float>(bgr[1]), static_cast<float>(bgr[0])};
  }
  const float g = v.image.at<uint8_t>(y, x);
  return {g, g, g};
}

// Projects a world point into view j: returns false when behind or outside.
// Rounds to the nearest pixel (witness lookups are per pixel, as in COLMAP).
bool ProjectToPixel(const FusionView& v, const PreparedView& p, const Eigen::Vector3f& point_in_world,
                    int* x, int* y, float* z) {
  const Eigen::Vector3f pc = p.R_cam_from_world * point_in_world + p.t_cam_from_world;
  if (pc.z() <= 1e-6f) return false;
  const Eigen::Vector2d px = v.camera.ImgFromCam(pc.cast<double>());
  const int xi = static_cast<int>(std::lround(px.x())), yi = static_cast<int>(std::lround(px.y()));
  if (xi < 0 || yi < 0 || xi >= p.width || yi >= p.height || !std::isfinite(px.x()) || !std::isfinite(px.y())) return false;
  *x = xi;
  *y = yi;
  *z = pc.z();
  return true;
}

// Overlap-based neighbours: fraction of a sparse grid of view i's valid points that
// land inside view j with a positive depth.
std::vector<int> ChooseNeighbors(int i, const std::vector<FusionView>& views, const std::vector<PreparedView>& prep,
                                 const DepthFusionOptions& o) {
  const FusionView& v = views[i];
  const PreparedView& p = prep[i];
  const int step = std::max(4, std::min(p.width, p.height) / 24);
  std::vector<Eigen::Vector3f> samples;
  for (int y = step / 2; y < p.height; y += step) {
    for (int x = step / 2; x < p.width; x += step) {
      const float d = v.depth.at<float>(y, x);
      if (!DepthUsable(d, o)) continue;
      samples.push_back(p.R_world_from_cam * (p.rays[static_cast<size_t>(y) * p.width + x] * d - p.t_cam_from_world));
    }
  }
  std::vector<std::pair<double, int>> scored;
  if (samples.empty()) return {};
  for (int j = 0; j < static_cast<int>(views.size()); ++j) {
    if (j == i) continue;
    int inside = 0;
    for (const auto& s : samples) {
      int x, y;
      float z;
      if (ProjectToPixel(views[j], prep[j], s, &x, &y, &z)) ++inside;
    }
    const double overlap = static_cast<double>(inside) / samples.size();
    if (overlap >= o.min_overlap && inside > 0) scored.emplace_back(overlap, j);
  }
  // Highest overlap first; ties by index so that the choice is deterministic.
  std::sort(scored.begin(), scored.end(), [](const auto& a, const auto& b) {
    return a.first != b.first ? a.first > b.first : a.second < b.second;
  });
  std::vector<int> out;
  for (int k = 0; k < static_cast<int>(scored.size()) && k < o.max_neighbors; ++k) out.push_back(scored[k].second);
  std::sort(out.begin(), out.end());
  return out;
}

void ValidateViews(const std::vector<FusionView>& views) {
  const int n = static_cast<int>(views.size());
  for (int i = 0; i < n; ++i) {
    ValidateView(views[i], i);
    for (int j : views[i].neighbors)
      if (j < 0 || j >= n || j == i)
        throw InputError(fmt::format("fusion view {}: neighbour index {} out of range (0..{}) or itself", i, j, n - 1));
  }
}

enum class PixelStatus { kNotCandidate, kInconsistent, kDuplicate, kEmitted };

// What every pixel test reads: the views, their prepared data and neighbours, and
// the options turned into float thresholds once.
struct PixelFuser {
  PixelFuser(const std::vector<FusionView>& views_in, const std::vector<PreparedView>& prep_in,
             const std::vector<std::vector<int>>& neighbors_in, const DepthFusionOptions& options_in)
      : views(views_in),
        prep(prep_in),
        neighbors(neighbors_in),
        options(options_in),
        max_rel(static_cast<float>(options_in.max_relative_depth_error)),
        min_cos(static_cast<float>(std::cos(options_in.max_normal_angle_deg * M_PI / 180.0))),
        min_conf(static_cast<float>(options_in.min_confidence)),
        k_views(options_in.min_consistent_views) {}

  PixelStatus Fuse(int i, int x, int y, const std::vector<cv::Mat>* consistent, FusedPoint* out) const;

  const std::vector<FusionView>& views;
  const std::vector<PreparedView>& prep;
  const std::vector<std::vector<int>>& neighbors;
  const DepthFusionOptions& options;
  const float max_rel, min_cos, min_conf;
  const int k_views;
};

// Tests pixel (x, y) of view i against its neighbours. With `consistent` (the
// first pass's masks), a pixel whose witness in an earlier view is itself a
// consistent source pixel is a duplicate: that view emits the same point.
PixelStatus PixelFuser::Fuse(int i, int x, int y, const std::vector<cv::Mat>* consistent, FusedPoint* out) const {
  const FusionView& v = views[i];
  const PreparedView& p = prep[i];
  const float d = v.depth.at<float>(y, x);
  if (!DepthUsable(d, options)) return PixelStatus::kNotCandidate;
  const float conf = ConfidenceAt(v, p, x, y);
  if (conf < min_conf) return PixelStatus::kNotCandidate;
  const Eigen::Vector3f point_in_cam = p.rays[static_cast<size_t>(y) * p.width + x] * d;
  const Eigen::Vector3f point_in_world = p.R_world_from_cam * (point_in_cam - p.t_cam_from_world);
  Eigen::Vector3f normal_in_world = Eigen::Vector3f::Zero();
  if (p.has_normal) {
    const cv::Vec3f nc = v.normal.at<cv::Vec3f>(y, x);
    normal_in_world = p.R_world_from_cam * Eigen::Vector3f(nc[0], nc[1], nc[2]);
  }
  Eigen::Vector3f sum_point = point_in_world, sum_normal = normal_in_world;
  Eigen::Vector3f sum_color = Eigen::Vector3f::Zero();
  int color_count = 0;
  if (p.has_image) {
    sum_color = ColorAt(v, p, x, y);
    color_count = 1;
  }
  float sum_conf = conf;
  int count = 1;
  bool duplicate = false;
  for (int j : neighbors[i]) {
    const FusionView& w = views[j];
    const PreparedView& q = prep[j];
    int xj, yj;
    float zj;
    if (!ProjectToPixel(w, q, point_in_world, &xj, &yj, &zj)) continue;
    const float dj = w.depth.at<float>(yj, xj);
    if (!DepthUsable(dj, options)) continue;
    if (std::abs(zj - dj) > max_rel * dj) continue;
    const float cj = ConfidenceAt(w, q, xj, yj);
    if (cj < min_conf) continue;
    Eigen::Vector3f nj_world = Eigen::Vector3f::Zero();
    if (q.has_normal) {
      const cv::Vec3f nc = w.normal.at<cv::Vec3f>(yj, xj);
      nj_world = q.R_world_from_cam * Eigen::Vector3f(nc[0], nc[1], nc[2]);
      if (p.has_normal && normal_in_world.dot(nj_world) < min_cos) continue;
    }
    ++count;
    if (!out) continue;  // first pass: only the count matters
    if (consistent && j < i && (*consistent)[j].at<uint8_t>(yj, xj)) duplicate = true;
    const Eigen::Vector3f wj =
        q.R_world_from_cam * (q.rays[static_cast<size_t>(yj) * q.width + xj] * dj - q.t_cam_from_world);
    sum_point += wj;
    sum_normal += nj_world;
    sum_conf += cj;
    if (q.has_image) {
      sum_color += ColorAt(w, q, xj, yj);
      ++color_count;
    }
  }
  if (count < k_views) return PixelStatus::kInconsistent;
  if (!out) return PixelStatus::kEmitted;
  if (duplicate) return PixelStatus::kDuplicate;
  out->point_in_world = sum_point / static_cast<float>(count);
  const float nn = sum_normal.norm();
  out->normal = nn > 1e-6f ? Eigen::Vector3f(sum_normal / nn) : Eigen::Vector3f::Zero();
  if (color_count > 0) {
    const Eigen::Vector3f c = sum_color / static_cast<float>(color_count);
    for (int k = 0; k < 3; ++k) out->color[k] = static_cast<uint8_t>(std::clamp(std::lround(c[k]), 0L, 255L));
  }
  out->confidence = sum_conf / static_cast<float>(count);
  out->num_views = count;
  return PixelStatus::kEmitted;
}

// Pass 1 (deduplicate only): which source pixels are consistent.
std::vector<cv::Mat> MarkConsistentPixels(const PixelFuser& fuser, int step) {
  const int n = static_cast<int>(fuser.prep.size());
  std::vector<cv::Mat> consistent(n);
  tbb::parallel_for(0, n, [&](int i) {
    const PreparedView& p = fuser.prep[i];
    consistent[i] = cv::Mat(p.height, p.width, CV_8UC1, cv::Scalar(0));
    for (int y = 0; y < p.height; y += step)
      for (int x = 0; x < p.width; x += step)
        if (fuser.Fuse(i, x, y, nullptr, nullptr) == PixelStatus::kEmitted) consistent[i].at<uint8_t>(y, x) = 1;
  });
  return consistent;
}

// Pass 2 for view i: its points and counts, appended in row order (deterministic).
void EmitViewPoints(const PixelFuser& fuser, int i, int step, const std::vector<cv::Mat>* consistent,
                    DepthFusionResult* result) {
  const PreparedView& p = fuser.prep[i];
  const int rows = (p.height + step - 1) / step;
  std::vector<std::vector<FusedPoint>> row_points(rows);
  std::vector<int64_t> row_candidates(rows, 0), row_inconsistent(rows, 0), row_duplicates(rows, 0);
  tbb::parallel_for(tbb::blocked_range<int>(0, rows), [&](const tbb::blocked_range<int>& range) {
    for (int ry = range.begin(); ry < range.end(); ++ry) {
      const int y = ry * step;
      for (int x = 0; x < p.width; x += step) {
        FusedPoint fp;
        const PixelStatus status = fuser.Fuse(i, x, y, consistent, &fp);
        if (status == PixelStatus::kNotCandidate) continue;
        ++row_candidates[ry];
        if (status == PixelStatus::kInconsistent) ++row_inconsistent[ry];
        if (status == PixelStatus::kDuplicate) ++row_duplicates[ry];
        if (status == PixelStatus::kEmitted) row_points[ry].push_back(fp);
      }
    }
  });
  for (int ry = 0; ry < rows; ++ry) {
    result->points.insert(result->points.end(), row_points[ry].begin(), row_points[ry].end());
    result->candidate_pixels += row_candidates[ry];
    result->inconsistent_pixels += row_inconsistent[ry];
    result->duplicate_pixels += row_duplicates[ry];
  }
}

}  // namespace

DepthFusionResult FuseDepthMaps(const std::vector<FusionView>& views, const DepthFusionOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  Timer timer;
  DepthFusionResult result;
  const int n = static_cast<int>(views.size());
  ValidateViews(views);
  std::vector<PreparedView> prep(n);
  for (int i = 0; i < n; ++i) prep[i] = Prepare(views[i]);
  result.neighbors.resize(n);
  tbb::parallel_for(0, n, [&](int i) {
    result.neighbors[i] = views[i].neighbors.empty() ? ChooseNeighbors(i, views, prep, options) : views[i].neighbors;
  });
  if (n < options.min_consistent_views) {
    result.seconds = timer.ElapsedMs() / 1000.0;
    return result;
  }

  const PixelFuser fuser(views, prep, result.neighbors, options);
  const int step = options.pixel_step;
  std::vector<cv::Mat> consistent;
  if (options.deduplicate) consistent = MarkConsistentPixels(fuser, step);
  for (int i = 0; i < n; ++i) EmitViewPoints(fuser, i, step, options.deduplicate ? &consistent : nullptr, &result);
  result.seconds = timer.ElapsedMs() / 1000.0;
  return result;
}

}  // namespace dnd
