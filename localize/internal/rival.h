#pragma once
// The poses that compete with a pose, each searched by active search like it, so
// that the verification can compare what each re-matches: the rival, the best other
// minimum of the reprojection cost on the same merged correspondences
// (PoseVerificationOptions::find_rival), and the competitor elsewhere, the place the
// correspondences the pose does not explain fit (always looked for).
#include <optional>
#include <vector>

#include <Eigen/Core>

#include "core/camera.h"
#include "core/rigid3.h"
#include "localize/absolute_pose.h"
#include "localize/internal/hypotheses.h"
#include "localize/localizer.h"

namespace dnd::internal {

struct Rival {
  bool found = false;
  Rigid3d pose;          // cam_from_world
  int inliers = 0;       // its inliers on its own correspondences after active search
  int pose_inliers = 0;  // the chosen pose's, counted the same way
};

// The two kinds of rival, scored apart (localize/internal/verify_pose.h): one found
// by the excluding RANSAC is another minimum the first correspondences hold; one
// from a slide start is a point of the valley the verification placed there, always
// available, so it refuses a pose only by re-matching more points than it.
struct Rivals {
  Rival excluded;  // FindRival's
  Rival slid;      // the best of the SlideStarts'
};

// The best pose beyond the verification's competitor distance or rotation from
// `pose` on these correspondences (RANSAC with `pose`'s surroundings excluded),
// kept only when it explains at least half as many of them as `pose` (less could
// not refuse it at the default scoring) and its refinement stays out there: one
// that slides back is `pose` seen from the slope of its own minimum. Another
// minimum that explains the same correspondences is what a far wall with few near
// points gives, where a rotation trades for a translation.
std::optional<Rigid3d> FindRival(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options,
                                 const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                                 const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose);

// The best pose beyond the competitor distance or rotation of `pose` on the
// correspondences `pose` does not explain (another retrieved place: a repeated shop
// front, a twin corridor), with at least competitor_min_inliers inliers and its
// refinement staying out there; `rest_pixels` / `rest_points` receive those
// correspondences. nullopt: none.
std::optional<Rigid3d> FindElsewhere(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options,
                                     const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                                     const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose,
                                     std::vector<Eigen::Vector2d>* rest_pixels,
                                     std::vector<Eigen::Vector3d>* rest_points);

// Starts along the valley of a far-seen pose: the camera centre moved by step_m
// along its own x and y axes (both ways: four poses), each turned so that the point
// straight ahead at the median depth of `points_in_world` (in front of `pose`) keeps
// its pixel. Where every point is near that depth, such a sideways step traded for
// a turn still explains most of the pose's correspondences (tiny seed 7's sfm map:
// 77-87 of 97 at 4 px, 1 m away), so a better minimum along it is missed by a
// RANSAC that excludes the pose's surroundings only when it explains fewer of the
// first correspondences. Empty when no point is in front or step_m <= 0.
std::vector<Rigid3d> SlideStarts(const Rigid3d& pose, const std::vector<Eigen::Vector3d>& points_in_world,
                                 double step_m);

// The rivals: FindRival on the first correspondences and, with
// verification.rival_slide_m > 0, the SlideStarts of the chosen pose's inliers
// (started on its own correspondences), each searched around by active search; a
// slide start counts only when its search kept a round (one its own re-matching
// never moved is a point on the pose's slope, not a minimum). Of each kind, the
// one re-matching most points that still lies beyond the competitor distance or
// rotation is `found`, against the chosen pose (`chosen`; searched here on a copy
// when `chosen_searched` is false, so that both counts are of re-matched points).
// Neither replaces the pose: a rival that re-matches more is no better evidence for
// itself than for the pose (on `small`, taking it registered two poses 1.4 m off
// that were otherwise refused).
Rivals SearchRival(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                   const MatchAround& match, const std::vector<Eigen::Vector2d>& pixels,
                   const std::vector<Eigen::Vector3d>& points, const Hypothesis& chosen, bool chosen_searched);

// FindElsewhere's pose, searched by active search, against `pose`: each counted by
// what active search re-matches at its final pose (the correspondences found at
// the final radius that it explains at the active-search threshold). Counted on
// the first correspondences, a place whose few matches were all the retrieval gave
// it would be weighed before either re-matched (venue q20/000002: 11 against 12
// there, 10 against 112 re-matched). Not found: Rival::found false.
Rival SearchElsewhere(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                      const MatchAround& match, const std::vector<Eigen::Vector2d>& pixels,
                      const std::vector<Eigen::Vector3d>& points, const Rigid3d& pose);

}  // namespace dnd::internal
