#include "mapping/metric_alignment.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <fmt/format.h>

#include "core/error.h"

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

// RANSAC over minimal samples of `sample_size` distinct indices of [0, n), with
// adaptive stopping and a local optimisation (refit on the inliers until the set
// stops growing), shared by the point and the pose estimators:
//   fit_sample(const int* sample, Sim3d*) -> bool   a hypothesis from one sample
//   fit_inliers(inliers, current, Sim3d*) -> bool   the refit on an inlier set
//   is_inlier(const Sim3d&, int i) -> bool
// Fills `result` (success with the model, inliers and errors, or only the
// iterations); returns the best hypothesis' inlier count (-1 when none was fit),
// for the caller's failure reason.
template <typename FitSample, typename FitInliers, typename IsInlier>
int RunSim3Ransac(int n, int sample_size, const Sim3RansacOptions& options, const std::vector<Eigen::Vector3d>& src,
                  const std::vector<Eigen::Vector3d>& dst, FitSample fit_sample, FitInliers fit_inliers,
                  IsInlier is_inlier, Sim3RansacResult* result) {
  auto score = [&](const Sim3d& s, std::vector<char>* inl) {
    int count = 0;
    inl->assign(n, 0);
    for (int i = 0; i < n; ++i)
      if (is_inlier(s, i)) {
        (*inl)[i] = 1;
        ++count;
      }
    return count;
  };
  std::mt19937_64 rng(options.seed);
  std::uniform_int_distribution<int> pick(0, n - 1);
  int best = -1;
  Sim3d best_sim3;
  std::vector<char> best_inliers, inl;
  int needed = options.max_iterations;
  int it = 0;
  int sample[3];
  for (; it < std::min(needed, options.max_iterations); ++it) {
    for (int k = 0; k < sample_size; ++k) sample[k] = pick(rng);
    bool distinct = true;
    for (int a = 0; a < sample_size; ++a)
      for (int b = a + 1; b < sample_size; ++b) distinct = distinct && sample[a] != sample[b];
    if (!distinct) continue;
    Sim3d s;
    if (!fit_sample(sample, &s)) continue;
    const int c = score(s, &inl);
    if (c > best) {
      best = c;
      best_sim3 = s;
      best_inliers = inl;
      // Adaptive stopping (only once a model explains a full sample, else log(1) = 0).
      const double w = static_cast<double>(c) / n;
      double w_sample = 1.0;
      for (int k = 0; k < sample_size; ++k) w_sample *= w;
      const double p_fail = 1.0 - w_sample;
      if (c >= sample_size)
        needed = p_fail <= 1e-12 ? it + 1
                                 : static_cast<int>(std::min<double>(
                                       options.max_iterations,
                                       std::ceil(std::log(1 - options.confidence) / std::log(p_fail))));
    }
  }
  result->iterations = it;
  if (best < options.min_inliers) return best;
  // The refit never lowers `best`, so the result stays above min_inliers.
  for (int round = 0; round < 5; ++round) {
    Sim3d refined;
    if (!fit_inliers(best_inliers, best_sim3, &refined)) break;
    const int c = score(refined, &inl);
    if (c < best) break;
    const bool same = inl == best_inliers;
    best = c;
    best_sim3 = refined;
    best_inliers = inl;
    if (same) break;
  }
  double sum2 = 0, max_e = 0;
  for (int i = 0; i < n; ++i)
    if (best_inliers[i]) {
      const double e = (best_sim3 * src[i] - dst[i]).norm();
      sum2 += e * e;
      max_e = std::max(max_e, e);
    }
  result->success = true;
  result->sim3 = best_sim3;
  result->inliers = best_inliers;
  result->num_inliers = best;
  result->rms_error_m = std::sqrt(sum2 / best);
  result->max_error_m = max_e;
  return best;
}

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
  const double thr2 = options.max_error_m * options.max_error_m;
  auto fit_sample = [&](const int* i, Sim3d* s) {
    return EstimateSim3Umeyama({src[i[0]], src[i[1]], src[i[2]]}, {dst[i[0]], dst[i[1]], dst[i[2]]}, s);
  };
  auto fit_inliers = [&](const std::vector<char>& inliers, const Sim3d&, Sim3d* s) {
    std::vector<Eigen::Vector3d> a, b;
    for (int i = 0; i < n; ++i)
      if (inliers[i]) {
        a.push_back(src[i]);
        b.push_back(dst[i]);
      }
    return EstimateSim3Umeyama(a, b, s);
  };
  auto is_inlier = [&](const Sim3d& s, int i) { return (s * src[i] - dst[i]).squaredNorm() <= thr2; };
  const int best = RunSim3Ransac(n, 3, options, src, dst, fit_sample, fit_inliers, is_inlier, &result);
  if (!result.success)
    result.reason = fmt::format("only {} of {} correspondences agree within {} m", std::max(best, 0), n,
                                options.max_error_m);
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
  const double thr2 = options.max_error_m * options.max_error_m;
  const double max_rot = max_rotation_deg * M_PI / 180.0;
  auto fit_sample = [&](const int* i, Sim3d* s) {
    return SolveScaleTranslation(src, dst, {i[0], i[1]}, rot[i[0]], s);
  };
  auto fit_inliers = [&](const std::vector<char>& inliers, const Sim3d& current, Sim3d* s) {
    std::vector<int> use;
    Eigen::Matrix4d acc = Eigen::Matrix4d::Zero();
    for (int i = 0; i < n; ++i)
      if (inliers[i]) {
        use.push_back(i);
        Eigen::Vector4d q = rot[i].coeffs();
        if (q.dot(current.rotation.coeffs()) < 0) q = -q;
        acc += q * q.transpose();
      }
    // Chordal L2 mean of quaternions: the dominant eigenvector of sum q q^T.
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix4d> eig(acc);
    const Eigen::Vector4d q = eig.eigenvectors().col(3);
    return SolveScaleTranslation(src, dst, use, Eigen::Quaterniond(q(3), q(0), q(1), q(2)).normalized(), s);
  };
  auto is_inlier = [&](const Sim3d& s, int i) {
    return (s * src[i] - dst[i]).squaredNorm() <= thr2 && s.rotation.angularDistance(rot[i]) <= max_rot;
  };
  const int best = RunSim3Ransac(n, 2, options, src, dst, fit_sample, fit_inliers, is_inlier, &result);
  if (!result.success)
    result.reason = fmt::format("only {} of {} cameras agree within {} m and {} deg", std::max(best, 0), n,
                                options.max_error_m, max_rotation_deg);
  return result;
}

}  // namespace dnd
