#include "mapping/metric_alignment.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <fmt/format.h>

#include "core/error.h"
#include "core/ransac.h"

namespace dnd {

Sim3d Sim3d::Inverse() const {
  Sim3d inv;
  inv.scale = 1.0 / scale;
  inv.rotation = rotation.conjugate();
  inv.translation = -(inv.scale * (inv.rotation * translation));
  return inv;
}

Rigid3d Sim3d::TransformPose(const Rigid3d& cam_from_src) const {
  // x_src = R^T (x_dst - t) / s, and the metric camera frame is s * (R_c x_src + t_c).
  const Eigen::Quaterniond r = cam_from_src.rotation * rotation.conjugate();
  const Eigen::Vector3d t = scale * cam_from_src.translation - (r * translation);
  return Rigid3d(r, t);
}

bool EstimateSim3Umeyama(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                         Sim3d* sim3) {
  const size_t n = src.size();
  if (n < 3 || dst.size() != n) return false;
  Eigen::Matrix<double, 3, Eigen::Dynamic> a(3, n), b(3, n);
  for (size_t i = 0; i < n; ++i) {
    a.col(i) = src[i];
    b.col(i) = dst[i];
  }
  const Eigen::Vector3d mean_a = a.rowwise().mean(), mean_b = b.rowwise().mean();
  a.colwise() -= mean_a;
  b.colwise() -= mean_b;
  const double var_a = a.squaredNorm() / static_cast<double>(n);
  if (var_a < 1e-18) return false;
  const Eigen::Matrix3d cov = b * a.transpose() / static_cast<double>(n);
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d sv = svd.singularValues();
  // Collinear points leave the rotation about their line undetermined.
  if (sv(1) < 1e-9 * std::max(1.0, sv(0))) return false;
  Eigen::Matrix3d s = Eigen::Matrix3d::Identity();
  if (svd.matrixU().determinant() * svd.matrixV().determinant() < 0) s(2, 2) = -1;
  const Eigen::Matrix3d r = svd.matrixU() * s * svd.matrixV().transpose();
  const double scale = (sv.asDiagonal() * s).trace() / var_a;
  if (!(scale > 0) || !std::isfinite(scale)) return false;
  sim3->scale = scale;
  sim3->rotation = Eigen::Quaterniond(r).normalized();
  sim3->translation = mean_b - scale * (r * mean_a);
  return true;
}

bool Sim3RansacOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(max_error_m > 0)) return fail("max_error_m must be > 0");
  if (max_iterations < 1) return fail("max_iterations must be >= 1");
  if (!(confidence > 0 && confidence < 1)) return fail("confidence must be in (0, 1)");
  if (min_inliers < 3) return fail("min_inliers must be >= 3");
  return true;
}

namespace {

// The similarity estimators of core/ransac.h's concept. Plain RANSAC (the most
// inliers win, no local optimisation inside the search): the refinement is
// RefineOnInliers, after it.
// Umeyama on 3 point pairs.
class Sim3PointEstimator {
 public:
  using Model = Sim3d;
  static constexpr int kMinSampleSize = 3;
  Sim3PointEstimator(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst)
      : src_(src), dst_(dst) {}
  int NumData() const { return static_cast<int>(src_.size()); }
  void EstimateMinimal(const int* i, std::vector<Sim3d>* models) const {
    Sim3d s;
    if (EstimateSim3Umeyama({src_[i[0]], src_[i[1]], src_[i[2]]}, {dst_[i[0]], dst_[i[1]], dst_[i[2]]}, &s))
      models->push_back(s);
  }
  bool EstimateNonMinimal(const std::vector<int>& indices, Sim3d* model) const {
    std::vector<Eigen::Vector3d> a, b;
    for (int i : indices) {
      a.push_back(src_[i]);
      b.push_back(dst_[i]);
    }
    return EstimateSim3Umeyama(a, b, model);
  }
  void SquaredResiduals(const Sim3d& s, std::vector<double>* squared) const {
    squared->resize(src_.size());
    for (size_t i = 0; i < src_.size(); ++i) (*squared)[i] = (s * src_[i] - dst_[i]).squaredNorm();
  }
  bool Distinct(const Sim3d&, const Sim3d&) const { return true; }  // no alternatives are asked for

 private:
  const std::vector<Eigen::Vector3d>& src_;
  const std::vector<Eigen::Vector3d>& dst_;
};

// Scale and translation of dst = s R src + t for a fixed R, least squares.
bool SolveScaleTranslation(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                           const std::vector<int>& use, const Eigen::Quaterniond& r, Sim3d* out) {
  if (use.size() < 2) return false;
  Eigen::Vector3d ma = Eigen::Vector3d::Zero(), mb = Eigen::Vector3d::Zero();
  for (int i : use) {
    ma += r * src[i];
    mb += dst[i];
  }
  ma /= static_cast<double>(use.size());
  mb /= static_cast<double>(use.size());
  double num = 0, den = 0;
  for (int i : use) {
    const Eigen::Vector3d a = r * src[i] - ma, b = dst[i] - mb;
    num += a.dot(b);
    den += a.squaredNorm();
  }
  if (den < 1e-18 || !(num > 0)) return false;
  out->rotation = r;
  out->scale = num / den;
  out->translation = mb - out->scale * ma;
  return true;
}

// The rotation of one camera and the scale and translation of two centres; a camera
// whose rotation disagrees by more than `max_rotation_rad` is an outlier whatever its centre.
class Sim3PoseEstimator {
 public:
  using Model = Sim3d;
  static constexpr int kMinSampleSize = 2;
  Sim3PoseEstimator(const std::vector<Eigen::Vector3d>& src, const std::vector<Eigen::Vector3d>& dst,
                    const std::vector<Eigen::Quaterniond>& dst_from_src_rotation, double max_rotation_rad)
      : src_(src), dst_(dst), rotation_(dst_from_src_rotation), max_rotation_rad_(max_rotation_rad) {}
  int NumData() const { return static_cast<int>(src_.size()); }
  void EstimateMinimal(const int* i, std::vector<Sim3d>* models) const {
    Sim3d s;
    if (SolveScaleTranslation(src_, dst_, {i[0], i[1]}, rotation_[i[0]], &s)) models->push_back(s);
  }
  // The inliers' rotations averaged (chordal L2 mean: the dominant eigenvector of
  // sum q q^T, each q on the current model's side), then scale and translation.
  bool EstimateNonMinimal(const std::vector<int>& indices, Sim3d* model) const {
    Eigen::Matrix4d acc = Eigen::Matrix4d::Zero();
    for (int i : indices) {
      Eigen::Vector4d q = rotation_[i].coeffs();
      if (q.dot(model->rotation.coeffs()) < 0) q = -q;
      acc += q * q.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(acc);
    const Eigen::Vector4d q = eig.eigenvectors().col(3);
    return SolveScaleTranslation(src_, dst_, indices, Eigen::Quaterniond(q(3), q(0), q(1), q(2)).normalized(), model);
  }
  void SquaredResiduals(const Sim3d& s, std::vector<double>* squared) const {
    squared->resize(src_.size());
    for (size_t i = 0; i < src_.size(); ++i)
      (*squared)[i] = s.rotation.angularDistance(rotation_[i]) <= max_rotation_rad_
                          ? (s * src_[i] - dst_[i]).squaredNorm()
                          : std::numeric_limits<double>::infinity();
  }
  bool Distinct(const Sim3d&, const Sim3d&) const { return true; }  // no alternatives are asked for

 private:
  const std::vector<Eigen::Vector3d>& src_;
  const std::vector<Eigen::Vector3d>& dst_;
  const std::vector<Eigen::Quaterniond>& rotation_;
  double max_rotation_rad_;
};

// RANSAC over `estimator`, then the refit on the inliers until the set stops
// changing (at most 5 rounds; a refit that loses inliers is not taken). Fills
// `result` (success with the model, inliers and errors, or only the iterations);
// returns the best hypothesis' inlier count (0 when none explained a minimal
// sample), for the caller's failure reason.
template <typename Estimator>
int RunSim3Ransac(const Estimator& estimator, const Sim3RansacOptions& options, const std::vector<Eigen::Vector3d>& src,
                  const std::vector<Eigen::Vector3d>& dst, Sim3RansacResult* result) {
  RansacOptions ransac;
  ransac.max_error = options.max_error_m;
  ransac.confidence = options.confidence;
  ransac.min_iterations = 0;
  ransac.max_iterations = options.max_iterations;
  ransac.local_optimization_steps = 0;
  ransac.seed = options.seed;
  const RansacReport<Sim3d> found = LoRansac<Estimator, InlierCountSupport>(estimator, ransac).Estimate();
  result->iterations = found.num_trials;
  if (!found.success || found.num_inliers < options.min_inliers) return found.num_inliers;
  const double t2 = options.max_error_m * options.max_error_m;
  std::vector<double> squared;
  auto inliers_of = [&](const Sim3d& s, std::vector<char>* mask, std::vector<int>* indices) {
    estimator.SquaredResiduals(s, &squared);
    mask->assign(squared.size(), 0);
    indices->clear();
    for (size_t i = 0; i < squared.size(); ++i)
      if (squared[i] <= t2) {
        (*mask)[i] = 1;
        indices->push_back(static_cast<int>(i));
      }
  };
  Sim3d best_sim3 = found.model;
  std::vector<char> best_inliers, inl;
  std::vector<int> best_indices, indices;
  inliers_of(best_sim3, &best_inliers, &best_indices);
  // The refit never lowers the count, so the result stays above min_inliers.
  for (int round = 0; round < 5; ++round) {
    Sim3d refined = best_sim3;
    if (!estimator.EstimateNonMinimal(best_indices, &refined)) break;
    inliers_of(refined, &inl, &indices);
    if (indices.size() < best_indices.size()) break;
    const bool same = inl == best_inliers;
    best_sim3 = refined;
    best_inliers = inl;
    best_indices = indices;
    if (same) break;
  }
  double sum2 = 0, max_e = 0;
  for (int i : best_indices) {
    const double e = (best_sim3 * src[i] - dst[i]).norm();
    sum2 += e * e;
    max_e = std::max(max_e, e);
  }
  const int best = static_cast<int>(best_indices.size());
  result->success = true;
  result->sim3 = best_sim3;
  result->inliers = best_inliers;
  result->num_inliers = best;
  result->rms_error_m = std::sqrt(sum2 / best);
  result->max_error_m = max_e;
  return best;
}

}  // namespace

Sim3RansacResult EstimateSim3Ransac(const std::vector<Eigen::Vector3d>& src,
                                    const std::vector<Eigen::Vector3d>& dst,
                                    const Sim3RansacOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("Sim3RansacOptions: " + why);
  if (src.size() != dst.size())
    throw InputError(fmt::format("similarity alignment: {} source vs {} target points", src.size(), dst.size()));
  Sim3RansacResult result;
  const int n = static_cast<int>(src.size());
  if (n < options.min_inliers) {
    result.reason = fmt::format("{} correspondences, need at least {}", n, options.min_inliers);
    return result;
  }
  const int best = RunSim3Ransac(Sim3PointEstimator(src, dst), options, src, dst, &result);
  if (!result.success)
    result.reason = fmt::format("only {} of {} correspondences agree within {} m", best, n, options.max_error_m);
  return result;
}

Sim3RansacResult EstimateSim3FromPosesRansac(const std::vector<Rigid3d>& cam_from_src,
                                             const std::vector<Rigid3d>& cam_from_dst,
                                             const Sim3RansacOptions& options, double max_rotation_deg) {
  std::string why;
  if (!options.Check(&why)) throw InputError("Sim3RansacOptions: " + why);
  if (cam_from_src.size() != cam_from_dst.size())
    throw InputError(fmt::format("pose alignment: {} source vs {} target poses", cam_from_src.size(),
                                 cam_from_dst.size()));
  Sim3RansacResult result;
  const int n = static_cast<int>(cam_from_src.size());
  if (n < options.min_inliers) {
    result.reason = fmt::format("{} posed cameras, need at least {}", n, options.min_inliers);
    return result;
  }
  std::vector<Eigen::Vector3d> src(n), dst(n);
  std::vector<Eigen::Quaterniond> rot(n);  // dst_from_src per camera
  for (int i = 0; i < n; ++i) {
    src[i] = CameraCenterInWorld(cam_from_src[i]);
    dst[i] = CameraCenterInWorld(cam_from_dst[i]);
    rot[i] = (cam_from_dst[i].rotation.conjugate() * cam_from_src[i].rotation).normalized();
  }
  const Sim3PoseEstimator estimator(src, dst, rot, max_rotation_deg * M_PI / 180.0);
  const int best = RunSim3Ransac(estimator, options, src, dst, &result);
  if (!result.success)
    result.reason = fmt::format("only {} of {} cameras agree within {} m and {} deg", best, n, options.max_error_m,
                                max_rotation_deg);
  return result;
}

}  // namespace dnd
