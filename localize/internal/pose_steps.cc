#include "localize/internal/pose_steps.h"

#include <algorithm>

#include "core/ransac.h"

namespace dnd::internal {

std::vector<char> InlierMask(const Camera& camera, const Rigid3d& cam_from_world,
                             const std::vector<Eigen::Vector2d>& pixels,
                             const std::vector<Eigen::Vector3d>& points_in_world, double threshold_px) {
  const double t2 = threshold_px * threshold_px;
  std::vector<char> mask(pixels.size());
  for (size_t i = 0; i < pixels.size(); ++i) {
    mask[i] = SquaredReprojectionError(camera, cam_from_world, pixels[i], points_in_world[i]) <= t2;
  }
  return mask;
}

int CountInliers(const Camera& camera, const Rigid3d& cam_from_world, const std::vector<Eigen::Vector2d>& pixels,
                 const std::vector<Eigen::Vector3d>& points_in_world, double threshold_px) {
  const std::vector<char> mask = InlierMask(camera, cam_from_world, pixels, points_in_world, threshold_px);
  return static_cast<int>(std::count(mask.begin(), mask.end(), 1));
}

AbsolutePoseOptions WithIterationCap(AbsolutePoseOptions options, int weakest_inliers, size_t n) {
  const double weakest = std::min(1.0, static_cast<double>(weakest_inliers) / std::max<size_t>(1, n));
  options.ransac.max_iterations =
      RequiredIterations(weakest, 3, options.ransac.confidence, options.ransac.max_iterations);
  options.ransac.min_iterations = std::min(50, options.ransac.max_iterations);
  return options;
}

void SelectInliers(const std::vector<Eigen::Vector2d>& pixels, const std::vector<Eigen::Vector3d>& points_in_world,
                   const std::vector<char>& mask, std::vector<Eigen::Vector2d>* inlier_pixels,
                   std::vector<Eigen::Vector3d>* inlier_points) {
  inlier_pixels->clear();
  inlier_points->clear();
  for (size_t i = 0; i < mask.size(); ++i) {
    if (!mask[i]) continue;
    inlier_pixels->push_back(pixels[i]);
    inlier_points->push_back(points_in_world[i]);
  }
}

bool RefineTwice(const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                 const std::vector<Eigen::Vector3d>& points_in_world, double threshold_px,
                 const PoseRefinementOptions& options, Rigid3d* pose, std::vector<char>* inliers,
                 PoseRefinementReport* refined, std::string* why) {
  PoseRefinementOptions no_covariance = options;
  no_covariance.compute_covariance = false;
  for (int pass = 0; pass < 2; ++pass) {
    std::vector<Eigen::Vector2d> inlier_pixels;
    std::vector<Eigen::Vector3d> inlier_points;
    SelectInliers(pixels, points_in_world, *inliers, &inlier_pixels, &inlier_points);
    *refined = RefineAbsolutePose(camera, inlier_pixels, inlier_points, *pose, no_covariance);
    if (!refined->success) {
      *why = refined->reason;
      return false;
    }
    *pose = refined->cam_from_world;
    *inliers = InlierMask(camera, *pose, pixels, points_in_world, threshold_px);
  }
  return true;
}

}  // namespace dnd::internal
