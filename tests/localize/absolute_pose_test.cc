#include "localize/absolute_pose.h"

#include <random>

#include <Eigen/Dense>

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/localize/pose_test_util.h"
#include "tests/localize/test_scene.h"

namespace dnd {
namespace {

TEST(AbsolutePose, RansacRecoversPoseWithHalfOutliersDistortedCamera) {
  const Camera camera = test::TumFr1Camera();
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 5; ++trial) {
    const Rigid3d gt = test::RandomPose(rng);
    const auto c = test::MakeCorrespondences(camera, gt, 300, 0.5, 0.5, rng);
    AbsolutePoseOptions options;
    options.ransac.max_error = 3.0;
    options.ransac.seed = trial;
    const AbsolutePoseReport report = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
    ASSERT_TRUE(report.success) << report.reason;
    EXPECT_LT(RotationErrorDeg(report.cam_from_world, gt), 0.1);
    EXPECT_LT(CenterErrorM(report.cam_from_world, gt), 0.01);
    // The inlier set is (almost exactly) the true one.
    int true_inliers = 0, agreed = 0;
    for (size_t i = 0; i < c.pixels.size(); ++i) {
      true_inliers += c.is_inlier[i];
      agreed += c.is_inlier[i] && report.inlier_mask[i];
    }
    EXPECT_GE(agreed, true_inliers * 0.98);
    EXPECT_LE(report.num_inliers, true_inliers + 5);
    EXPECT_LT(report.num_trials, 2000);  // adaptive stopping at ~50% inliers
  }
}

TEST(AbsolutePose, SameSeedSameResult) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(11);
  const Rigid3d gt = test::RandomPose(rng);
  const auto c = test::MakeCorrespondences(camera, gt, 200, 0.6, 1.0, rng);
  AbsolutePoseOptions options;
  options.ransac.seed = 42;
  const auto a = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
  const auto b = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
  ASSERT_TRUE(a.success);
  EXPECT_EQ(a.num_trials, b.num_trials);
  EXPECT_EQ(a.inlier_mask, b.inlier_mask);
  EXPECT_EQ(a.cam_from_world.translation, b.cam_from_world.translation);
}

// 150 correspondences that `first` explains, then 100 that `second` does (both
// random poses drawn from `rng`), no outliers, 0.5 px pixel noise.
test::Correspondences TwoPoseCorrespondences(const Camera& camera, std::mt19937_64& rng, Rigid3d* first,
                                             Rigid3d* second) {
  *first = test::RandomPose(rng);
  *second = test::RandomPose(rng);
  test::Correspondences c = test::MakeCorrespondences(camera, *first, 150, 0.0, 0.5, rng);
  const test::Correspondences other = test::MakeCorrespondences(camera, *second, 100, 0.0, 0.5, rng);
  c.pixels.insert(c.pixels.end(), other.pixels.begin(), other.pixels.end());
  c.points_in_world.insert(c.points_in_world.end(), other.points_in_world.begin(), other.points_in_world.end());
  return c;
}

// Correspondences that two poses explain (150 from one, 100 from another): the
// best model is the first, and with max_alternatives the second comes back as a
// runner-up, locally optimised, with its own inlier count.
TEST(AbsolutePose, RansacReportsADistinctRunnerUp) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(17);
  Rigid3d first, second;
  const test::Correspondences c = TwoPoseCorrespondences(camera, rng, &first, &second);
  AbsolutePoseOptions options;
  options.ransac.max_error = 3.0;
  options.ransac.min_iterations = 500;  // enough samples to meet the second pose
  const AbsolutePoseReport plain = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
  ASSERT_TRUE(plain.success);
  EXPECT_TRUE(plain.alternatives.empty());
  options.ransac.max_alternatives = 2;
  const AbsolutePoseReport report = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
  ASSERT_TRUE(report.success);
  EXPECT_LT(RotationErrorDeg(report.cam_from_world, first), 0.1);
  ASSERT_FALSE(report.alternatives.empty());
  ASSERT_EQ(report.alternatives.size(), report.alternative_inliers.size());
  EXPECT_LT(RotationErrorDeg(report.alternatives[0], second), 0.1);
  EXPECT_LT(CenterErrorM(report.alternatives[0], second), 0.02);
  EXPECT_GE(report.alternative_inliers[0], 95);
  EXPECT_LE(report.alternative_inliers[0], 105);
  ASSERT_LE(report.alternatives.size(), 2u);
  // Every runner-up is a different hypothesis from the best and from the others.
  for (size_t i = 0; i < report.alternatives.size(); ++i) {
    EXPECT_TRUE(RotationErrorDeg(report.alternatives[i], report.cam_from_world) >= 2.0 ||
                CenterErrorM(report.alternatives[i], report.cam_from_world) >= 0.25);
    for (size_t j = 0; j < i; ++j) {
      EXPECT_TRUE(RotationErrorDeg(report.alternatives[i], report.alternatives[j]) >= 2.0 ||
                  CenterErrorM(report.alternatives[i], report.alternatives[j]) >= 0.25);
    }
  }
  // The best model is the same with or without runner-ups kept.
  EXPECT_LT(RotationErrorDeg(report.cam_from_world, plain.cam_from_world), 1e-6);
}

// The verification's search for a pose elsewhere: with the best pose excluded, the
// same correspondences give the other pose that explains a part of them, with its
// inliers; with the only pose excluded, nothing inside its surroundings comes back
// (a model slid there by local optimisation included).
TEST(AbsolutePose, ExcludedPoseGivesTheBestPoseElsewhere) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(23);
  Rigid3d first, second;
  const test::Correspondences c = TwoPoseCorrespondences(camera, rng, &first, &second);
  AbsolutePoseOptions options;
  options.ransac.max_error = 3.0;
  options.ransac.min_iterations = 500;
  const AbsolutePoseReport best = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
  ASSERT_TRUE(best.success);
  EXPECT_LT(CenterErrorM(best.cam_from_world, first), 0.02);
  options.excluded_pose = best.cam_from_world;
  const AbsolutePoseReport elsewhere = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
  ASSERT_TRUE(elsewhere.success) << elsewhere.reason;
  EXPECT_LT(RotationErrorDeg(elsewhere.cam_from_world, second), 0.1);
  EXPECT_LT(CenterErrorM(elsewhere.cam_from_world, second), 0.02);
  EXPECT_GE(elsewhere.num_inliers, 95);
  EXPECT_LE(elsewhere.num_inliers, 105);

  // One pose only: whatever comes back lies outside 0.5 m / 5 deg of it.
  const auto single = test::MakeCorrespondences(camera, first, 200, 0.2, 0.5, rng);
  AbsolutePoseOptions only;
  only.ransac.max_error = 3.0;
  only.excluded_pose = first;
  const AbsolutePoseReport rest = EstimateAbsolutePose(camera, single.pixels, single.points_in_world, only);
  if (rest.success) {
    EXPECT_TRUE(CenterErrorM(rest.cam_from_world, first) > 0.5 || RotationErrorDeg(rest.cam_from_world, first) > 5.0);
    EXPECT_LT(rest.num_inliers, 100);  // far fewer than the 160 inliers of the pose itself
  }
  only.exclusion_rotation_deg = -1.0;
  std::string why;
  EXPECT_FALSE(only.Check(&why));
  EXPECT_NE(why.find("exclusion"), std::string::npos) << why;
}

TEST(AbsolutePose, FailsWithReasonOnTooFewOrRandomData) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(5);
  const Rigid3d gt = test::RandomPose(rng);
  auto c = test::MakeCorrespondences(camera, gt, 3, 0.0, 0.0, rng);
  AbsolutePoseOptions options;
  auto report = EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options);
  EXPECT_FALSE(report.success);
  EXPECT_NE(report.reason.find("too few"), std::string::npos);

  // Mismatched sizes are a caller error.
  c.pixels.pop_back();
  EXPECT_THROW(EstimateAbsolutePose(camera, c.pixels, c.points_in_world, options), InputError);
  options.ransac.confidence = 1.5;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_FALSE(why.empty());
}

TEST(PoseRefinement, ReducesErrorUnderNoiseAndReportsCovariance) {
  const Camera camera = test::TumFr1Camera();
  std::mt19937_64 rng(21);
  double sigma_t_by_noise[2] = {0, 0};
  const double noises[2] = {0.5, 2.0};
  for (int k = 0; k < 2; ++k) {
    const Rigid3d gt = test::RandomPose(rng);
    auto c = test::MakeCorrespondences(camera, gt, 400, 0.0, noises[k], rng);
    // A start 1 degree and 10 cm off, as a minimal-sample pose would be.
    const Eigen::Quaterniond dq(Eigen::AngleAxisd(1.0 * M_PI / 180.0, Eigen::Vector3d(1, 2, 3).normalized()));
    const Rigid3d initial(dq * gt.rotation, gt.translation + Eigen::Vector3d(0.06, -0.05, 0.06));
    PoseRefinementOptions options;
    const PoseRefinementReport report = RefineAbsolutePose(camera, c.pixels, c.points_in_world, initial, options);
    ASSERT_TRUE(report.success) << report.reason;
    EXPECT_LT(report.final_mean_error_px, report.initial_mean_error_px);
    EXPECT_LT(RotationErrorDeg(report.cam_from_world, gt), 0.2 * RotationErrorDeg(initial, gt));
    EXPECT_LT(CenterErrorM(report.cam_from_world, gt), 0.2 * CenterErrorM(initial, gt));
    // Mean error ~ noise * sqrt(pi/2) for 2D Gaussian noise.
    EXPECT_NEAR(report.final_mean_error_px, noises[k] * std::sqrt(M_PI / 2.0), 0.3 * noises[k]);
    ASSERT_TRUE(report.covariance_valid);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 6, 6>> eig(report.covariance);
    EXPECT_GT(eig.eigenvalues().minCoeff(), 0.0);
    sigma_t_by_noise[k] = std::sqrt(report.covariance.bottomRightCorner<3, 3>().trace());
  }
  // The covariance scales with the noise (4x noise -> ~4x sigma; scenes differ a bit).
  const double ratio = sigma_t_by_noise[1] / sigma_t_by_noise[0];
  EXPECT_GT(ratio, 2.0);
  EXPECT_LT(ratio, 8.0);
}

TEST(PoseRefinement, RobustLossResistsOutliers) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(8);
  const Rigid3d gt = test::RandomPose(rng);
  auto c = test::MakeCorrespondences(camera, gt, 300, 0.1, 0.5, rng);
  PoseRefinementOptions robust;
  PoseRefinementOptions plain;
  plain.loss = RobustLoss::kTrivial;
  const auto r = RefineAbsolutePose(camera, c.pixels, c.points_in_world, gt, robust);
  const auto p = RefineAbsolutePose(camera, c.pixels, c.points_in_world, gt, plain);
  ASSERT_TRUE(r.success && p.success);
  EXPECT_LT(CenterErrorM(r.cam_from_world, gt), CenterErrorM(p.cam_from_world, gt));
  EXPECT_LT(CenterErrorM(r.cam_from_world, gt), 0.02);
  EXPECT_EQ(RobustLossFromString(RobustLossToString(RobustLoss::kHuber)), RobustLoss::kHuber);
  EXPECT_THROW(RobustLossFromString("l3"), InputError);
}

}  // namespace
}  // namespace dnd
