#include "localize/p3p.h"

#include <random>

#include <gtest/gtest.h>

#include "tests/localize/pose_test_util.h"

namespace dnd {
namespace {

// Distance between two poses: max of the rotation matrix difference (Frobenius) and
// the translation difference (metres).
double PoseDistance(const Rigid3d& a, const Rigid3d& b) {
  return std::max((a.RotationMatrix() - b.RotationMatrix()).norm(), (a.translation - b.translation).norm());
}

TEST(P3P, ExactOnNoiseFreeCorrespondences) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> xy(-1.0, 1.0), depth(1.0, 10.0);
  double worst = 0.0;
  for (int trial = 0; trial < 1000; ++trial) {
    const Rigid3d gt = test::RandomPose(rng);
    const Rigid3d world_from_cam = gt.Inverse();
    std::array<Eigen::Vector3d, 3> bearings, points;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d point_in_cam = Eigen::Vector3d(xy(rng), xy(rng), 1.0) * depth(rng);
      bearings[i] = point_in_cam.normalized();
      points[i] = world_from_cam * point_in_cam;
    }
    std::vector<Rigid3d> solutions;
    const int n = SolveP3P(bearings, points, &solutions);
    ASSERT_GE(n, 1) << "trial " << trial;
    ASSERT_LE(n, 4);
    ASSERT_EQ(n, static_cast<int>(solutions.size()));
    double best = std::numeric_limits<double>::infinity();
    for (const Rigid3d& s : solutions) {
      best = std::min(best, PoseDistance(s, gt));
      // Every candidate explains the three rays exactly, in front of the camera.
      for (int i = 0; i < 3; ++i) {
        const Eigen::Vector3d p = s * points[i];
        EXPECT_GT(p.z(), 0);
        EXPECT_LT((p.normalized() - bearings[i]).norm(), 1e-9);
      }
    }
    EXPECT_LT(best, 1e-9) << "trial " << trial;
    worst = std::max(worst, best);
  }
  RecordProperty("worst_pose_error", std::to_string(worst));
}

TEST(P3P, CollinearPointsAreDegenerate) {
  const std::array<Eigen::Vector3d, 3> points = {Eigen::Vector3d(0, 0, 5), Eigen::Vector3d(1, 0, 5),
                                                 Eigen::Vector3d(2, 0, 5)};
  std::array<Eigen::Vector3d, 3> bearings;
  for (int i = 0; i < 3; ++i) bearings[i] = points[i].normalized();
  std::vector<Rigid3d> solutions;
  EXPECT_EQ(SolveP3P(bearings, points, &solutions), 0);
  EXPECT_TRUE(solutions.empty());
}

}  // namespace
}  // namespace dnd
