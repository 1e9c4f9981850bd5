// Adaptive detection (FeatureOptions::target_features) and contrast-relative thresholds
// (FeatureOptions::full_contrast_spread) on a soft, low-contrast image: the failure mode
// of real keyframes of a plain room (a blurred TUM keyframe gives 15-90 keypoints at
// 640x480 with the fixed threshold).
#include <limits>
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

// The extractor before issue 19: no target, thresholds absolute in grey levels.
FeatureOptions FixedAbsolute() {
  FeatureOptions fixed;
  fixed.target_features = 0;
  fixed.full_contrast_spread = 0;
  return fixed;
}

TEST(AdaptiveFeatures, ReachesTargetOnLowContrastImage) {
  const cv::Mat soft = Soften(TexturedImage(4));
  const FeatureOptions fixed = FixedAbsolute();
  FeatureOptions adaptive;
  adaptive.target_features = 500;
  adaptive.full_contrast_spread = 0;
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
  const FeatureOptions fixed = FixedAbsolute();
  FeatureReport report;
  FeatureOptions adaptive;  // the defaults: target 1000, contrast-relative thresholds
  adaptive.target_features = 500;
  const Features a = ExtractRootSift(sharp, fixed), b = ExtractRootSift(sharp, adaptive, cv::Mat(), &report);
  ASSERT_GE(a.keypoints.size(), static_cast<size_t>(adaptive.target_features));
  EXPECT_EQ(report.passes, 1);
  EXPECT_GE(report.grey_spread, adaptive.full_contrast_spread);
  EXPECT_EQ(report.contrast_scale, 1.0);
  ASSERT_EQ(a.keypoints.size(), b.keypoints.size());
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_L1), 0.0);
}

// A soft 640x480 image still short of its target at octave 0's floor is detected
// once more at the doubled octave (FeatureOptions::double_soft_images) and keeps the
// larger set; an image of normal contrast short of a target stays at octave 0.
TEST(ContrastRelativeFeatures, SoftImagesShortAtOctaveZeroAreDoubled) {
  const cv::Mat soft = Soften(TexturedImage(4));
  FeatureOptions options;
  options.soft_target_features = 2000;  // beyond what octave 0 has for this image
  FeatureOptions at_zero = options;
  at_zero.double_soft_images = false;
  FeatureReport doubled_report, zero_report;
  const Features doubled = ExtractRootSift(soft, options, cv::Mat(), &doubled_report);
  const Features zero = ExtractRootSift(soft, at_zero, cv::Mat(), &zero_report);
  ASSERT_LT(doubled_report.grey_spread, options.full_contrast_spread);
  ASSERT_EQ(zero_report.first_octave, 0);
  ASSERT_LT(zero.keypoints.size(), 2000u) << "the image must be short of the target at octave 0";
  EXPECT_EQ(doubled_report.first_octave, -1);
  EXPECT_EQ(doubled_report.passes, zero_report.passes + 1);
  EXPECT_GT(doubled.keypoints.size(), zero.keypoints.size());
  EXPECT_LE(doubled.keypoints.size(), 2000u);
  EXPECT_EQ(doubled.descriptors.rows, static_cast<int>(doubled.keypoints.size()));
  // A sharp image short of a target for every image keeps octave 0.
  FeatureOptions everyone = options;
  everyone.target_features = 2000;
  FeatureReport sharp_report;
  const Features sharp = ExtractRootSift(TexturedImage(4), everyone, cv::Mat(), &sharp_report);
  ASSERT_LT(sharp.keypoints.size(), 2000u);
  EXPECT_GE(sharp_report.grey_spread, options.full_contrast_spread);
  EXPECT_EQ(sharp_report.first_octave, 0);
}

// The defaults leave an image of normal contrast to the fixed extractor: no target, no
// scaled threshold, the same keypoints and descriptors.
TEST(ContrastRelativeFeatures, DefaultsLeaveAFullContrastImageAsItWas) {
  const cv::Mat sharp = TexturedImage(5);
  FeatureReport report;
  const Features a = ExtractRootSift(sharp, FixedAbsolute()), b = ExtractRootSift(sharp, FeatureOptions{}, cv::Mat(), &report);
  EXPECT_GE(report.grey_spread, FeatureOptions{}.full_contrast_spread);
  EXPECT_EQ(FeatureOptions{}.TargetFor(sharp.size(), report.grey_spread), 0);
  EXPECT_EQ(report.passes, 1);
  ASSERT_EQ(a.keypoints.size(), b.keypoints.size());
  EXPECT_EQ(cv::norm(a.descriptors, b.descriptors, cv::NORM_L1), 0.0);
  // Targets scale with the pixel count and stop at max_features.
  FeatureOptions options;
  EXPECT_EQ(options.TargetFor(cv::Size(320, 240), 0.1), 250);
  options.max_features = 600;
  EXPECT_EQ(options.TargetFor(cv::Size(640, 480), 0.1), 600);
  options.target_features = 300;
  EXPECT_EQ(options.TargetFor(cv::Size(640, 480), 0.9), 300);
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

// Issue 19: at the defaults (contrast-relative thresholds, a target of 1000 at 640x480
// for low-contrast images) a soft image (the recipe) reaches the target; the
// fixed extractor with absolute thresholds finds a fraction of it.
TEST(ContrastRelativeFeatures, DefaultsReachTheTargetOnASoftImage) {
  const cv::Mat soft = Soften(TexturedImage(4));
  const FeatureOptions defaults;
  ASSERT_EQ(defaults.target_features, 0);
  ASSERT_EQ(defaults.soft_target_features, 1000);
  FeatureReport report;
  const Features fixed = ExtractRootSift(soft, FixedAbsolute());
  const Features after = ExtractRootSift(soft, defaults, cv::Mat(), &report);
  EXPECT_LT(fixed.keypoints.size(), 250u);
  EXPECT_EQ(after.keypoints.size(), 1000u);
  EXPECT_EQ(after.descriptors.rows, 1000);
  // x0.15 around mid-grey: about 0.15 of the scene's spread, then blurred.
  EXPECT_GT(report.grey_spread, 0.05);
  EXPECT_LT(report.grey_spread, 0.15);
  EXPECT_DOUBLE_EQ(report.contrast_scale, report.grey_spread / defaults.full_contrast_spread);
  EXPECT_GE(report.passes, 2);
  EXPECT_LE(report.passes, 3);
  EXPECT_EQ(defaults.TargetFor(soft.size(), report.grey_spread), 1000);
  EXPECT_LT(report.contrast_threshold, defaults.contrast_threshold * report.contrast_scale);
  EXPECT_GE(report.contrast_threshold, defaults.min_contrast_threshold * report.contrast_scale);
}

// Known answer: half the image at grey 100, half at 140 spread 40 / 255 between the
// 1st and 99th percentiles; a mask over one half leaves no spread, and the scale stops
// at its bound (1/20).
TEST(ContrastRelativeFeatures, SpreadAndScaleOfTwoGreyLevels) {
  cv::Mat two(480, 640, CV_8U, cv::Scalar(100));
  two(cv::Rect(320, 0, 320, 480)).setTo(140);
  FeatureOptions options;
  options.target_features = 0;
  FeatureReport report;
  ExtractRootSift(two, options, cv::Mat(), &report);
  EXPECT_DOUBLE_EQ(report.grey_spread, 40.0 / 255.0);
  EXPECT_DOUBLE_EQ(report.contrast_scale, 40.0 / 255.0 / 0.4);
  EXPECT_DOUBLE_EQ(report.contrast_threshold, options.contrast_threshold * 40.0 / 255.0 / 0.4);
  cv::Mat left(two.size(), CV_8U, cv::Scalar(0));
  left(cv::Rect(0, 0, 320, 480)).setTo(255);
  ExtractRootSift(two, options, left, &report);
  EXPECT_EQ(report.grey_spread, 0.0);
  EXPECT_DOUBLE_EQ(report.contrast_scale, 1.0 / 20.0);
  // A colour image's spread is its grey image's; spreads above full_contrast_spread
  // and spread 0 (off) leave the thresholds absolute.
  cv::Mat colour;
  cv::cvtColor(two, colour, cv::COLOR_GRAY2BGR);
  ExtractRootSift(colour, options, cv::Mat(), &report);
  EXPECT_DOUBLE_EQ(report.grey_spread, 40.0 / 255.0);
  EXPECT_EQ(options.ContrastScale(0.5), 1.0);
  options.full_contrast_spread = 0;
  EXPECT_EQ(options.ContrastScale(0.1), 1.0);
  options.full_contrast_spread = 1.2;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("full_contrast_spread"), std::string::npos);
}

// Scaling the thresholds is stretching the image: a low-contrast copy of the scene
// (x0.25 around mid-grey) gives, with its thresholds halved, the keypoints that the copy
// stretched x2 gives with absolute ones. full_contrast_spread is set to twice the copy's
// spread so that the scale is exactly 1/2 and the stretch exact in 8 bits; the doubled
// octave, because octave 0's 8-bit half image would round the two differently.
TEST(ContrastRelativeFeatures, ScaledThresholdsAreAStretchedImage) {
  cv::Mat low;
  TexturedImage(7).convertTo(low, CV_8U, 0.25, 128.0 * 0.75);
  FeatureOptions relative;
  relative.target_features = 0;
  relative.first_octave = -1;
  FeatureReport report;
  ExtractRootSift(low, relative, cv::Mat(), &report);
  relative.full_contrast_spread = 2.0 * report.grey_spread;
  const Features on_low = ExtractRootSift(low, relative, cv::Mat(), &report);
  ASSERT_EQ(report.contrast_scale, 0.5);
  double lo = 0, hi = 0;
  cv::minMaxLoc(low, &lo, &hi);
  ASSERT_GE(2 * lo - 128, 0);  // the stretch stays in 8 bits
  ASSERT_LE(2 * hi - 128, 255);
  cv::Mat stretched;
  low.convertTo(stretched, CV_8U, 2.0, -128.0);
  FeatureOptions absolute = relative;
  absolute.full_contrast_spread = 0;
  const Features on_stretched = ExtractRootSift(stretched, absolute);
  const Features absolute_on_low = ExtractRootSift(low, absolute);
  const double n = static_cast<double>(on_stretched.keypoints.size());
  ASSERT_GT(n, 200);
  // Absolute thresholds lose keypoints of the low-contrast copy.
  EXPECT_LT(static_cast<double>(absolute_on_low.keypoints.size()), 0.9 * n);
  int same = 0;
  for (const cv::KeyPoint& a : on_low.keypoints) {
    for (const cv::KeyPoint& b : on_stretched.keypoints) {
      if (cv::norm(a.pt - b.pt) < 0.01 && std::abs(a.size - b.size) < 0.01) {
        ++same;
        break;
      }
    }
  }
  EXPECT_NEAR(static_cast<double>(on_low.keypoints.size()), n, 0.01 * n);
  EXPECT_GE(same, 0.99 * n);
}

// A mask restricts detection before the keypoint budget, not after it (OpenCV's
// SIFT keeps its strongest nfeatures first): with the high-contrast left 60 % of the
// image masked, a 300-keypoint budget is filled from the soft right part, every
// keypoint in it, and they are the strongest 300 an unlimited masked run finds.
TEST(MaskedFeatures, BudgetGoesToTheAllowedPixels) {
  cv::Mat image = TexturedImage(3);
  const cv::Rect masked(0, 0, 384, 480);
  image(masked).convertTo(image(masked), CV_8U, 2.0, -128.0);
  cv::Mat allowed(image.size(), CV_8U, cv::Scalar(255));
  allowed(masked).setTo(0);
  FeatureOptions options;
  options.max_features = 300;
  for (const int octave : {0, -1}) {
    options.first_octave = octave;
    const Features f = ExtractRootSift(image, options, allowed);
    ASSERT_EQ(f.keypoints.size(), 300u) << "octave " << octave;
    ASSERT_EQ(f.descriptors.rows, 300);
    float weakest = std::numeric_limits<float>::max();
    for (const cv::KeyPoint& kp : f.keypoints) {
      EXPECT_GE(kp.pt.x, 384 - 1.0) << "octave " << octave;
      weakest = std::min(weakest, kp.response);
    }
    FeatureOptions all = options;
    all.max_features = 0;
    const Features every = ExtractRootSift(image, all, allowed);
    ASSERT_GT(every.keypoints.size(), 300u);
    int stronger = 0;
    for (const cv::KeyPoint& kp : every.keypoints) stronger += kp.response > weakest;
    EXPECT_LT(stronger, 300) << "octave " << octave;
  }
}

}  // namespace
}  // namespace dnd
