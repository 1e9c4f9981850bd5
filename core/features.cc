#include "core/features.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <opencv2/features2d.hpp>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

namespace {
// RootSIFT values lie in [0, 1] after L1 normalisation + sqrt; individual
// components rarely exceed 0.5, so scaling by 512 keeps resolution in uint8.
constexpr float kRootSiftScale = 512.f;
}  // namespace

cv::Mat Features::DescriptorsFloat() const {
  cv::Mat f;
  descriptors.convertTo(f, CV_32F, 1.0 / kRootSiftScale);
  for (int i = 0; i < f.rows; ++i) {
    cv::Mat row = f.row(i);
    const double n = cv::norm(row);
    if (n > 0) row /= n;
  }
  return f;
}

bool FeatureOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = m; return false; };
  if (max_features < 0) return fail("features.max_features must be >= 0");
  if (!(contrast_threshold > 0)) return fail("features.contrast_threshold must be > 0");
  if (!(edge_threshold > 0)) return fail("features.edge_threshold must be > 0");
  if (octave_layers < 1) return fail("features.octave_layers must be >= 1");
  if (first_octave != -1 && first_octave != 0) return fail("features.first_octave must be -1 or 0");
  if (double_below_long_side < 0) return fail("features.double_below_long_side must be >= 0");
  return true;
}

Features ExtractRootSift(const cv::Mat& image, const FeatureOptions& options, const cv::Mat& mask) {
  if (image.empty()) throw InputError("ExtractRootSift: empty image");
  std::string why;
  if (!options.Check(&why)) throw InputError("ExtractRootSift: " + why);
  cv::Mat gray;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else gray = image;
  auto sift = cv::SIFT::create(options.max_features, options.octave_layers, options.contrast_threshold,
                               options.edge_threshold);
  Features features;
  cv::Mat raw;
  if (options.FirstOctaveFor(gray.size()) == 0 && gray.cols >= 2 && gray.rows >= 2) {
    // OpenCV's SIFT doubles its input: give it the image halved (an even crop,
    // exactly 2x, so half-image pixel i covers full pixels 2i and 2i + 1), then map
    // the keypoints back. OpenCV reports a keypoint of the doubled image's pixel x at
    // x / 2, which is 0.25 px right of the input pixel that pixel interpolates
    // (bilinear doubling samples input x / 2 - 0.25); half-image u = i + 0.25 then
    // sits at full 2i + 0.5 + 0.5: full = 2u is unbiased in the OpenCV pixel
    // convention (centre of pixel 0 at 0).
    const cv::Rect even(0, 0, gray.cols & ~1, gray.rows & ~1);
    cv::Mat half, half_mask;
    cv::resize(gray(even), half, cv::Size(even.width / 2, even.height / 2), 0, 0, cv::INTER_AREA);
    if (!mask.empty()) {
      if (mask.size() != gray.size() || mask.type() != CV_8U) throw InputError("ExtractRootSift: mask must be CV_8U at the image size");
      // A half-image pixel is allowed when most of its four full pixels are.
      cv::Mat binary = (mask(even) != 0);
      cv::resize(binary, half_mask, half.size(), 0, 0, cv::INTER_AREA);
      half_mask = half_mask > 127;
    }
    sift->detectAndCompute(half, half_mask, features.keypoints, raw);
    for (cv::KeyPoint& kp : features.keypoints) {
      kp.pt *= 2.f;
      kp.size *= 2.f;
      // OpenCV packs octave (low byte, signed), layer and sub-layer offset.
      const int octave = static_cast<int8_t>(kp.octave & 255) + 1;
      kp.octave = (kp.octave & ~255) | (octave & 255);
    }
  } else {
    sift->detectAndCompute(gray, mask, features.keypoints, raw);
  }
  features.descriptors.create(raw.rows, 128, CV_8U);
  for (int i = 0; i < raw.rows; ++i) {
    const float* src = raw.ptr<float>(i);
    double l1 = 0;
    for (int j = 0; j < 128; ++j) l1 += std::abs(src[j]);
    uint8_t* dst = features.descriptors.ptr<uint8_t>(i);
    for (int j = 0; j < 128; ++j) {
      const float root = l1 > 0 ? std::sqrt(std::abs(src[j]) / static_cast<float>(l1)) : 0.f;
      dst[j] = static_cast<uint8_t>(std::min(255.f, std::round(root * kRootSiftScale)));
    }
  }
  return features;
}

}  // namespace dnd
