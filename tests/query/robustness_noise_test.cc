// Pose perturbation and prior subsampling of the robustness studies.
#include <gtest/gtest.h>

#include <set>

#include "depth/depth_pipeline.h"
#include "query/robustness.h"

namespace dnd {
namespace {

TEST(Robustness, RotateAboutCenterKeepsCentreAndTurnsByExactlyAlpha) {
  std::mt19937_64 rng(42);
  for (int i = 0; i < 50; ++i) {
    const Eigen::Vector3d axis_w = RandomAxis(rng);
    const Rigid3d pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.3 * i, axis_w)), Eigen::Vector3d(i, -2.0, 0.5 * i));
    const Eigen::Vector3d axis = RandomAxis(rng);
    EXPECT_NEAR(axis.norm(), 1.0, 1e-12);
    for (double alpha : {0.0, 2.0, 5.0, 10.0}) {
      const Rigid3d noisy = RotateAboutCenter(pose, axis, alpha);
      EXPECT_NEAR(RotationErrorDeg(pose, noisy), alpha, 1e-6);
      EXPECT_NEAR(CenterErrorM(pose, noisy), 0.0, 1e-9);
    }
  }
}

TEST(Robustness, RandomAxisIsSeededAndCoversTheSphere) {
  std::mt19937_64 a(7), b(7);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (int i = 0; i < 4000; ++i) {
    const Eigen::Vector3d x = RandomAxis(a);
    EXPECT_EQ(x, RandomAxis(b));
    mean += x;
  }
  EXPECT_LT((mean / 4000).norm(), 0.05);  // uniform: the mean tends to 0
}

SparsePrior GridPrior(int points, int pixels_each) {
  SparsePrior prior;
  prior.depth = cv::Mat(50, 100, CV_32F, cv::Scalar(0));
  prior.mask = cv::Mat(50, 100, CV_8U, cv::Scalar(0));
  prior.point_id = cv::Mat(50, 100, CV_32S, cv::Scalar(-1));
  int pixel = 0;
  for (int p = 0; p < points; ++p) {
    for (int k = 0; k < pixels_each; ++k, ++pixel) {
      prior.depth.at<float>(pixel) = 1.0f + p;
      prior.mask.at<uint8_t>(pixel) = 255;
      prior.point_id.at<int32_t>(pixel) = p * 3;
    }
  }
  prior.num_points = points;
  return prior;
}

TEST(Robustness, SubsamplePriorKeepsWholePointsAndIsSeeded) {
  SparsePrior a = GridPrior(500, 4), b = GridPrior(500, 4), c = GridPrior(500, 4);
  EXPECT_EQ(SubsamplePrior(&a, 50, 1), 50);
  SubsamplePrior(&b, 50, 1);
  SubsamplePrior(&c, 50, 2);
  EXPECT_EQ(cv::countNonZero(a.depth != b.depth), 0);  // same seed, same subset
  EXPECT_GT(cv::countNonZero(a.depth != c.depth), 0);  // another seed, another subset
  std::set<int> ids;
  for (int i = 0; i < a.depth.rows * a.depth.cols; ++i) {
    if (a.depth.at<float>(i) > 0) {
      ids.insert(a.point_id.at<int32_t>(i));
      EXPECT_EQ(a.mask.at<uint8_t>(i), 255);
    } else {
      EXPECT_EQ(a.mask.at<uint8_t>(i), 0);
    }
  }
  EXPECT_EQ(ids.size(), 50u);
  EXPECT_EQ(cv::countNonZero(a.depth), 50 * 4);  // every pixel of a kept point stays
  SparsePrior d = GridPrior(30, 2);
  EXPECT_EQ(SubsamplePrior(&d, 50, 1), 30);  // fewer than the budget: unchanged
  EXPECT_EQ(cv::countNonZero(d.depth), 60);
}

TEST(Robustness, OptionsCheckRejectsBadLevels) {
  RobustnessOptions o;
  std::string why;
  EXPECT_TRUE(o.Check(&why)) << why;
  o.noise_deg = {-1};
  EXPECT_FALSE(o.Check(&why));
  o.noise_deg = {2};
  o.points = {0};
  EXPECT_FALSE(o.Check(&why));
}

}  // namespace
}  // namespace dnd
