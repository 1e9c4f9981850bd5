// Ceres refinement of an absolute pose (declared in localize/absolute_pose.h).
#include <cmath>
#include <memory>

#include <ceres/ceres.h>

#include "core/error.h"
#include "localize/absolute_pose.h"
#include "localize/internal/pose_math.h"

namespace dnd {

std::string RobustLossToString(RobustLoss loss) {
  switch (loss) {
    case RobustLoss::kTrivial: return "trivial";
    case RobustLoss::kHuber: return "huber";
    case RobustLoss::kCauchy: return "cauchy";
  }
  return "unknown";
}

RobustLoss RobustLossFromString(const std::string& name) {
  if (name == "trivial") return RobustLoss::kTrivial;
  if (name == "huber") return RobustLoss::kHuber;
  if (name == "cauchy") return RobustLoss::kCauchy;
  throw InputError("unknown robust loss '" + name + "' (expected trivial, huber or cauchy)");
}

bool PoseRefinementOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = m; return false; };
  if (!(loss_scale_px > 0)) return fail("refinement loss_scale_px must be > 0");
  if (max_iterations < 1) return fail("refinement max_iterations must be >= 1");
  if (!(gradient_tolerance > 0) || !(function_tolerance > 0))
    return fail("refinement tolerances must be > 0");
  return true;
}

namespace {

// The rotation about which the 6-vector [w; t] is defined: R = exp([w]x) * base.
struct PoseBase {
  Eigen::Matrix3d rotation = Eigen::Matrix3d::Identity();
};

// Pixel residual of one 2D-3D correspondence through the camera model, with the
// analytic Jacobian (the camera's projection Jacobian chained with SO(3)'s left
// Jacobian), so every COLMAP model, distorted or not, is handled the same way.
class ReprojectionCost : public ceres::SizedCostFunction<2, 6> {
 public:
  ReprojectionCost(const Camera* camera, const PoseBase* base, const Eigen::Vector2d& pixel,
                   const Eigen::Vector3d& point_in_world)
      : camera_(camera), base_(base), pixel_(pixel), point_(point_in_world) {}

  bool Evaluate(double const* const* parameters, double* residuals,
                double** jacobians) const override {
    const Eigen::Map<const Eigen::Vector3d> w(parameters[0]);
    const Eigen::Map<const Eigen::Vector3d> t(parameters[0] + 3);
    const Eigen::Vector3d rotated = internal::ExpSO3(w) * (base_->rotation * point_);
    const Eigen::Vector3d point_in_cam = rotated + t;
    if (!(point_in_cam.z() > 1e-9)) return false;  // behind the camera: reject the step
    Eigen::Matrix<double, 2, 3> J_proj;
    const Eigen::Vector2d r = camera_->ImgFromCam(point_in_cam, &J_proj) - pixel_;
    residuals[0] = r.x();
    residuals[1] = r.y();
    if (jacobians && jacobians[0]) {
      Eigen::Map<Eigen::Matrix<double, 2, 6, Eigen::RowMajor>> J(jacobians[0]);
      J.leftCols<3>() = -J_proj * internal::Skew(rotated) * internal::LeftJacobianSO3(w);
      J.rightCols<3>() = J_proj;
    }
    return true;
  }

 private:
  const Camera* camera_;
  const PoseBase* base_;
  Eigen::Vector2d pixel_;
  Eigen::Vector3d point_;
};

double MeanError(const Camera& camera, const Rigid3d& pose, const std::vector<Eigen::Vector2d>& pixels,
                 const std::vector<Eigen::Vector3d>& points) {
  double sum = 0.0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    sum += std::sqrt(SquaredReprojectionError(camera, pose, pixels[i], points[i]));
  }
  return pixels.empty() ? 0.0 : sum / pixels.size();
}

ceres::LossFunction* MakeLoss(RobustLoss loss, double scale) {
  switch (loss) {
    case RobustLoss::kTrivial: return nullptr;
    case RobustLoss::kHuber: return new ceres::HuberLoss(scale);
    case RobustLoss::kCauchy: return new ceres::CauchyLoss(scale);
  }
  return nullptr;
}

}  // namespace

PoseRefinementReport RefineAbsolutePose(const Camera& camera,
                                        const std::vector<Eigen::Vector2d>& pixels,
                                        const std::vector<Eigen::Vector3d>& points_in_world,
                                        const Rigid3d& initial,
                                        const PoseRefinementOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("pose refinement options: " + why);
  if (pixels.size() != points_in_world.size()) {
    throw InputError("pose refinement: " + std::to_string(pixels.size()) + " pixels but " +
                     std::to_string(points_in_world.size()) + " points");
  }
  PoseRefinementReport report;
  report.cam_from_world = initial;
  report.initial_mean_error_px = MeanError(camera, initial, pixels, points_in_world);
  report.final_mean_error_px = report.initial_mean_error_px;
  if (pixels.size() < 3) {
    report.reason = "too few correspondences to refine (" + std::to_string(pixels.size()) + ")";
    return report;
  }

  PoseBase base;
  base.rotation = initial.RotationMatrix();
  double params[6] = {0, 0, 0, initial.translation.x(), initial.translation.y(),
                      initial.translation.z()};
  ceres::Problem::Options problem_options;
  problem_options.loss_function_ownership = ceres::TAKE_OWNERSHIP;
  problem_options.cost_function_ownership = ceres::TAKE_OWNERSHIP;
  ceres::Problem problem(problem_options);
  int added = 0;
  for (size_t i = 0; i < pixels.size(); ++i) {
    // Points behind the initial camera cannot be evaluated; leave them out.
    if (!((initial * points_in_world[i]).z() > 1e-9)) continue;
    problem.AddResidualBlock(new ReprojectionCost(&camera, &base, pixels[i], points_in_world[i]),
                             MakeLoss(options.loss, options.loss_scale_px), params);
    ++added;
  }
  if (added < 3) {
    report.reason = "too few correspondences in front of the camera to refine";
    return report;
  }

  ceres::Solver::Options solver_options;
  solver_options.linear_solver_type = ceres::DENSE_QR;
  solver_options.max_num_iterations = options.max_iterations;
  solver_options.gradient_tolerance = options.gradient_tolerance;
  solver_options.function_tolerance = options.function_tolerance;
  solver_options.num_threads = 1;  // queries run in parallel already
  solver_options.logging_type = ceres::SILENT;
  solver_options.minimizer_progress_to_stdout = false;
  ceres::Solver::Summary summary;
  ceres::Solve(solver_options, &problem, &summary);
  report.iterations = static_cast<int>(summary.iterations.size());
  if (!summary.IsSolutionUsable()) {
    report.reason = "refinement failed: " + summary.message;
    return report;
  }

  const Eigen::Map<const Eigen::Vector3d> w(params);
  const Eigen::Matrix3d R = internal::ExpSO3(w) * base.rotation;
  report.cam_from_world = Rigid3d(Eigen::Quaterniond(R), Eigen::Vector3d(params[3], params[4], params[5]));
  report.final_mean_error_px = MeanError(camera, report.cam_from_world, pixels, points_in_world);
  report.success = true;

  if (options.compute_covariance) {
    // Re-centre on the solution so the covariance is that of a perturbation about
    // the final pose (w = 0), then scale by the residual variance.
    base.rotation = R;
    params[0] = params[1] = params[2] = 0.0;
    ceres::Covariance::Options cov_options;
    cov_options.algorithm_type = ceres::DENSE_SVD;
    cov_options.null_space_rank = 0;
    cov_options.num_threads = 1;
    ceres::Covariance covariance(cov_options);
    std::vector<std::pair<const double*, const double*>> blocks = {{params, params}};
    if (covariance.Compute(blocks, &problem)) {
      Eigen::Matrix<double, 6, 6, Eigen::RowMajor> cov;
      if (covariance.GetCovarianceBlock(params, params, cov.data())) {
        double sum2 = 0.0;
        for (size_t i = 0; i < pixels.size(); ++i) {
          const double e2 = SquaredReprojectionError(camera, report.cam_from_world, pixels[i],
                                                     points_in_world[i]);
          if (std::isfinite(e2)) sum2 += e2;
        }
        const double dof = std::max(1, 2 * added - 6);
        report.covariance = cov * (sum2 / dof);
        report.covariance_valid = report.covariance.allFinite();
        if (!report.covariance_valid) report.covariance.setZero();
      }
    }
  }
  return report;
}

}  // namespace dnd
