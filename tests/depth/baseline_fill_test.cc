// Nearest, IP-Basic and joint-bilateral fill on synthetic sparse samples of a
// plane and of a depth step: dense output, bounded error.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/error.h"
#include "depth/baselines/baseline_completers.h"
#include "depth/baselines/ip_basic.h"
#include "depth/baselines/joint_bilateral_fill.h"
#include "depth/baselines/nearest_fill.h"
#include "depth/completion.h"

namespace dnd {
namespace {

constexpr int kW = 320, kH = 240;

// A tilted plane: inverse depth is affine in the pixel coordinates.
cv::Mat PlaneDepth() {
  cv::Mat depth(kH, kW, CV_32F);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) depth.at<float>(v, u) = 1.f / (0.5f - 0.0008f * u + 0.0004f * v);
  return depth;
}

// Left half 2 m (dark), right half 4 m (bright), edge at u = 150.
cv::Mat StepDepth() {
  cv::Mat depth(kH, kW, CV_32F);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) depth.at<float>(v, u) = u < 150 ? 2.f : 4.f;
  return depth;
}

cv::Mat StepImage() {
  cv::Mat image(kH, kW, CV_8UC3);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) image.at<cv::Vec3b>(v, u) = u < 150 ? cv::Vec3b(40, 60, 50) : cv::Vec3b(200, 190, 210);
  return image;
}

cv::Mat Sample(const cv::Mat& dense, double fraction, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uniform(0, 1);
  cv::Mat sparse(dense.size(), CV_32F, cv::Scalar(0));
  for (int v = 0; v < dense.rows; ++v)
    for (int u = 0; u < dense.cols; ++u)
      if (uniform(rng) < fraction) sparse.at<float>(v, u) = dense.at<float>(v, u);
  return sparse;
}

struct Errors {
  double coverage = 0, abs_rel = 0, bad_fraction = 0;  // bad: relative error > 10 %
};

Errors Compare(const cv::Mat& pred, const cv::Mat& gt) {
  Errors e;
  int valid = 0, bad = 0;
  for (int v = 0; v < gt.rows; ++v)
    for (int u = 0; u < gt.cols; ++u) {
      const float p = pred.at<float>(v, u), g = gt.at<float>(v, u);
      if (!(p > 0) || !std::isfinite(p)) continue;
      ++valid;
      const double rel = std::abs(p - g) / g;
      e.abs_rel += rel;
      bad += rel > 0.1;
    }
  e.coverage = static_cast<double>(valid) / gt.total();
  e.abs_rel /= std::max(valid, 1);
  e.bad_fraction = static_cast<double>(bad) / std::max(valid, 1);
  return e;
}

cv::Mat GreyImage() { return cv::Mat(kH, kW, CV_8UC3, cv::Scalar(128, 128, 128)); }

TEST(BaselineFill, NearestReconstructsPlane) {
  const cv::Mat gt = PlaneDepth();
  const cv::Mat sparse = Sample(gt, 0.01, 1);
  const cv::Mat pred = NearestFill(sparse);
  const Errors e = Compare(pred, gt);
  EXPECT_DOUBLE_EQ(e.coverage, 1.0);
  EXPECT_LT(e.abs_rel, 0.02);
  // Valid pixels keep their values exactly.
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      if (sparse.at<float>(v, u) > 0) ASSERT_EQ(pred.at<float>(v, u), sparse.at<float>(v, u));
}

TEST(BaselineFill, NearestTakesTheClosestSample) {
  cv::Mat sparse(10, 10, CV_32F, cv::Scalar(0));
  sparse.at<float>(0, 0) = 1.f;
  sparse.at<float>(9, 9) = 5.f;
  const cv::Mat pred = NearestFill(sparse);
  EXPECT_EQ(pred.at<float>(1, 2), 1.f);
  EXPECT_EQ(pred.at<float>(8, 6), 5.f);
}

TEST(BaselineFill, IpBasicReconstructsPlane) {
  const cv::Mat gt = PlaneDepth();
  const Errors e = Compare(IpBasicComplete(Sample(gt, 0.01, 2)), gt);
  EXPECT_DOUBLE_EQ(e.coverage, 1.0);
  EXPECT_LT(e.abs_rel, 0.03);
}

TEST(BaselineFill, IpBasicDenseEvenWhenVerySparse) {
  const cv::Mat gt = PlaneDepth();
  const Errors e = Compare(IpBasicComplete(Sample(gt, 0.0005, 3)), gt);
  EXPECT_DOUBLE_EQ(e.coverage, 1.0);
  EXPECT_LT(e.abs_rel, 0.1);
}

TEST(BaselineFill, JointBilateralReconstructsPlane) {
  const cv::Mat gt = PlaneDepth();
  const Errors e = Compare(JointBilateralFill(Sample(gt, 0.01, 4), GreyImage()), gt);
  EXPECT_DOUBLE_EQ(e.coverage, 1.0);
  EXPECT_LT(e.abs_rel, 0.015);
}

TEST(BaselineFill, StepIsReconstructedAndBilateralRespectsTheColourEdge) {
  const cv::Mat gt = StepDepth();
  const cv::Mat sparse = Sample(gt, 0.005, 5);
  const Errors nearest = Compare(NearestFill(sparse), gt);
  const Errors ip_basic = Compare(IpBasicComplete(sparse), gt);
  const Errors bilateral = Compare(JointBilateralFill(sparse, StepImage()), gt);
  for (const Errors& e : {nearest, ip_basic, bilateral}) {
    EXPECT_DOUBLE_EQ(e.coverage, 1.0);
    EXPECT_LT(e.bad_fraction, 0.05);  // only a band along the edge may be wrong
  }
  // With the colour edge as a guide, almost nothing crosses it.
  EXPECT_LT(bilateral.bad_fraction, 0.005);
  EXPECT_LT(bilateral.bad_fraction, nearest.bad_fraction);
}

TEST(BaselineFill, IpBasicPrefersNearSurfaceAtEdges) {
  // Inversion makes dilation favour the near side: a sparse near surface is not
  // swallowed by a far one around it.
  cv::Mat sparse(60, 60, CV_32F, cv::Scalar(0));
  for (int v = 0; v < 60; v += 4)
    for (int u = 0; u < 60; u += 4) sparse.at<float>(v, u) = (u >= 20 && u < 40 && v >= 20 && v < 40) ? 1.f : 8.f;
  const cv::Mat pred = IpBasicComplete(sparse);
  EXPECT_NEAR(pred.at<float>(30, 30), 1.f, 0.05);
  EXPECT_NEAR(pred.at<float>(5, 5), 8.f, 0.4);
}

TEST(BaselineFill, EmptyPriorGivesZeros) {
  const cv::Mat empty(kH, kW, CV_32F, cv::Scalar(0));
  EXPECT_EQ(cv::countNonZero(NearestFill(empty)), 0);
  EXPECT_EQ(cv::countNonZero(IpBasicComplete(empty)), 0);
  EXPECT_EQ(cv::countNonZero(JointBilateralFill(empty, GreyImage())), 0);
}

TEST(BaselineFill, BadInputThrows) {
  EXPECT_THROW(NearestFill(cv::Mat(4, 4, CV_8U, cv::Scalar(0))), InputError);
  EXPECT_THROW(JointBilateralFill(cv::Mat(4, 4, CV_32F, cv::Scalar(0)), GreyImage()), InputError);
  IpBasicOptions options;
  options.dilation_size = 4;
  EXPECT_THROW(IpBasicComplete(PlaneDepth(), options), InputError);
}

TEST(BaselineFactory, MethodNamesRoundTrip) {
  for (CompletionMethod method : {CompletionMethod::kNetwork, CompletionMethod::kPrior, CompletionMethod::kNearest,
                                  CompletionMethod::kIpBasic, CompletionMethod::kBilateral,
                                  CompletionMethod::kGroundContact})
    EXPECT_EQ(CompletionMethodFromString(CompletionMethodToString(method)), method);
  EXPECT_EQ(CompletionMethodToString(CompletionMethod::kGroundContact), "ground-contact");
  EXPECT_THROW(CompletionMethodFromString("magic"), InputError);
}

TEST(BaselineFactory, CreatesEveryBaselineAndTheyAreDense) {
  const cv::Mat gt = PlaneDepth();
  CompletionInput input;
  input.image = GreyImage();
  input.sparse_depth = Sample(gt, 0.01, 6);
  input.camera = Camera::Pinhole(kW, kH, 250, 250, 159.5, 119.5);
  for (const std::string name : {"prior", "nearest", "ipbasic", "bilateral", "ground-contact"}) {
    CompletionOptions options;
    options.method = CompletionMethodFromString(name);
    const auto completer = DepthCompleter::Create(options);
    EXPECT_EQ(completer->Name(), name);
    const cv::Mat pred = completer->Complete(input);
    ASSERT_EQ(pred.size(), gt.size());
    ASSERT_EQ(pred.type(), CV_32FC1);
    const Errors e = Compare(pred, gt);
    if (name == "prior") {
      EXPECT_NEAR(e.coverage, 0.01, 0.002);
      EXPECT_LT(e.abs_rel, 1e-6);
    } else {
      EXPECT_DOUBLE_EQ(e.coverage, 1.0) << name;
      EXPECT_LT(e.abs_rel, 0.03) << name;
    }
  }
}

TEST(BaselineFactory, InvalidOptionsThrow) {
  CompletionOptions options;
  options.method = CompletionMethod::kNearest;
  options.max_depth = 0.05;
  EXPECT_THROW(DepthCompleter::Create(options), InputError);
  EXPECT_THROW(CreateBaselineCompleter(CompletionOptions{}), InputError);  // network is not a baseline
}

}  // namespace
}  // namespace dnd
