#include "mapping/prior_bundle_adjustment.h"

#include <cmath>
#include <vector>

#include <ceres/ceres.h>
#include <ceres/rotation.h>
#include <fmt/format.h>

#include "core/error.h"

namespace dnd {
namespace {

// Pixel residual of one observation; parameters: the camera's rotation (Eigen
// quaternion x, y, z, w), its translation, the point. Intrinsics fixed.
struct ReprojectionResidual {
  ReprojectionResidual(const Eigen::Vector2d& pixel, const double* k) : u(pixel.x()), v(pixel.y()) {
    for (int i = 0; i < 4; ++i) intr[i] = k[i];
  }
  template <typename T>
  bool operator()(const T* q, const T* t, const T* x, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> rot(q);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> trans(t);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> point(x);
    const Eigen::Matrix<T, 3, 1> p = rot * point + trans;
    if (p.z() < T(1e-6)) {  // behind the camera: a large, bounded residual
      r[0] = T(1e3);
      r[1] = T(1e3);
      return true;
    }
    r[0] = T(intr[0]) * p.x() / p.z() + T(intr[2]) - T(u);
    r[1] = T(intr[1]) * p.y() / p.z() + T(intr[3]) - T(v);
    return true;
  }
  double u, v;
  double intr[4];  // fx, fy, cx, cy
};

// (centre - known) / sigma with centre = -R^T t.
struct PositionPriorResidual {
  PositionPriorResidual(const Eigen::Vector3d& c, double sigma) : known(c), inv_sigma(1.0 / sigma) {}
  template <typename T>
  bool operator()(const T* q, const T* t, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> rot(q);
    const Eigen::Map<const Eigen::Matrix<T, 3, 1>> trans(t);
    const Eigen::Matrix<T, 3, 1> c = -(rot.conjugate() * trans);
    for (int i = 0; i < 3; ++i) r[i] = (c[i] - T(known[i])) * T(inv_sigma);
    return true;
  }
  Eigen::Vector3d known;
  double inv_sigma;
};

// The rotation from the known orientation, as an angle-axis vector over sigma (radians).
struct OrientationPriorResidual {
  OrientationPriorResidual(const Eigen::Quaterniond& q, double sigma_rad)
      : known_inverse(q.conjugate()), inv_sigma(1.0 / sigma_rad) {}
  template <typename T>
  bool operator()(const T* q, T* r) const {
    const Eigen::Map<const Eigen::Quaternion<T>> rot(q);
    const Eigen::Quaternion<T> delta = rot * known_inverse.cast<T>();
    const T aa_q[4] = {delta.w(), delta.x(), delta.y(), delta.z()};
    T aa[3];
    ceres::QuaternionToAngleAxis(aa_q, aa);
    for (int i = 0; i < 3; ++i) r[i] = aa[i] * T(inv_sigma);
    return true;
  }
  Eigen::Quaterniond known_inverse;
  double inv_sigma;
};

struct Pose {
  double q[4];  // x, y, z, w (Eigen's storage order)
  double t[3];
};

double ReprojectionError(const Pose& pose, const double* k, const Eigen::Vector3d& x, const Eigen::Vector2d& pix) {
  const Eigen::Quaterniond rot(pose.q[3], pose.q[0], pose.q[1], pose.q[2]);
  const Eigen::Vector3d p = rot * x + Eigen::Vector3d(pose.t[0], pose.t[1], pose.t[2]);
  if (!(p.z() > 1e-6)) return 1e9;
  return std::hypot(k[0] * p.x() / p.z() + k[2] - pix.x(), k[1] * p.y() / p.z() + k[3] - pix.y());
}

}  // namespace

bool PriorBundleAdjustmentOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(position_sigma_m > 0)) return fail("position_sigma_m must be > 0");
  if (!(orientation_sigma_deg > 0)) return fail("orientation_sigma_deg must be > 0");
  if (!(loss_scale_px > 0)) return fail("loss_scale_px must be > 0");
  if (!(max_reprojection_error_px > 0)) return fail("max_reprojection_error_px must be > 0");
  if (rounds < 1) return fail("rounds must be >= 1");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (threads < 1) return fail("threads must be >= 1");
  return true;
}

std::string PriorBundleAdjustmentResult::Summary() const {
  return fmt::format(
      "{} rounds, {} iterations{}; reprojection rms {:.3f} -> {:.3f} px, centre vs known position rms {:.4f} -> "
      "{:.4f} m; {} observations kept, {} removed, {} points removed",
      rounds, iterations, converged ? "" : " (not converged)", initial_rms_reprojection_px,
      final_rms_reprojection_px, initial_rms_prior_m, final_rms_prior_m, observations, observations_removed,
      points_removed);
}

namespace {

// What the adjustment optimises, in Ceres' parameter blocks: per camera (fx, fy,
// cx, cy), held fixed; per image its pose; per point its position.
struct AdjustedState {
  std::map<uint32_t, std::array<double, 4>> intrinsics;
  std::map<uint32_t, Pose> poses;
  std::map<uint64_t, Eigen::Vector3d> points;
};

// Throws InputError for a camera that is not a pinhole.
AdjustedState StateOf(const ColmapModel& model) {
  AdjustedState state;
  for (const auto& [id, c] : model.cameras) {
    if (c.camera.model != CameraModel::kPinhole && c.camera.model != CameraModel::kSimplePinhole)
      throw InputError(fmt::format("prior bundle adjustment: camera {} is not a pinhole camera", id));
    state.intrinsics[id] = {c.camera.FocalX(), c.camera.FocalY(), c.camera.PrincipalX(), c.camera.PrincipalY()};
  }
  for (const auto& [id, im] : model.images) {
    Pose p;
    const Eigen::Quaterniond q = im.cam_from_world.rotation.normalized();
    p.q[0] = q.x();
    p.q[1] = q.y();
    p.q[2] = q.z();
    p.q[3] = q.w();
    for (int i = 0; i < 3; ++i) p.t[i] = im.cam_from_world.translation[i];
    state.poses[id] = p;
  }
  for (const auto& [id, p] : model.points3D) state.points[id] = p.point_in_world;
  return state;
}

// The RMS reprojection error (pixels, each capped at 1000) and the RMS distance of
// the known images' centres from their priors (metres, *prior_rms).
double RmsErrors(const ColmapModel& model, const AdjustedState& state,
                 const std::map<uint32_t, Eigen::Vector3d>& known_centres, double* prior_rms) {
  double sum = 0;
  int n = 0;
  for (const auto& [pid, p] : model.points3D)
    for (const ColmapTrackElement& t : p.track) {
      const ColmapImage& im = model.images.at(t.image_id);
      const double e = ReprojectionError(state.poses.at(t.image_id), state.intrinsics.at(im.camera_id).data(),
                                         state.points.at(pid), im.points2D.at(t.point2D_idx));
      sum += std::min(e * e, 1e6);
      ++n;
    }
  double psum = 0;
  int pn = 0;
  for (const auto& [id, c] : known_centres) {
    const auto it = state.poses.find(id);
    if (it == state.poses.end()) continue;
    const Pose& p = it->second;
    const Eigen::Quaterniond rot(p.q[3], p.q[0], p.q[1], p.q[2]);
    psum += (-(rot.conjugate() * Eigen::Vector3d(p.t[0], p.t[1], p.t[2])) - c).squaredNorm();
    ++pn;
  }
  *prior_rms = pn ? std::sqrt(psum / pn) : 0.0;
  return n ? std::sqrt(sum / n) : 0.0;
}

constexpr int kMinObservationsToAdjust = 6;

// One Ceres solve over every observation (Cauchy loss), every known centre and every
// known orientation.
ceres::Solver::Summary SolveRound(const ColmapModel& model, const std::map<uint32_t, Eigen::Vector3d>& known_centres,
                                  const std::map<uint32_t, Eigen::Quaterniond>& known_rotations,
                                  const PriorBundleAdjustmentOptions& options, AdjustedState* state) {
  ceres::Problem problem;
  ceres::Manifold* quaternion = new ceres::EigenQuaternionManifold;  // owned by the problem
  bool manifold_used = false;
  std::map<uint32_t, int> observations;
  for (const auto& [pid, p] : model.points3D)
    for (const ColmapTrackElement& t : p.track) {
      ++observations[t.image_id];
      const ColmapImage& im = model.images.at(t.image_id);
      Pose& pose = state->poses.at(t.image_id);
      auto* cost = new ceres::AutoDiffCostFunction<ReprojectionResidual, 2, 4, 3, 3>(
          new ReprojectionResidual(im.points2D.at(t.point2D_idx), state->intrinsics.at(im.camera_id).data()));
      problem.AddResidualBlock(cost, new ceres::CauchyLoss(options.loss_scale_px), pose.q, pose.t,
                               state->points.at(pid).data());
    }
  for (const auto& [id, c] : known_centres) {
    const auto it = state->poses.find(id);
    // A camera that observes nothing would have its orientation free (a singular system);
    // at known poses COLMAP keeps such images in the model.
    if (it == state->poses.end() || observations[id] == 0) continue;
    auto* cost = new ceres::AutoDiffCostFunction<PositionPriorResidual, 3, 4, 3>(
        new PositionPriorResidual(c, options.position_sigma_m));
    problem.AddResidualBlock(cost, nullptr, it->second.q, it->second.t);
  }
  for (const auto& [id, q] : known_rotations) {
    const auto it = state->poses.find(id);
    if (it == state->poses.end() || observations[id] == 0) continue;
    auto* cost = new ceres::AutoDiffCostFunction<OrientationPriorResidual, 3, 4>(
        new OrientationPriorResidual(q, options.orientation_sigma_deg * M_PI / 180.0));
    problem.AddResidualBlock(cost, nullptr, it->second.q);
  }
  for (auto& [id, pose] : state->poses)
    if (problem.HasParameterBlock(pose.q)) {
      problem.SetManifold(pose.q, quaternion);
      manifold_used = true;
      // Too few points to hold six degrees of freedom: such a camera stays where it is.
      if (observations[id] < kMinObservationsToAdjust) {
        problem.SetParameterBlockConstant(pose.q);
        problem.SetParameterBlockConstant(pose.t);
      }
    }
  if (!manifold_used) delete quaternion;
  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::DENSE_SCHUR;
  solver.max_num_iterations = options.max_iterations;
  solver.num_threads = options.threads;
  solver.logging_type = ceres::SILENT;
  // The bent model starts at tens of pixels, where the Cauchy loss is nearly flat:
  // Ceres' default tolerances stop it half-way.
  solver.function_tolerance = 1e-10;
  solver.gradient_tolerance = 1e-12;
  solver.parameter_tolerance = 1e-10;
  ceres::Solver::Summary summary;
  ceres::Solve(solver, &problem, &summary);
  return summary;
}

// Filters observations above options.max_reprojection_error_px, then points with
// fewer than two left.
void FilterObservations(const PriorBundleAdjustmentOptions& options, ColmapModel* model, AdjustedState* state,
                        PriorBundleAdjustmentResult* result) {
  for (auto it = model->points3D.begin(); it != model->points3D.end();) {
    ColmapPoint3D& p = it->second;
    std::vector<ColmapTrackElement> kept;
    for (const ColmapTrackElement& t : p.track) {
      ColmapImage& im = model->images.at(t.image_id);
      const double e = ReprojectionError(state->poses.at(t.image_id), state->intrinsics.at(im.camera_id).data(),
                                         state->points.at(it->first), im.points2D.at(t.point2D_idx));
      if (e <= options.max_reprojection_error_px) {
        kept.push_back(t);
      } else {
        im.point3D_ids.at(t.point2D_idx) = kColmapInvalidPoint3DId;
        ++result->observations_removed;
      }
    }
    if (kept.size() < 2) {
      for (const ColmapTrackElement& t : kept)
        model->images.at(t.image_id).point3D_ids.at(t.point2D_idx) = kColmapInvalidPoint3DId;
      result->observations_removed += static_cast<int>(kept.size());
      ++result->points_removed;
      state->points.erase(it->first);
      it = model->points3D.erase(it);
      continue;
    }
    p.track = std::move(kept);
    ++it;
  }
}

// Writes back poses, points and their mean reprojection errors.
void WriteBack(const AdjustedState& state, ColmapModel* model, PriorBundleAdjustmentResult* result) {
  for (auto& [id, im] : model->images) {
    const Pose& p = state.poses.at(id);
    im.cam_from_world = Rigid3d(Eigen::Quaterniond(p.q[3], p.q[0], p.q[1], p.q[2]).normalized(),
                                Eigen::Vector3d(p.t[0], p.t[1], p.t[2]));
  }
  for (auto& [pid, p] : model->points3D) {
    p.point_in_world = state.points.at(pid);
    double sum = 0;
    for (const ColmapTrackElement& t : p.track) {
      const ColmapImage& im = model->images.at(t.image_id);
      sum += ReprojectionError(state.poses.at(t.image_id), state.intrinsics.at(im.camera_id).data(), p.point_in_world,
                               im.points2D.at(t.point2D_idx));
    }
    p.error = p.track.empty() ? 0.0 : sum / static_cast<double>(p.track.size());
    result->observations += static_cast<int>(p.track.size());
  }
}

}  // namespace

namespace {

PriorBundleAdjustmentResult Adjust(ColmapModel* model, const std::map<uint32_t, Eigen::Vector3d>& known_centres,
                                   const std::map<uint32_t, Eigen::Quaterniond>& known_rotations,
                                   const PriorBundleAdjustmentOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("prior bundle adjustment: " + why);
  AdjustedState state = StateOf(*model);
  PriorBundleAdjustmentResult result;
  result.initial_rms_reprojection_px = RmsErrors(*model, state, known_centres, &result.initial_rms_prior_m);
  for (int round = 0; round < options.rounds; ++round) {
    const ceres::Solver::Summary summary = SolveRound(*model, known_centres, known_rotations, options, &state);
    result.iterations += static_cast<int>(summary.iterations.size());
    result.converged = summary.termination_type == ceres::CONVERGENCE;
    ++result.rounds;
    FilterObservations(options, model, &state, &result);
  }
  WriteBack(state, model, &result);
  result.final_rms_reprojection_px = RmsErrors(*model, state, known_centres, &result.final_rms_prior_m);
  return result;
}

}  // namespace

PriorBundleAdjustmentResult AdjustWithPositionPriors(ColmapModel* model,
                                                     const std::map<uint32_t, Eigen::Vector3d>& known_centres,
                                                     const PriorBundleAdjustmentOptions& options) {
  return Adjust(model, known_centres, {}, options);
}

PriorBundleAdjustmentResult AdjustWithPosePriors(ColmapModel* model, const std::map<uint32_t, Rigid3d>& known_poses,
                                                 const PriorBundleAdjustmentOptions& options) {
  std::map<uint32_t, Eigen::Vector3d> centres;
  std::map<uint32_t, Eigen::Quaterniond> rotations;
  for (const auto& [id, pose] : known_poses) {
    centres[id] = CameraCenterInWorld(pose);
    rotations[id] = pose.rotation;
  }
  return Adjust(model, centres, rotations, options);
}

}  // namespace dnd
