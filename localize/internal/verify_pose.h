#pragma once
// The checks of PoseVerificationOptions on a pose that passed the inlier tests
// (localize/localizer.h): inlier count, spread over the image, a competing pose,
// the map rendered at the pose, the covariance; the confidence is the lowest score.
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "localize/absolute_pose.h"
#include "localize/active_search.h"
#include "localize/internal/rival.h"
#include "localize/localizer.h"
#include "mapping/map_bundle.h"

namespace dnd::internal {

// The map side of the render check: each database image's points and centre.
struct RenderMap {
  const MapBundle* map = nullptr;
  const std::vector<DatabaseImageIndex>* database = nullptr;  // point ids per image
  const std::vector<Eigen::Vector3d>* image_centers = nullptr;
};

struct PoseToVerify {
  Rigid3d pose;  // cam_from_world
  int num_inliers = 0;
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();  // [rot(rad); t(m)]
  // The pose's final correspondences and inliers ...
  const std::vector<Eigen::Vector2d>* pixels = nullptr;
  const std::vector<char>* inliers = nullptr;
  // ... and the merged image-to-image ones (every retrieved place's), on which the
  // pose and its competitor are compared.
  const std::vector<Eigen::Vector2d>* pixels_first = nullptr;
  const std::vector<Eigen::Vector3d>* points_first = nullptr;
  Rival rival;  // Rivals::excluded
  // The database camera centres (world): a competitor farther than
  // competitor_max_database_distance_m from all of them is no place of the venue.
  // Null: no such bound.
  const std::vector<Eigen::Vector3d>* database_centers = nullptr;
  Rival slid_rival;  // Rivals::slid: refuses only by re-matching more than the pose
  Rival elsewhere;   // SearchElsewhere's: never given the well-supported pose's allowance
};

// Share of the grid cells holding a query keypoint that also hold an inlier (a
// plain wall gives none: inliers cannot be where the image has no features).
double InlierSpread(const std::vector<cv::KeyPoint>& keypoints, const std::vector<Eigen::Vector2d>& pixels,
                    const std::vector<char>& inliers, const Camera& camera, int grid_cols, int grid_rows);

// Robust standardisation: (v - median) / (1.4826 MAD), MAD floored at 1 grey level.
void Standardise(std::vector<double>* v);

// Fills v's competitor fields: the best pose elsewhere (beyond competitor_min_distance_m
// or competitor_min_rotation_deg), from (a) the first correspondences the pose does
// not explain (a repeated place: another shop front's points) and (b) the rival,
// each scored by its re-matched inliers against the pose's, in Poisson standard
// deviations.
void CheckCompetitor(const LocalizerOptions& options, const Camera& camera, const PoseToVerify& p,
                     PoseVerification* v);

// Fills v's render fields: the map's grey levels at the pose against `grey` (the
// query, smoothed; empty = not checked).
void CheckRender(const PoseVerificationOptions& o, const RenderMap& map, const Camera& camera, const Rigid3d& pose,
                 const cv::Mat& grey, PoseVerification* v);

// All the checks, and the confidence with the check that gave it.
PoseVerification VerifyPose(const LocalizerOptions& options, const std::vector<cv::KeyPoint>& keypoints,
                            const Camera& camera, const PoseToVerify& p, const RenderMap& map, const cv::Mat& grey);

}  // namespace dnd::internal
