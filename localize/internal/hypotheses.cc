#include "localize/internal/hypotheses.h"

#include <algorithm>
#include <cmath>
#include <string>
#include <utility>

#include "localize/internal/pose_steps.h"

namespace dnd::internal {

double SearchRadiusPx(const Camera& camera, double angle_deg) {
  return 0.5 * (camera.FocalX() + camera.FocalY()) * std::tan(angle_deg * M_PI / 180.0);
}

void SearchAround(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                  const MatchAround& match, Hypothesis* h) {
  const ActiveSearchOptions& as = options.active_search;
  const double initial_radius_px = SearchRadiusPx(camera, as.initial_radius_deg);
  const double final_radius_px = SearchRadiusPx(camera, as.radius_deg);
  h->kept_inliers = CountInliers(camera, h->pose, h->pixels, h->points, as.ransac_px);
  for (int round = 0; round < as.rounds; ++round) {
    std::vector<Eigen::Vector2d> as_pixels;
    std::vector<Eigen::Vector3d> as_points;
    const double radius = std::max(final_radius_px, initial_radius_px / std::pow(2.0, round));
    match(h->pose, radius, &as_pixels, &as_points);
    h->matches = static_cast<int>(as_pixels.size());
    if (static_cast<int>(as_pixels.size()) < options.min_inliers) break;
    AbsolutePoseOptions as_options = pose_options;
    as_options.ransac.max_error = as.ransac_px;
    as_options.ransac.seed = pose_options.ransac.seed + 7919ull * (round + 1);
    const AbsolutePoseReport as_ransac = EstimateAbsolutePose(
        camera, as_pixels, as_points, WithIterationCap(as_options, options.min_inliers, as_pixels.size()));
    if (!as_ransac.success) break;
    Rigid3d as_pose = as_ransac.cam_from_world;
    std::vector<char> as_inliers = as_ransac.inlier_mask;
    PoseRefinementReport as_refined;
    std::string why;
    if (!RefineTwice(camera, as_pixels, as_points, as.ransac_px, options.refinement, &as_pose, &as_inliers,
                     &as_refined, &why)) {
      break;
    }
    const int as_count = static_cast<int>(std::count(as_inliers.begin(), as_inliers.end(), 1));
    if (as_count <= h->kept_inliers || CenterErrorM(as_pose, h->pose) > options.max_refinement_shift_m) break;
    h->pose = as_pose;
    h->pixels = std::move(as_pixels);
    h->points = std::move(as_points);
    h->inliers = std::move(as_inliers);
    h->refined = as_refined;
    h->kept_inliers = as_count;
    h->rounds = round + 1;
  }
}

namespace {

// A hypothesis refined from `start` on its correspondences at the first
// threshold; false when the refinement fails or slides more than
// max_refinement_shift_m (an unstable start).
bool RefineStart(const LocalizerOptions& options, const Camera& camera, const Rigid3d& start, Hypothesis* h) {
  std::string why;
  return RefineTwice(camera, h->pixels, h->points, options.pose.ransac.max_error, options.refinement, &h->pose,
                     &h->inliers, &h->refined, &why) &&
         CenterErrorM(h->pose, start) <= options.max_refinement_shift_m;
}

}  // namespace

Hypothesis ChooseHypothesis(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options,
                            const Camera& camera, const MatchAround& match, const AbsolutePoseReport& ransac,
                            const std::vector<Eigen::Vector2d>& pixels, const std::vector<Eigen::Vector3d>& points,
                            Hypothesis primary) {
  // Poses that active search started from or ended at: a further hypothesis that
  // refines to one of them would only repeat the search.
  std::vector<Rigid3d> searched;
  auto search_if_new = [&](Hypothesis* h) {
    for (const Rigid3d& p : searched) {
      if (RotationErrorDeg(p, h->pose) < pose_options.alternative_min_rotation_deg &&
          CenterErrorM(p, h->pose) < pose_options.alternative_min_center_distance_m) {
        return false;
      }
    }
    searched.push_back(h->pose);
    SearchAround(options, pose_options, camera, match, h);
    searched.push_back(h->pose);
    return true;
  };
  auto take_if_better = [&](Hypothesis* h) {
    if (search_if_new(h) && h->rounds > 0 && h->kept_inliers > primary.kept_inliers) primary = std::move(*h);
  };
  search_if_new(&primary);
  Hypothesis second;
  for (size_t i = 0; i < ransac.inlier_mask.size(); ++i) {
    if (ransac.inlier_mask[i]) continue;
    second.pixels.push_back(pixels[i]);
    second.points.push_back(points[i]);
  }
  if (static_cast<int>(second.pixels.size()) >= options.min_inliers) {
    AbsolutePoseOptions rest_options = pose_options;
    rest_options.ransac.seed = pose_options.ransac.seed + 104729ull;
    const AbsolutePoseReport rest = EstimateAbsolutePose(
        camera, second.pixels, second.points, WithIterationCap(rest_options, options.min_inliers, second.pixels.size()));
    if (rest.success && rest.num_inliers >= options.min_inliers) {
      second.pose = rest.cam_from_world;
      second.inliers = rest.inlier_mask;
      if (RefineStart(options, camera, rest.cam_from_world, &second)) take_if_better(&second);
    }
  }
  // The runner-up poses (distinct hypotheses that explain a good share of the same
  // matches), each verified the same way.
  const int min_alternative_inliers =
      std::max(options.min_inliers, static_cast<int>(std::ceil(options.active_search.min_alternative_inlier_fraction *
                                                              ransac.num_inliers)));
  for (size_t a = 0; a < ransac.alternatives.size(); ++a) {
    if (ransac.alternative_inliers[a] < min_alternative_inliers) continue;
    Hypothesis alternative{ransac.alternatives[a], pixels, points, {}, {}};
    alternative.inliers = InlierMask(camera, alternative.pose, pixels, points, options.pose.ransac.max_error);
    if (RefineStart(options, camera, ransac.alternatives[a], &alternative)) take_if_better(&alternative);
  }
  return primary;
}

}  // namespace dnd::internal
