#pragma once
// The pose steps every hypothesis of the localiser goes through (localize/localizer.cc):
// counting the correspondences a pose explains, capping a RANSAC's samples, and
// the two-pass refinement. One definition each, so the pose, its alternatives, its
// competitor and its rival are measured the same way.
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera.h"
#include "core/rigid3.h"
#include "localize/absolute_pose.h"

namespace dnd::internal {

// 1 for each correspondence whose reprojection error at `cam_from_world` is at most
// threshold_px (a point behind the camera never is).
std::vector<char> InlierMask(const Camera& camera, const Rigid3d& cam_from_world,
                             const std::vector<Eigen::Vector2d>& pixels,
                             const std::vector<Eigen::Vector3d>& points_in_world, double threshold_px);
int CountInliers(const Camera& camera, const Rigid3d& cam_from_world, const std::vector<Eigen::Vector2d>& pixels,
                 const std::vector<Eigen::Vector3d>& points_in_world, double threshold_px);

// The correspondences `mask` marks, in their order (the set a refinement runs on).
void SelectInliers(const std::vector<Eigen::Vector2d>& pixels, const std::vector<Eigen::Vector3d>& points_in_world,
                   const std::vector<char>& mask, std::vector<Eigen::Vector2d>* inlier_pixels,
                   std::vector<Eigen::Vector3d>* inlier_points);

// `options` with ransac.max_iterations lowered to what it takes to draw, at
// ransac.confidence, one all-inlier sample of the weakest model that would still
// be accepted (weakest_inliers of n correspondences): a model with fewer inliers is
// rejected anyway. Without this cap a hopeless set (the outliers of the first
// model, a few dozen points) ran all the samples, ~40 % of a query's time.
// ransac.min_iterations becomes min(50, that).
AbsolutePoseOptions WithIterationCap(AbsolutePoseOptions options, int weakest_inliers, size_t n);

// Two Ceres passes over the inliers of `pose` (re-collected at threshold_px after
// each: the refined pose usually explains a few more), without covariance (it is
// computed once, for the chosen pose). False with `why` when a pass fails; `pose`,
// `inliers` and `refined` then hold what the passes before it gave.
bool RefineTwice(const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                 const std::vector<Eigen::Vector3d>& points_in_world, double threshold_px,
                 const PoseRefinementOptions& options, Rigid3d* pose, std::vector<char>* inliers,
                 PoseRefinementReport* refined, std::string* why);

}  // namespace dnd::internal
