#pragma once
// The localiser's pose hypotheses and their verification by active search
// (localize/active_search.h): each hypothesis re-matches the map around itself for
// a few rounds, and the one that ends explaining the most re-matched points is the
// pose.
#include <functional>
#include <vector>

#include <Eigen/Core>

#include "core/camera.h"
#include "core/rigid3.h"
#include "localize/absolute_pose.h"
#include "localize/localizer.h"

namespace dnd::internal {

struct Hypothesis {
  Rigid3d pose;  // cam_from_world
  std::vector<Eigen::Vector2d> pixels;
  std::vector<Eigen::Vector3d> points;  // in world
  std::vector<char> inliers;            // per correspondence, at the threshold it was refined with
  PoseRefinementReport refined;
  int kept_inliers = 0;  // inliers at active_search.ransac_px after the last kept round
  int rounds = 0;        // rounds kept
  int matches = 0;       // correspondences the last round found
};

// The 2D-3D correspondences active search finds around a pose within a radius
// (ActiveSearch::Match with the query bound).
using MatchAround = std::function<void(const Rigid3d& cam_from_world, double radius_px,
                                       std::vector<Eigen::Vector2d>* pixels, std::vector<Eigen::Vector3d>* points)>;

// An active-search window given as an angle, in pixels of `camera` (mean focal).
double SearchRadiusPx(const Camera& camera, double angle_deg);

// Up to options.active_search.rounds rounds: re-match around the hypothesis (the
// radius halving from the initial one down to the final one), LO-RANSAC and
// refinement on the new set; a round is kept only when it explains more
// correspondences than the pose it started from (compared at the active-search
// threshold so that rounds compete fairly) without moving it more than
// max_refinement_shift_m. The first failing round ends the search.
// `pose_options` is the localiser's RANSAC (its threshold replaced by
// active_search.ransac_px, its seed offset per round).
void SearchAround(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                  const MatchAround& match, Hypothesis* h);

// The first RANSAC's pose (`primary`, refined on `pixels` / `points`) against the
// other hypotheses of the same correspondences: a second RANSAC on the
// correspondences the first model rejected (with few, clustered matches a wrong
// model can win the first RANSAC, while the right one then explains more of the
// re-matched points), and the runner-up poses that explain at least
// active_search.min_alternative_inlier_fraction of its inliers. Each is refined,
// searched unless it refines to a pose already searched, and replaces the primary
// when its search kept a round and explains more. Returns the one chosen.
Hypothesis ChooseHypothesis(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options,
                            const Camera& camera, const MatchAround& match, const AbsolutePoseReport& ransac,
                            const std::vector<Eigen::Vector2d>& pixels, const std::vector<Eigen::Vector3d>& points,
                            Hypothesis primary);

}  // namespace dnd::internal
