#include "localize/retrieval_recall.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "core/error.h"

namespace dnd {

bool RetrievalRelevanceOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (min_shared_points < 1) return fail("min_shared_points must be >= 1");
  if (!(depth_tolerance_m >= 0) || !(depth_tolerance_rel >= 0)) return fail("depth tolerances must be >= 0");
  if (!(max_view_angle_deg > 0 && max_view_angle_deg <= 180)) return fail("max_view_angle_deg must be in (0, 180]");
  if (!(max_distance_ratio >= 1)) return fail("max_distance_ratio must be >= 1");
  return true;
}

namespace {

// The box of normalised (undistorted) coordinates that the image's border spans.
// A point outside it cannot be in the image; testing this before the distorted
// projection matters because a strong radial term (TUM fr1's k3 = 1.16) folds
// points far outside the field of view back into the image.
struct NormalizedBox {
  double min_x = 0, max_x = 0, min_y = 0, max_y = 0;
};

NormalizedBox BoxOfImage(const Camera& camera) {
  NormalizedBox box{std::numeric_limits<double>::max(), -std::numeric_limits<double>::max(),
                    std::numeric_limits<double>::max(), -std::numeric_limits<double>::max()};
  auto add = [&](double u, double v) {
    const Eigen::Vector3d n = camera.CamFromImg(Eigen::Vector2d(u, v));
    box.min_x = std::min(box.min_x, n.x());
    box.max_x = std::max(box.max_x, n.x());
    box.min_y = std::min(box.min_y, n.y());
    box.max_y = std::max(box.max_y, n.y());
  };
  const double w = camera.width - 1.0, h = camera.height - 1.0;
  const int steps = 32;
  for (int i = 0; i <= steps; ++i) {
    const double s = static_cast<double>(i) / steps;
    add(s * w, 0.0);
    add(s * w, h);
    add(0.0, s * h);
    add(w, s * h);
  }
  return box;
}

}  // namespace

std::vector<int> CovisiblePointsPerImage(const MapBundle& map, const Camera& camera, const Rigid3d& cam_from_world,
                                         const cv::Mat& depth, const RetrievalRelevanceOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("retrieval relevance options: " + why);
  camera.Validate("query camera");
  if (!depth.empty() && (depth.type() != CV_32FC1 || depth.cols != camera.width || depth.rows != camera.height)) {
    throw InputError("query depth must be CV_32FC1 of the camera's size " + std::to_string(camera.width) + "x" +
                     std::to_string(camera.height) + ", got " + std::to_string(depth.cols) + "x" +
                     std::to_string(depth.rows) + " of type " + std::to_string(depth.type()));
  }
  const NormalizedBox box = BoxOfImage(camera);
  // Which points the query sees (one pass over the points); the viewpoint tests
  // below need the observing image, so they come per observation.
  std::vector<char> visible(map.points.size(), 0);
  for (size_t p = 0; p < map.points.size(); ++p) {
    const Eigen::Vector3d in_cam = cam_from_world * map.points[p].point_in_world.cast<double>();
    if (in_cam.z() <= 1e-6) continue;
    const double x = in_cam.x() / in_cam.z(), y = in_cam.y() / in_cam.z();
    if (x < box.min_x || x > box.max_x || y < box.min_y || y > box.max_y) continue;
    const Eigen::Vector2d pixel = camera.ImgFromCam(in_cam);
    const int u = static_cast<int>(std::lround(pixel.x())), v = static_cast<int>(std::lround(pixel.y()));
    if (u < 0 || v < 0 || u >= camera.width || v >= camera.height) continue;
    if (!depth.empty()) {
      const float d = depth.at<float>(v, u);
      if (!(d > 0) || !std::isfinite(d)) continue;
      const double tolerance = std::max(options.depth_tolerance_m, options.depth_tolerance_rel * d);
      if (std::abs(in_cam.z() - d) > tolerance) continue;
    }
    visible[p] = 1;
  }
  const Eigen::Vector3d query_centre = CameraCenterInWorld(cam_from_world);
  const double cos_max = std::cos(options.max_view_angle_deg * M_PI / 180.0);
  std::vector<int> counts(map.images.size(), 0);
  std::vector<char> counted(map.points.size(), 0);
  for (size_t i = 0; i < map.images.size(); ++i) {
    const MapImage& image = map.images[i];
    const Eigen::Vector3d centre = CameraCenterInWorld(image.cam_from_world);
    std::vector<int32_t> touched;
    for (const int32_t p : image.point_ids) {
      if (p < 0 || static_cast<size_t>(p) >= map.points.size() || !visible[p] || counted[p]) continue;
      const Eigen::Vector3d point = map.points[p].point_in_world.cast<double>();
      const Eigen::Vector3d to_query = query_centre - point, to_image = centre - point;
      const double dq = to_query.norm(), di = to_image.norm();
      if (dq <= 1e-9 || di <= 1e-9) continue;
      if (to_query.dot(to_image) < cos_max * dq * di) continue;
      if (std::max(dq, di) > options.max_distance_ratio * std::min(dq, di)) continue;
      counted[p] = 1;  // an image may observe a point twice (two keypoints): count it once
      touched.push_back(p);
    }
    counts[i] = static_cast<int>(touched.size());
    for (const int32_t p : touched) counted[p] = 0;
  }
  return counts;
}

std::vector<int> RelevantImages(const std::vector<int>& covisible, int min_shared_points) {
  std::vector<int> out;
  for (size_t i = 0; i < covisible.size(); ++i)
    if (covisible[i] >= min_shared_points) out.push_back(static_cast<int>(i));
  return out;
}

RecallAtK ComputeRecallAtK(const std::vector<std::vector<int>>& ranked, const std::vector<std::vector<int>>& relevant,
                           const std::vector<int>& k) {
  if (ranked.size() != relevant.size()) {
    throw InputError("recall@k: " + std::to_string(ranked.size()) + " ranked lists for " +
                     std::to_string(relevant.size()) + " relevance lists");
  }
  for (const int cut : k)
    if (cut < 1) throw InputError("recall@k: k must be >= 1, got " + std::to_string(cut));
  RecallAtK out;
  out.k = k;
  out.queries = static_cast<int>(ranked.size());
  std::vector<int> hits(k.size(), 0);
  for (size_t q = 0; q < ranked.size(); ++q) {
    if (relevant[q].empty()) continue;
    ++out.judged;
    // Rank of the first relevant image (the shortlist's length when none).
    size_t first = ranked[q].size();
    for (size_t r = 0; r < ranked[q].size() && first == ranked[q].size(); ++r)
      if (std::find(relevant[q].begin(), relevant[q].end(), ranked[q][r]) != relevant[q].end()) first = r;
    for (size_t j = 0; j < k.size(); ++j) hits[j] += first < ranked[q].size() && first < static_cast<size_t>(k[j]);
  }
  for (const int h : hits) out.recall.push_back(out.judged ? static_cast<double>(h) / out.judged : 0.0);
  return out;
}

}  // namespace dnd
