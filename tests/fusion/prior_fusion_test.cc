#include "fusion/prior_fusion.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"

namespace dnd {
namespace {

// A slanted-plane GT depth, 2..5 m.
cv::Mat GroundTruth(int w, int h) {
  cv::Mat d(h, w, CV_32FC1);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) d.at<float>(y, x) = 2.f + 3.f * x / w + 0.5f * y / h;
  return d;
}

double AbsRel(const cv::Mat& pred, const cv::Mat& gt) {
  double sum = 0;
  int n = 0;
  for (int y = 0; y < gt.rows; ++y)
    for (int x = 0; x < gt.cols; ++x) {
      sum += std::abs(pred.at<float>(y, x) - gt.at<float>(y, x)) / gt.at<float>(y, x);
      ++n;
    }
  return sum / n;
}

TEST(PriorFusion, CorrectsTheScaleAndBendsTowardsThePrior) {
  const int w = 160, h = 120;
  const cv::Mat gt = GroundTruth(w, h);
  // The prediction has the right shape but a 20 % scale error and a local bump.
  cv::Mat prediction = gt * 1.2;
  cv::Mat bump = prediction(cv::Rect(100, 40, 20, 20));
  bump *= 1.1;
  cv::Mat prior(h, w, CV_32FC1, cv::Scalar(0));
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> ux(0, w - 1), uy(0, h - 1);
  for (int i = 0; i < 400; ++i) {
    const int x = ux(rng), y = uy(rng);
    prior.at<float>(y, x) = gt.at<float>(y, x);
  }
  // Occluded map points (a person in front): far behind the true surface.
  for (int i = 0; i < 20; ++i) prior.at<float>(uy(rng), ux(rng)) = 30.f;

  const PriorFusionResult fused = FusePriorWithPrediction(prior, prediction, cv::Mat(), PriorFusionOptions());
  EXPECT_NEAR(fused.scale, 1.0 / 1.2, 1e-3) << fused.Summary();
  EXPECT_LE(fused.prior_inliers, 400);
  EXPECT_GE(fused.prior_inliers, 370);  // collisions of random pixels aside
  EXPECT_EQ(fused.prior_pixels, cv::countNonZero(prior));
  // Before: AbsRel 0.2+; after: small, and the bump is pulled to the prior inside.
  EXPECT_GT(AbsRel(prediction, gt), 0.19);
  EXPECT_LT(AbsRel(fused.depth, gt), 0.02);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float p = prior.at<float>(y, x);
      if (p > 0 && p < 20.f) {
        EXPECT_NEAR(fused.depth.at<float>(y, x), p, 0.01f * p);
        EXPECT_GT(fused.confidence.at<float>(y, x), 0.9f);
      }
    }
}

TEST(PriorFusion, WithoutPriorTheScaledPredictionStays) {
  const cv::Mat gt = GroundTruth(64, 48);
  const cv::Mat empty(48, 64, CV_32FC1, cv::Scalar(0));
  const PriorFusionResult fused = FusePriorWithPrediction(empty, gt, cv::Mat(), PriorFusionOptions());
  EXPECT_EQ(fused.scale, 1.0);
  EXPECT_LT(AbsRel(fused.depth, gt), 1e-6);
  EXPECT_EQ(cv::countNonZero(fused.confidence), 0);
}

TEST(PriorFusion, BadInputThrows) {
  const cv::Mat a(48, 64, CV_32FC1, cv::Scalar(1)), b(40, 64, CV_32FC1, cv::Scalar(1));
  EXPECT_THROW(FusePriorWithPrediction(a, b, cv::Mat(), PriorFusionOptions()), InputError);
  EXPECT_THROW(FusePriorWithPrediction(cv::Mat(48, 64, CV_8UC1), a, cv::Mat(), PriorFusionOptions()), InputError);
  PriorFusionOptions bad;
  bad.prior_sigma_rel = 0;
  EXPECT_THROW(FusePriorWithPrediction(a, a, cv::Mat(), bad), InputError);
}

}  // namespace
}  // namespace dnd
