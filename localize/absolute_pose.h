#pragma once
// Absolute camera pose from 2D-3D correspondences: Lambda Twist P3P (localize/p3p.h)
// inside LO-RANSAC (core/ransac.h), residuals in pixels through the camera
// model so that distorted cameras are handled exactly; then a separate Ceres
// refinement of the 6-DoF pose over the inliers with a robust loss. Estimation and
// refinement are apart (STYLE.md §7): the inlier set is what passes between them.
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "core/camera.h"
#include "core/ransac.h"
#include "core/rigid3.h"

namespace dnd {

struct AbsolutePoseOptions {
  RansacOptions ransac;  // ransac.max_error in pixels
  // Two poses are different hypotheses (ransac.max_alternatives) when they differ by
  // at least this rotation or camera-centre distance.
  double alternative_min_rotation_deg = 2.0;
  double alternative_min_center_distance_m = 0.25;
  // A search for a pose other than a given one (the verification's competitor):
  // when set, models within both exclusion_center_distance_m and
  // exclusion_rotation_deg of excluded_pose are discarded, as minimal solutions and
  // after local optimisation, so the best model found is the best one elsewhere.
  std::optional<Rigid3d> excluded_pose;
  double exclusion_center_distance_m = 0.5;
  double exclusion_rotation_deg = 5.0;
  bool Check(std::string* why) const;
};

// Robust loss for the refinement; spelled once (ToString/FromString).
enum class RobustLoss { kTrivial, kHuber, kCauchy };
std::string RobustLossToString(RobustLoss loss);
RobustLoss RobustLossFromString(const std::string& name);  // throws InputError

struct PoseRefinementOptions {
  RobustLoss loss = RobustLoss::kCauchy;
  double loss_scale_px = 1.0;     // where the robust loss departs from quadratic, pixels
  int max_iterations = 50;        // Levenberg-Marquardt iterations
  double gradient_tolerance = 1e-10;
  // Relative cost change at which LM stops: 1e-6 instead of 1e-8 took the TUM
  // solves from 16.2 to 10.6 iterations on average with the same median error
  // (1.36 cm, 0.549 -> 0.546 deg) and the same recall on tiny seeds 1, 5, 7, 11.
  double function_tolerance = 1e-6;
  bool compute_covariance = true;
  bool Check(std::string* why) const;
};

struct AbsolutePoseReport {
  bool success = false;
  std::string reason;           // why not (empty on success)
  Rigid3d cam_from_world;
  std::vector<char> inlier_mask;  // per correspondence
  int num_inliers = 0;
  int num_trials = 0;
  int num_local_optimizations = 0;
  // Runner-up poses (options.ransac.max_alternatives), cheapest first, locally
  // optimised, each with its inlier count at ransac.max_error.
  std::vector<Rigid3d> alternatives;
  std::vector<int> alternative_inliers;
};

struct PoseRefinementReport {
  bool success = false;
  std::string reason;
  Rigid3d cam_from_world;
  double initial_mean_error_px = 0.0;  // mean reprojection error before refinement
  double final_mean_error_px = 0.0;    // after
  int iterations = 0;
  // Covariance of the pose perturbation [w; t] where cam_from_world =
  // (exp([w]x) * R, t): rotation in radians (left, world->camera), translation in
  // metres; scaled by the residual variance estimated from the refinement
  // (sigma^2 = sum r^2 / (2N - 6)). Zero when not computed or rank deficient.
  Eigen::Matrix<double, 6, 6> covariance = Eigen::Matrix<double, 6, 6>::Zero();
  bool covariance_valid = false;
};

// Squared reprojection error (pixels^2) of a point, or +inf when behind the camera.
double SquaredReprojectionError(const Camera& camera, const Rigid3d& cam_from_world,
                                const Eigen::Vector2d& pixel, const Eigen::Vector3d& point_in_world);

// Robust P3P LO-RANSAC. `pixels[i]` (OpenCV convention) observes `points_in_world[i]`.
// Fails (success = false with a reason) with fewer than 4 correspondences or when no
// model is found; never throws on data (throws InputError on invalid options or
// mismatched sizes).
AbsolutePoseReport EstimateAbsolutePose(const Camera& camera,
                                        const std::vector<Eigen::Vector2d>& pixels,
                                        const std::vector<Eigen::Vector3d>& points_in_world,
                                        const AbsolutePoseOptions& options);

// Minimises the robust sum of squared pixel reprojection errors over the 6-DoF
// pose (Ceres, Levenberg-Marquardt), starting at `initial`, using only the given
// correspondences (pass the RANSAC inliers).
PoseRefinementReport RefineAbsolutePose(const Camera& camera,
                                        const std::vector<Eigen::Vector2d>& pixels,
                                        const std::vector<Eigen::Vector3d>& points_in_world,
                                        const Rigid3d& initial,
                                        const PoseRefinementOptions& options);

}  // namespace dnd
