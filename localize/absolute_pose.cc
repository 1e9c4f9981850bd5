#include "localize/absolute_pose.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>

#include <Eigen/Dense>

#include "core/error.h"
#include "core/ransac.h"
#include "localize/internal/pose_math.h"
#include "localize/p3p.h"

namespace dnd {

bool AbsolutePoseOptions::Check(std::string* why) const {
  if (!ransac.Check(why)) return false;
  if (ransac.max_alternatives < 0) {
    if (why) *why = "ransac max_alternatives must be >= 0";
    return false;
  }
  if (!(alternative_min_rotation_deg >= 0) || !(alternative_min_center_distance_m >= 0)) {
    if (why) *why = "alternative thresholds must be >= 0";
    return false;
  }
  if (!(exclusion_center_distance_m >= 0) || !(exclusion_rotation_deg >= 0)) {
    if (why) *why = "exclusion thresholds must be >= 0";
    return false;
  }
  return true;
}

double SquaredReprojectionError(const Camera& camera, const Rigid3d& cam_from_world,
                                const Eigen::Vector2d& pixel, const Eigen::Vector3d& point_in_world) {
  const Eigen::Vector3d point_in_cam = cam_from_world * point_in_world;
  if (!(point_in_cam.z() > 1e-9)) return std::numeric_limits<double>::infinity();
  return (camera.ImgFromCam(point_in_cam) - pixel).squaredNorm();
}

namespace {

// P3P on bearings from Camera::CamFromImg; scored in pixels through the camera.
class AbsolutePoseEstimator {
 public:
  using Model = Rigid3d;
  static constexpr int kMinSampleSize = 3;

  AbsolutePoseEstimator(const Camera& camera, const std::vector<Eigen::Vector2d>& pixels,
                        const std::vector<Eigen::Vector3d>& points_in_world, const AbsolutePoseOptions& options)
      : camera_(camera), pixels_(pixels), points_(points_in_world),
        min_rotation_deg_(options.alternative_min_rotation_deg),
        min_center_distance_m_(options.alternative_min_center_distance_m), options_(options) {
    bearings_.reserve(pixels.size());
    for (const auto& p : pixels) bearings_.push_back(camera.CamFromImg(p).normalized());
  }

  int NumData() const { return static_cast<int>(pixels_.size()); }

  void EstimateMinimal(const int* sample, std::vector<Model>* models) const {
    const std::array<Eigen::Vector3d, 3> x = {bearings_[sample[0]], bearings_[sample[1]],
                                              bearings_[sample[2]]};
    const std::array<Eigen::Vector3d, 3> X = {points_[sample[0]], points_[sample[1]],
                                              points_[sample[2]]};
    SolveP3P(x, X, models);
    if (options_.excluded_pose) {
      models->erase(std::remove_if(models->begin(), models->end(), [&](const Model& m) { return Excluded(m); }),
                    models->end());
    }
  }

  // Inside the exclusion region around options.excluded_pose (none: never).
  bool Excluded(const Model& m) const {
    return options_.excluded_pose && CenterErrorM(m, *options_.excluded_pose) <= options_.exclusion_center_distance_m &&
           RotationErrorDeg(m, *options_.excluded_pose) <= options_.exclusion_rotation_deg;
  }

  // Gauss-Newton on the pixel residuals of the given correspondences.
  bool EstimateNonMinimal(const std::vector<int>& indices, Model* model) const {
    Eigen::Matrix3d R = model->RotationMatrix();
    Eigen::Vector3d t = model->translation;
    double prev_cost = std::numeric_limits<double>::infinity();
    for (int iter = 0; iter < 6; ++iter) {
      Eigen::Matrix<double, 6, 6> H = Eigen::Matrix<double, 6, 6>::Zero();
      Eigen::Matrix<double, 6, 1> g = Eigen::Matrix<double, 6, 1>::Zero();
      double cost = 0.0;
      int used = 0;
      for (int i : indices) {
        const Eigen::Vector3d rotated = R * points_[i];
        const Eigen::Vector3d point_in_cam = rotated + t;
        if (point_in_cam.z() <= 1e-9) continue;
        Eigen::Matrix<double, 2, 3> J_proj;
        const Eigen::Vector2d r = camera_.ImgFromCam(point_in_cam, &J_proj) - pixels_[i];
        Eigen::Matrix<double, 2, 6> J;
        J.leftCols<3>() = -J_proj * internal::Skew(rotated);
        J.rightCols<3>() = J_proj;
        H.noalias() += J.transpose() * J;
        g.noalias() += J.transpose() * r;
        cost += r.squaredNorm();
        ++used;
      }
      if (used < 3) return false;
      if (cost > prev_cost * (1 + 1e-12) && iter > 0) break;  // diverging; keep last
      prev_cost = cost;
      H.diagonal() *= 1.0 + 1e-9;  // tiny damping against exact rank deficiency
      const Eigen::Matrix<double, 6, 1> step = -H.ldlt().solve(g);
      if (!step.allFinite()) return false;
      R = internal::ExpSO3(step.head<3>()) * R;
      t += step.tail<3>();
      if (step.norm() < 1e-12) break;
    }
    // Local optimisation may slide a model into the excluded region: it then stays
    // where it was (LoRansac keeps the last model outside).
    const Rigid3d optimised(Eigen::Quaterniond(R), t);
    if (Excluded(optimised)) return false;
    *model = optimised;
    return true;
  }

  bool Distinct(const Model& a, const Model& b) const {
    return RotationErrorDeg(a, b) >= min_rotation_deg_ || CenterErrorM(a, b) >= min_center_distance_m_;
  }

  void SquaredResiduals(const Model& model, std::vector<double>* squared) const {
    squared->resize(pixels_.size());
    const Eigen::Matrix3d R = model.RotationMatrix();
    for (size_t i = 0; i < pixels_.size(); ++i) {
      const Eigen::Vector3d point_in_cam = R * points_[i] + model.translation;
      (*squared)[i] = point_in_cam.z() > 1e-9
                          ? (camera_.ImgFromCam(point_in_cam) - pixels_[i]).squaredNorm()
                          : std::numeric_limits<double>::infinity();
    }
  }

 private:
  const Camera& camera_;
  const std::vector<Eigen::Vector2d>& pixels_;
  const std::vector<Eigen::Vector3d>& points_;
  std::vector<Eigen::Vector3d> bearings_;
  double min_rotation_deg_, min_center_distance_m_;
  const AbsolutePoseOptions& options_;
};

}  // namespace

AbsolutePoseReport EstimateAbsolutePose(const Camera& camera,
                                        const std::vector<Eigen::Vector2d>& pixels,
                                        const std::vector<Eigen::Vector3d>& points_in_world,
                                        const AbsolutePoseOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("absolute pose options: " + why);
  if (pixels.size() != points_in_world.size()) {
    throw InputError("absolute pose: " + std::to_string(pixels.size()) + " pixels but " +
                     std::to_string(points_in_world.size()) + " points");
  }
  AbsolutePoseReport report;
  if (pixels.size() < 4) {
    report.reason = "too few 2D-3D correspondences (" + std::to_string(pixels.size()) + " < 4)";
    return report;
  }
  AbsolutePoseEstimator estimator(camera, pixels, points_in_world, options);
  LoRansac<AbsolutePoseEstimator> ransac(estimator, options.ransac);
  const RansacReport<Rigid3d> r = ransac.Estimate();
  report.num_trials = r.num_trials;
  report.num_local_optimizations = r.num_local_optimizations;
  if (!r.success) {
    report.reason = "RANSAC found no pose";
    return report;
  }
  report.success = true;
  report.cam_from_world = r.model;
  report.inlier_mask = r.inlier_mask;
  report.num_inliers = r.num_inliers;
  report.alternatives = r.alternatives;
  const double t2 = options.ransac.max_error * options.ransac.max_error;
  std::vector<double> squared;
  for (const Rigid3d& alternative : r.alternatives) {
    estimator.SquaredResiduals(alternative, &squared);
    report.alternative_inliers.push_back(
        static_cast<int>(std::count_if(squared.begin(), squared.end(), [&](double e) { return e <= t2; })));
  }
  return report;
}

}  // namespace dnd
