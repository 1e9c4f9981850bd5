#include "localize/internal/rival.h"

#include <algorithm>
#include <string>

#include "localize/internal/pose_steps.h"

namespace dnd::internal {

std::optional<Rigid3d> FindRival(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options,
                                 const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                                 const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose) {
  const PoseVerificationOptions& o = options.verification;
  const double threshold_px = options.pose.ransac.max_error;
  const int own = CountInliers(camera, pose, pixels, points, threshold_px);
  const int weakest = std::max(o.competitor_min_inliers, own / 2);
  if (static_cast<int>(pixels.size()) < weakest) return std::nullopt;
  AbsolutePoseOptions elsewhere = pose_options;
  elsewhere.ransac.seed = pose_options.ransac.seed + 32452843ull;
  elsewhere.ransac.max_alternatives = 0;
  elsewhere = WithIterationCap(elsewhere, weakest, pixels.size());
  elsewhere.excluded_pose = pose;
  elsewhere.exclusion_center_distance_m = o.competitor_min_distance_m;
  elsewhere.exclusion_rotation_deg = o.competitor_min_rotation_deg;
  const AbsolutePoseReport other = EstimateAbsolutePose(camera, pixels, points, elsewhere);
  if (!other.success || other.num_inliers < weakest) return std::nullopt;
  Rigid3d rival = other.cam_from_world;
  std::vector<char> inliers = other.inlier_mask;
  PoseRefinementReport refined;
  std::string why;
  if (!RefineTwice(camera, pixels, points, threshold_px, options.refinement, &rival, &inliers, &refined, &why)) {
    return std::nullopt;
  }
  if (CenterErrorM(rival, pose) <= o.competitor_min_distance_m &&
      RotationErrorDeg(rival, pose) <= o.competitor_min_rotation_deg) {
    return std::nullopt;
  }
  if (std::count(inliers.begin(), inliers.end(), 1) < weakest) return std::nullopt;
  return rival;
}

Rival SearchRival(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                  const MatchAround& match, const std::vector<Eigen::Vector2d>& pixels,
                  const std::vector<Eigen::Vector3d>& points, const Hypothesis& chosen, bool chosen_searched) {
  const std::optional<Rigid3d> other = FindRival(options, pose_options, camera, pixels, points, chosen.pose);
  if (!other) return {};
  Hypothesis own = chosen;
  if (!chosen_searched) SearchAround(options, pose_options, camera, match, &own);
  Hypothesis challenger{*other, pixels, points, InlierMask(camera, *other, pixels, points, options.pose.ransac.max_error),
                        {}};
  SearchAround(options, pose_options, camera, match, &challenger);
  const PoseVerificationOptions& vo = options.verification;
  if (CenterErrorM(challenger.pose, own.pose) > vo.competitor_min_distance_m ||
      RotationErrorDeg(challenger.pose, own.pose) > vo.competitor_min_rotation_deg) {
    return Rival{true, challenger.pose, challenger.kept_inliers, own.kept_inliers};
  }
  return {};
}

}  // namespace dnd::internal
