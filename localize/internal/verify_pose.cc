#include "localize/internal/verify_pose.h"

#include <algorithm>
#include <cmath>
#include <utility>

#include "localize/internal/pose_steps.h"

namespace dnd::internal {
namespace {

double Clamp01(double x) { return std::clamp(x, 0.0, 1.0); }

bool NearAnyCenter(const Rigid3d& cam_from_world, const std::vector<Eigen::Vector3d>& centers, double max_m) {
  const Eigen::Vector3d c = CameraCenterInWorld(cam_from_world);
  return std::any_of(centers.begin(), centers.end(),
                     [&](const Eigen::Vector3d& d) { return (d - c).squaredNorm() <= max_m * max_m; });
}

}  // namespace

double InlierSpread(const std::vector<cv::KeyPoint>& keypoints, const std::vector<Eigen::Vector2d>& pixels,
                    const std::vector<char>& inliers, const Camera& camera, int grid_cols, int grid_rows) {
  const int cells = grid_cols * grid_rows;
  std::vector<char> has_keypoint(cells, 0), has_inlier(cells, 0);
  auto cell = [&](double x, double y) {
    const int cx = std::clamp(static_cast<int>((x + 0.5) * grid_cols / camera.width), 0, grid_cols - 1);
    const int cy = std::clamp(static_cast<int>((y + 0.5) * grid_rows / camera.height), 0, grid_rows - 1);
    return cy * grid_cols + cx;
  };
  for (const cv::KeyPoint& kp : keypoints) has_keypoint[cell(kp.pt.x, kp.pt.y)] = 1;
  for (size_t i = 0; i < pixels.size(); ++i) {
    if (inliers[i]) has_inlier[cell(pixels[i].x(), pixels[i].y())] = 1;
  }
  const int with_keypoints = static_cast<int>(std::count(has_keypoint.begin(), has_keypoint.end(), 1));
  const int with_inliers = static_cast<int>(std::count(has_inlier.begin(), has_inlier.end(), 1));
  return with_keypoints > 0 ? static_cast<double>(with_inliers) / with_keypoints : 0.0;
}

void Standardise(std::vector<double>* v) {
  std::vector<double> sorted = *v;
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double median = sorted[sorted.size() / 2];
  for (double& x : sorted) x = std::abs(x - median);
  std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
  const double scale = 1.4826 * std::max(1.0, sorted[sorted.size() / 2]);
  for (double& x : *v) x = (x - median) / scale;
}

void CheckCompetitor(const LocalizerOptions& options, const Camera& camera, const PoseToVerify& p,
                     PoseVerification* v) {
  const PoseVerificationOptions& o = options.verification;
  v->pose_inliers_first =
      CountInliers(camera, p.pose, *p.pixels_first, *p.points_first, options.pose.ransac.max_error);
  v->competitor_score = 1.0;
  // `own`: the pose's inliers counted as the competitor's are.
  auto consider = [&](const Rigid3d& competitor, int competitor_inliers, int own, double score, const char* kind) {
    const double distance = CenterErrorM(competitor, p.pose);
    const double rotation = RotationErrorDeg(competitor, p.pose);
    if (competitor_inliers < o.competitor_min_inliers) return;
    if (distance <= o.competitor_min_distance_m && rotation <= o.competitor_min_rotation_deg) return;
    if (p.database_centers && !NearAnyCenter(competitor, *p.database_centers, o.competitor_max_database_distance_m)) {
      return;
    }
    if (score >= v->competitor_score && v->competitor_inliers > 0) return;
    v->competitor_inliers = competitor_inliers;
    v->competitor_pose_inliers = own;
    v->competitor_distance_m = distance;
    v->competitor_rotation_deg = rotation;
    v->competitor_score = score;
    v->competitor_kind = kind;
  };
  // Both counts are of re-matched points, each around its own pose: their
  // difference in Poisson standard deviations.
  auto margin_score = [&](const Rival& rival, double required_sigma) {
    const double margin =
        (rival.pose_inliers - rival.inliers) / std::sqrt(std::max(1, rival.pose_inliers + rival.inliers));
    return Clamp01(0.5 + (margin - required_sigma) / o.rival_good_margin_sigma);
  };
  const double one_sided = 0.5 * o.rival_good_margin_sigma;
  // Another place that re-matches about as many points is a real ambiguity (the
  // twin front), however well the pose is supported: no allowance for strong poses.
  if (p.elsewhere.found) {
    v->elsewhere_score = margin_score(p.elsewhere, one_sided);
    consider(p.elsewhere.pose, p.elsewhere.inliers, p.elsewhere.pose_inliers, v->elsewhere_score, "elsewhere");
  }
  auto score_rival = [&](const Rival& rival, double required_sigma) {
    const double score = margin_score(rival, required_sigma);
    if (v->rival_score >= 0 && score >= v->rival_score) return;
    v->rival_score = score;
    v->rival_inliers = rival.inliers;
    v->rival_pose_inliers = rival.pose_inliers;
    v->rival_distance_m = CenterErrorM(rival.pose, p.pose);
    v->rival_rotation_deg = RotationErrorDeg(rival.pose, p.pose);
    consider(rival.pose, rival.inliers, rival.pose_inliers, score, "rival");
  };
  if (p.rival.found) {
    const bool strong = p.num_inliers >= o.rival_strong_inliers && v->spread >= o.rival_strong_spread;
    score_rival(p.rival, strong ? 0.0 : one_sided);
  }
  if (p.slid_rival.found) score_rival(p.slid_rival, 0.0);
}

void CheckRender(const PoseVerificationOptions& o, const RenderMap& render_map, const Camera& camera,
                 const Rigid3d& pose, const cv::Mat& grey, PoseVerification* v) {
  if (grey.empty()) return;
  const MapBundle& map = *render_map.map;
  const Eigen::Vector3d center = CameraCenterInWorld(pose);
  const Eigen::Vector3d axis = pose.rotation.conjugate() * Eigen::Vector3d::UnitZ();
  const double min_cos = std::cos(o.render_max_angle_deg * M_PI / 180.0);
  std::vector<std::pair<double, size_t>> near;
  for (size_t i = 0; i < map.images.size(); ++i) {
    const double d = ((*render_map.image_centers)[i] - center).norm();
    if (d > o.render_max_distance_m) continue;
    const Eigen::Vector3d other_axis = map.images[i].cam_from_world.rotation.conjugate() * Eigen::Vector3d::UnitZ();
    if (axis.dot(other_axis) < min_cos) continue;
    near.emplace_back(d, i);
  }
  std::sort(near.begin(), near.end());
  if (static_cast<int>(near.size()) > o.render_images) near.resize(o.render_images);
  std::vector<char> seen(map.points.size(), 0);
  std::vector<double> map_grey, image_grey;
  for (const auto& [d, i] : near) {
    for (const int32_t id : (*render_map.database)[i].point_ids) {
      if (seen[id]) continue;
      seen[id] = 1;
      const MapPoint& point = map.points[id];
      const Eigen::Vector3d point_in_cam = pose * point.point_in_world.cast<double>();
      if (point_in_cam.z() < 0.05) continue;
      const Eigen::Vector2d uv = camera.ImgFromCam(point_in_cam);
      const int x = static_cast<int>(std::lround(uv.x())), y = static_cast<int>(std::lround(uv.y()));
      if (x < 0 || y < 0 || x >= grey.cols || y >= grey.rows) continue;
      map_grey.push_back(0.299 * point.color[0] + 0.587 * point.color[1] + 0.114 * point.color[2]);
      image_grey.push_back(grey.at<uint8_t>(y, x));
    }
  }
  v->render_points = static_cast<int>(map_grey.size());
  // A map without colours (all one grey: bundles assembled in code) cannot be
  // compared.
  const bool coloured = std::any_of(map_grey.begin(), map_grey.end(),
                                    [&](double g) { return std::abs(g - map_grey.front()) > 1.0; });
  if (v->render_points < o.render_min_points || !coloured) return;
  Standardise(&map_grey);
  Standardise(&image_grey);
  int agree = 0;
  for (size_t k = 0; k < map_grey.size(); ++k) agree += std::abs(map_grey[k] - image_grey[k]) <= o.render_tolerance_sd;
  v->render_agreement = static_cast<double>(agree) / v->render_points;
  v->render_score = Clamp01((v->render_agreement - o.render_chance) / (o.render_good - o.render_chance));
}

PoseVerification VerifyPose(const LocalizerOptions& options, const std::vector<cv::KeyPoint>& keypoints,
                            const Camera& camera, const PoseToVerify& p, const RenderMap& map, const cv::Mat& grey) {
  const PoseVerificationOptions& o = options.verification;
  PoseVerification v;
  v.checked = true;
  v.inlier_score = Clamp01(static_cast<double>(p.num_inliers) / o.good_inliers);
  v.spread = InlierSpread(keypoints, *p.pixels, *p.inliers, camera, o.grid_cols, o.grid_rows);
  v.spread_score = Clamp01(v.spread / o.good_spread);
  CheckCompetitor(options, camera, p, &v);
  CheckRender(o, map, camera, p.pose, grey, &v);
  // Covariance: the camera centre's 1-sigma.
  const double sigma_m = std::sqrt(std::max(0.0, p.covariance.bottomRightCorner<3, 3>().trace()));
  v.covariance_score = options.refinement.compute_covariance
                           ? Clamp01((o.bad_sigma_m - sigma_m) / (o.bad_sigma_m - o.good_sigma_m))
                           : -1.0;
  v.confidence = 1.0;
  v.weakest = "none";
  for (const auto& [name, score] : {std::pair<const char*, double>{"inliers", v.inlier_score},
                                    {"spread", v.spread_score},
                                    {"competitor", v.competitor_score},
                                    {"render", o.render_in_confidence ? v.render_score : -1.0},
                                    {"covariance", v.covariance_score}}) {
    if (score >= 0 && score < v.confidence) {
      v.confidence = score;
      v.weakest = name;
    }
  }
  return v;
}

}  // namespace dnd::internal
