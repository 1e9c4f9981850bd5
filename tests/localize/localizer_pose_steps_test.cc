// localize/internal/pose_steps.h: inlier counting, the RANSAC iteration cap and
// the two-pass refinement, on synthetic correspondences with a known pose.
#include "localize/internal/pose_steps.h"

#include <algorithm>
#include <random>

#include <gtest/gtest.h>

#include "core/ransac.h"
#include "tests/localize/pose_test_util.h"

namespace dnd {
namespace {

TEST(LocaliserPoseSteps, InlierMaskMatchesTheKnownOutliers) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(5);
  const Rigid3d gt = test::RandomPose(rng);
  const test::Correspondences c = test::MakeCorrespondences(camera, gt, 200, 0.3, 0.0, rng);
  const std::vector<char> mask = internal::InlierMask(camera, gt, c.pixels, c.points_in_world, 1.0);
  ASSERT_EQ(mask.size(), c.pixels.size());
  int expected = 0;
  for (size_t i = 0; i < mask.size(); ++i) {
    // A random outlier pixel can land within 1 px of its projection only by chance
    // (~1e-5 per point at 640x480).
    EXPECT_EQ(mask[i] != 0, c.is_inlier[i]) << i;
    expected += c.is_inlier[i];
  }
  EXPECT_EQ(internal::CountInliers(camera, gt, c.pixels, c.points_in_world, 1.0), expected);
  // A point behind the camera is never an inlier, whatever the threshold.
  const std::vector<Eigen::Vector3d> behind = {gt.Inverse() * Eigen::Vector3d(0, 0, -3)};
  EXPECT_EQ(internal::CountInliers(camera, gt, {Eigen::Vector2d(320, 240)}, behind, 1e9), 0);
}

TEST(LocaliserPoseSteps, IterationCapIsThatOfTheWeakestAcceptedModel) {
  AbsolutePoseOptions options;
  options.ransac.confidence = 0.99;
  options.ransac.max_iterations = 10000;
  // 20 of 100: (1 - 0.99) = (1 - 0.2^3)^N -> N = ceil(log 0.01 / log 0.992) = 574.
  const AbsolutePoseOptions capped = internal::WithIterationCap(options, 20, 100);
  EXPECT_EQ(capped.ransac.max_iterations, 574);
  EXPECT_EQ(capped.ransac.max_iterations, RequiredIterations(0.2, 3, 0.99, 10000));
  EXPECT_EQ(capped.ransac.min_iterations, 50);
  // As many inliers needed as there are correspondences: one sample is enough.
  const AbsolutePoseOptions one = internal::WithIterationCap(options, 30, 30);
  EXPECT_EQ(one.ransac.max_iterations, 1);
  EXPECT_EQ(one.ransac.min_iterations, 1);
  // A hopeless share stays at the bound; the other fields are untouched.
  const AbsolutePoseOptions bound = internal::WithIterationCap(options, 4, 100000);
  EXPECT_EQ(bound.ransac.max_iterations, 10000);
  EXPECT_EQ(bound.ransac.confidence, 0.99);
}

TEST(LocaliserPoseSteps, RefineTwiceRecoversThePoseAndItsInliers) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(11);
  const Rigid3d gt = test::RandomPose(rng);
  const test::Correspondences c = test::MakeCorrespondences(camera, gt, 150, 0.2, 0.0, rng);
  // Start 2 cm and ~0.3 deg off, with the true inliers plus five outliers marked.
  Rigid3d pose = gt;
  pose.translation += Eigen::Vector3d(0.02, -0.01, 0.01);
  pose.rotation = Eigen::Quaterniond(Eigen::AngleAxisd(0.005, Eigen::Vector3d::UnitY())) * gt.rotation;
  std::vector<char> inliers(c.pixels.size());
  int outliers_marked = 0;
  for (size_t i = 0; i < inliers.size(); ++i) {
    inliers[i] = c.is_inlier[i] || (outliers_marked < 5 && (++outliers_marked, true));
  }
  PoseRefinementReport refined;
  std::string why;
  ASSERT_TRUE(internal::RefineTwice(camera, c.pixels, c.points_in_world, 2.0, PoseRefinementOptions{}, &pose,
                                    &inliers, &refined, &why))
      << why;
  EXPECT_LT(CenterErrorM(pose, gt), 1e-6);
  EXPECT_LT(RotationErrorDeg(pose, gt), 1e-5);
  for (size_t i = 0; i < inliers.size(); ++i) EXPECT_EQ(inliers[i] != 0, c.is_inlier[i]) << i;
  EXPECT_FALSE(refined.covariance_valid);  // the covariance is left for the chosen pose
}

TEST(LocaliserPoseSteps, RefineTwiceFailsWithAReasonOnTooFewInliers) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 320, 240);
  std::mt19937_64 rng(2);
  const Rigid3d gt = test::RandomPose(rng);
  const test::Correspondences c = test::MakeCorrespondences(camera, gt, 10, 0.0, 0.0, rng);
  std::vector<char> inliers(c.pixels.size(), 0);
  inliers[0] = 1;
  Rigid3d pose = gt;
  PoseRefinementReport refined;
  std::string why;
  EXPECT_FALSE(internal::RefineTwice(camera, c.pixels, c.points_in_world, 2.0, PoseRefinementOptions{}, &pose,
                                     &inliers, &refined, &why));
  EXPECT_FALSE(why.empty());
}

}  // namespace
}  // namespace dnd
