#pragma once
// The rival of a pose: the best other minimum of the reprojection cost on the same
// merged correspondences (PoseVerificationOptions::find_rival), searched by active
// search like the pose, so that the verification can compare what each re-matches.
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

// FindRival on the first correspondences, then both the rival and the chosen
// pose (`chosen`; searched here on a copy when `chosen_searched` is false, so that
// both counts are of re-matched points) searched around: `found` when the rival
// still lies beyond the competitor distance or rotation. It never replaces the
// pose: a rival that re-matches more is no better evidence for itself than for the
// pose (on `small`, taking it registered two poses 1.4 m off that were otherwise
// refused).
Rival SearchRival(const LocalizerOptions& options, const AbsolutePoseOptions& pose_options, const Camera& camera,
                  const MatchAround& match, const std::vector<Eigen::Vector2d>& pixels,
                  const std::vector<Eigen::Vector3d>& points, const Hypothesis& chosen, bool chosen_searched);

}  // namespace dnd::internal
