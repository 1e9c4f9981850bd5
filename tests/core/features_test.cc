// Adaptive detection (FeatureOptions::target_features) on a soft, low-contrast image:
// the failure mode of real keyframes of a plain room (a blurred TUM keyframe gives
// 15-90 keypoints at 640x480 with the fixed threshold).
#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "core/features.h"

namespace dnd {
namespace {

// A 640x480 grey scene of blobs, boxes and lines (many repeatable SIFT features).
cv::Mat TexturedImage(uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> grey(20, 235), xs(0, 639), ys(0, 479), rad(3, 22);
  cv::Mat noise(61, 81, CV_8U), image;
  cv::randu(noise, 60, 200);
  cv::resize(noise, image, cv::Size(640, 480), 0, 0, cv::INTER_CUBIC);
  for (int i = 0; i < 1500; ++i) {
    const cv::Point p(xs(rng), ys(rng));
    const int r = rad(rng);
    if (rng() % 2) cv::circle(image, p, r, cv::Scalar(grey(rng)), cv::FILLED, cv::LINE_AA);
    else cv::rectangle(image, p, p + cv::Point(r, r * 2 / 3 + 2), cv::Scalar(grey(rng)), cv::FILLED);
  }
  cv::GaussianBlur(image, image, cv::Size(0, 0), 0.8);
  return image;
}

// The emulation of a soft keyframe: contrast x0.15 around mid-grey, then a
// Gaussian blur of 2.5 px, back to 8 bits.
cv::Mat Soften(const cv::Mat& image) {
  cv::Mat f;
  image.convertTo(f, CV_32F, 0.15, 128.0 * (1.0 - 0.15));
  cv::GaussianBlur(f, f, cv::Size(0, 0), 2.5);
  cv::Mat out;
  f.convertTo(out, CV_8U);
  return out;
}

TEST(AdaptiveFeatures, ReachesTargetOnLowContrastImage) {
  const cv::Mat soft = Soften(TexturedImage(4));
  FeatureOptions fixed;
  fixed.target_features = 0;
  FeatureOptions adaptive;
  adaptive.target_features = 500;
  const Features before = ExtractRootSift(soft, fixed);
  FeatureReport report;
  const Features after = ExtractRootSift(soft, adaptive, cv::Mat(), &report);
  // The image is soft: the fixed threshold finds a fraction of the target.
  ASSERT_LT(before.keypoints.size(), 250u);
  EXPECT_EQ(after.keypoints.size(), 500u);
  EXPECT_EQ(after.descriptors.rows, 500);
  EXPECT_EQ(report.nominal_count, static_cast<int>(before.keypoints.size()));
  EXPECT_GE(report.passes, 2);
  EXPECT_LT(report.contrast_threshold, adaptive.contrast_threshold);
  EXPECT_GE(report.contrast_threshold, adaptive.min_contrast_threshold);
  EXPECT_EQ(report.first_octave, 0);  // 640 px: the query octave stays
  // The lowered threshold keeps the strongest keypoints: every fixed-threshold one
  // is among them.
  int kept = 0;
  for (const cv::KeyPoint& a : before.keypoints) {
    for (const cv::KeyPoint& b : after.keypoints) {
      if (cv::norm(a.pt - b.pt) < 0.01 && std::abs(a.size - b.size) < 0.01) {
        ++kept;
        break;
      }
    }
  }
  EXPECT_EQ(kept, static_cast<int>(before.keypoints.size()));
}

TEST(AdaptiveFeatures, TexturedImageIsUnchanged) {
  const cv::Mat sharp = TexturedImage(4);
  FeatureOptions fixed;
  fixed.target_features = 0;
  FeatureReport report;
  FeatureOptions adaptive;
  adaptive.target_features = 500;
  const Features a = ExtractRootSift(sharp, fixed), b = ExtractRootSift(sharp, adaptive, cv::Mat(), &report);
  ASSERT_GE(a.keypoints.size(), static_cast<size_t>(adaptive.target_features));
  EXPECT_EQ(report.passes, 1);
  ASSERT_EQ(a.keypoints.size(), b.keypoints.size());
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_L1), 0.0);
}

TEST(AdaptiveFeatures, FloorBoundsTheTargetAndOptionsAreChecked) {
  // A flat image has no structure to find at any threshold.
  const cv::Mat flat(480, 640, CV_8U, cv::Scalar(128));
  FeatureReport report;
  FeatureOptions adaptive;
  adaptive.target_features = 500;
  EXPECT_TRUE(ExtractRootSift(flat, adaptive, cv::Mat(), &report).keypoints.empty());
  EXPECT_LE(report.passes, 3);
  // max_features bounds the target.
  FeatureOptions capped = adaptive;
  capped.max_features = 300;
  EXPECT_LE(ExtractRootSift(Soften(TexturedImage(4)), capped).keypoints.size(), 300u);
  FeatureOptions bad;
  bad.target_features = -1;
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  bad.target_features = 10;
  bad.min_contrast_threshold = 0;
  EXPECT_FALSE(bad.Check(&why));
}

}  // namespace
}  // namespace dnd
