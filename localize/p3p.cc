#include "localize/p3p.h"

#include <cmath>

#include <Eigen/Dense>

namespace dnd {
namespace {

// One real root of c3 x^3 + c2 x^2 + c1 x + c0 (closed form, then Newton polish).
// Any real root works for Lambda Twist; the paper takes the largest for stability
// when there are three, which the trigonometric branch below returns.
bool RealCubicRoot(double c3, double c2, double c1, double c0, double* root) {
  if (std::abs(c3) < 1e-300) return false;
  const double b = c2 / c3, c = c1 / c3, d = c0 / c3;
  // Depressed cubic t^3 + p t + q with x = t - b/3.
  const double p = c - b * b / 3.0;
  const double q = 2.0 * b * b * b / 27.0 - b * c / 3.0 + d;
  const double disc = q * q / 4.0 + p * p * p / 27.0;
  double x;
  if (disc > 0) {
    const double s = std::sqrt(disc);
    x = std::cbrt(-q / 2.0 + s) + std::cbrt(-q / 2.0 - s) - b / 3.0;
  } else {
    // Three real roots (p < 0 here unless all vanish).
    if (p >= 0) {
      x = -b / 3.0;
    } else {
      const double r = std::sqrt(-p / 3.0);
      const double arg = std::clamp(3.0 * q / (2.0 * p) * std::sqrt(-3.0 / p), -1.0, 1.0);
      x = 2.0 * r * std::cos(std::acos(arg) / 3.0) - b / 3.0;
    }
  }
  for (int i = 0; i < 3; ++i) {
    const double f = ((x + b) * x + c) * x + d;
    const double df = (3.0 * x + 2.0 * b) * x + c;
    if (std::abs(df) < 1e-300) break;
    x -= f / df;
  }
  *root = x;
  return std::isfinite(x);
}

// Real roots of a t^2 + b t + c; returns how many (0..2). Uses the numerically
// stable form that avoids cancellation.
int RealQuadraticRoots(double a, double b, double c, double roots[2]) {
  if (std::abs(a) < 1e-14 * (std::abs(b) + std::abs(c))) {
    if (std::abs(b) < 1e-300) return 0;
    roots[0] = -c / b;
    return 1;
  }
  double disc = b * b - 4.0 * a * c;
  // Allow a slightly negative discriminant (a double root perturbed by rounding).
  const double tol = 1e-12 * (b * b + std::abs(4.0 * a * c));
  if (disc < -tol) return 0;
  disc = std::max(0.0, disc);
  const double s = std::sqrt(disc);
  const double q = -0.5 * (b + (b >= 0 ? s : -s));
  if (std::abs(q) < 1e-300) {
    roots[0] = 0.0;
    return 1;
  }
  roots[0] = q / a;
  roots[1] = c / q;
  return disc == 0.0 ? 1 : 2;
}

// Newton iterations on the three law-of-cosines equations
// l_i^2 - 2 b_ij l_i l_j + l_j^2 = a_ij, polishing the depths (the paper's §3.6).
void RefineLambdas(const double a[3], const double b[3], Eigen::Vector3d* lambda) {
  // Pairs (0,1), (0,2), (1,2) with a/b indexed the same way.
  static const int kI[3] = {0, 0, 1};
  static const int kJ[3] = {1, 2, 2};
  Eigen::Vector3d& l = *lambda;
  for (int iter = 0; iter < 5; ++iter) {
    Eigen::Vector3d r;
    Eigen::Matrix3d jac = Eigen::Matrix3d::Zero();
    for (int e = 0; e < 3; ++e) {
      const int i = kI[e], j = kJ[e];
      r[e] = l[i] * l[i] - 2.0 * b[e] * l[i] * l[j] + l[j] * l[j] - a[e];
      jac(e, i) = 2.0 * l[i] - 2.0 * b[e] * l[j];
      jac(e, j) = 2.0 * l[j] - 2.0 * b[e] * l[i];
    }
    if (r.cwiseAbs().sum() < 1e-14 * (a[0] + a[1] + a[2])) return;
    const Eigen::Vector3d step = jac.partialPivLu().solve(r);
    if (!step.allFinite()) return;
    l -= step;
  }
}

}  // namespace

int SolveP3P(const std::array<Eigen::Vector3d, 3>& bearings,
             const std::array<Eigen::Vector3d, 3>& points_in_world,
             std::vector<Rigid3d>* cam_from_world) {
  cam_from_world->clear();
  const Eigen::Vector3d x[3] = {bearings[0].normalized(), bearings[1].normalized(),
                                bearings[2].normalized()};
  const Eigen::Vector3d& X0 = points_in_world[0];
  const Eigen::Vector3d d01 = X0 - points_in_world[1];
  const Eigen::Vector3d d02 = X0 - points_in_world[2];
  const Eigen::Vector3d d12 = points_in_world[1] - points_in_world[2];
  // Squared distances and ray cosines for the pairs (01, 02, 12).
  const double a[3] = {d01.squaredNorm(), d02.squaredNorm(), d12.squaredNorm()};
  const double b[3] = {x[0].dot(x[1]), x[0].dot(x[2]), x[1].dot(x[2])};
  const double a01 = a[0], a02 = a[1], a12 = a[2];
  const double b01 = b[0], b02 = b[1], b12 = b[2];

  Eigen::Matrix3d world_basis;
  world_basis << d01, d02, d01.cross(d02);
  if (std::abs(world_basis.determinant()) < 1e-12 * a01 * a02 * std::sqrt(a01 * a02) + 1e-300) {
    return 0;  // collinear points: the rotation about their line is undetermined
  }
  const Eigen::Matrix3d world_basis_inv = world_basis.inverse();

  // The two quadric differences of the paper (eq. 7): D1 = a12*Q01 - a01*Q12 and
  // D2 = a12*Q02 - a02*Q12 in lambda space, where Q_ij encodes equation ij.
  Eigen::Matrix3d D1, D2;
  D1 << a12, -a12 * b01, 0.0,
        -a12 * b01, a12 - a01, a01 * b12,
        0.0, a01 * b12, -a01;
  D2 << a12, 0.0, -a12 * b02,
        0.0, -a02, a02 * b12,
        -a12 * b02, a02 * b12, a12 - a02;

  // det(D1 + g D2) as a cubic in g, through cofactors.
  auto cofactor = [](const Eigen::Matrix3d& m) {
    Eigen::Matrix3d c;
    c << m.col(1).cross(m.col(2)), m.col(2).cross(m.col(0)), m.col(0).cross(m.col(1));
    return c;
  };
  const Eigen::Matrix3d C1 = cofactor(D1), C2 = cofactor(D2);
  const double c3 = D2.col(0).dot(C2.col(0));
  const double c2 = (D1.array() * C2.array()).sum();
  const double c1 = (D2.array() * C1.array()).sum();
  const double c0 = D1.col(0).dot(C1.col(0));
  double gamma;
  if (!RealCubicRoot(c3, c2, c1, c0, &gamma)) return 0;

  // D0 is a degenerate (rank-2, indefinite) conic: it splits into two planes
  // through the origin, lambda . (e1*sqrt(|s1|) +- e2*sqrt(|s2|)) = 0.
  const Eigen::Matrix3d D0 = D1 + gamma * D2;
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(D0);
  const Eigen::Vector3d ev = eig.eigenvalues();
  // The eigenvalue closest to zero is the null direction; of the other two, sig1
  // is the larger in magnitude.
  int k0 = 0;
  for (int i = 1; i < 3; ++i) if (std::abs(ev[i]) < std::abs(ev[k0])) k0 = i;
  int k1 = (k0 + 1) % 3, k2 = (k0 + 2) % 3;
  if (std::abs(ev[k1]) < std::abs(ev[k2])) std::swap(k1, k2);
  const double sig1 = ev[k1], sig2 = ev[k2];
  if (sig1 == 0.0 || sig1 * sig2 > 0) return 0;
  const Eigen::Vector3d e1 = eig.eigenvectors().col(k1);
  const Eigen::Vector3d e2 = eig.eigenvectors().col(k2);
  const double s = std::sqrt(-sig2 / sig1);

  for (double sign : {1.0, -1.0}) {
    const Eigen::Vector3d u = e1 - sign * s * e2;  // u . lambda = 0
    double taus[2];
    int num_tau;
    // Solve for the depth with the largest coefficient in u, for conditioning.
    const bool solve_lambda1 = std::abs(u[0]) >= std::abs(u[1]);
    double w0, w1;
    if (solve_lambda1) {
      // lambda0 = w0*lambda1 + w1*lambda2, tau = lambda2/lambda1; from
      // a02*E01 = a01*E02 after dividing by lambda1^2.
      if (std::abs(u[0]) < 1e-300) continue;
      w0 = -u[1] / u[0];
      w1 = -u[2] / u[0];
      const double qa = (a02 - a01) * w1 * w1 + 2.0 * a01 * b02 * w1 - a01;
      const double qb = 2.0 * (a02 - a01) * w0 * w1 - 2.0 * a02 * b01 * w1 + 2.0 * a01 * b02 * w0;
      const double qc = (a02 - a01) * w0 * w0 - 2.0 * a02 * b01 * w0 + a02;
      num_tau = RealQuadraticRoots(qa, qb, qc, taus);
    } else {
      // lambda1 = w0*lambda0 + w1*lambda2, tau = lambda2/lambda0; from
      // a12*E02 = a02*E12 after dividing by lambda0^2.
      w0 = -u[0] / u[1];
      w1 = -u[2] / u[1];
      const double qa = a12 - a02 * w1 * w1 + 2.0 * a02 * b12 * w1 - a02;
      const double qb = -2.0 * a12 * b02 - 2.0 * a02 * w0 * w1 + 2.0 * a02 * b12 * w0;
      const double qc = a12 - a02 * w0 * w0;
      num_tau = RealQuadraticRoots(qa, qb, qc, taus);
    }
    for (int it = 0; it < num_tau; ++it) {
      const double tau = taus[it];
      if (!(tau > 0)) continue;
      Eigen::Vector3d lambda;
      if (solve_lambda1) {
        const double den = tau * tau - 2.0 * b12 * tau + 1.0;
        if (den <= 0) continue;
        lambda[1] = std::sqrt(a12 / den);
        lambda[2] = tau * lambda[1];
        lambda[0] = w0 * lambda[1] + w1 * lambda[2];
      } else {
        const double den = tau * tau - 2.0 * b02 * tau + 1.0;
        if (den <= 0) continue;
        lambda[0] = std::sqrt(a02 / den);
        lambda[2] = tau * lambda[0];
        lambda[1] = w0 * lambda[0] + w1 * lambda[2];
      }
      if (!(lambda.minCoeff() > 0)) continue;
      RefineLambdas(a, b, &lambda);
      if (!(lambda.minCoeff() > 0) || !lambda.allFinite()) continue;
      // The same difference vectors seen in the camera give the rotation.
      const Eigen::Vector3d v01 = lambda[0] * x[0] - lambda[1] * x[1];
      const Eigen::Vector3d v02 = lambda[0] * x[0] - lambda[2] * x[2];
      Eigen::Matrix3d cam_basis;
      cam_basis << v01, v02, v01.cross(v02);
      Eigen::Matrix3d R = cam_basis * world_basis_inv;
      // Project to the nearest rotation (exact data gives one already).
      Eigen::JacobiSVD<Eigen::Matrix3d> svd(R, Eigen::ComputeFullU | Eigen::ComputeFullV);
      R = svd.matrixU() * svd.matrixV().transpose();
      if (R.determinant() < 0) continue;
      const Eigen::Vector3d t = lambda[0] * x[0] - R * X0;
      if (!R.allFinite() || !t.allFinite()) continue;
      cam_from_world->push_back(Rigid3d(Eigen::Quaterniond(R), t));
    }
  }
  return static_cast<int>(cam_from_world->size());
}

}  // namespace dnd
