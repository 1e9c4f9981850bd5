#include "core/features.h"

#include <algorithm>
#include <cmath>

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

Features ExtractRootSift(const cv::Mat& image, const FeatureOptions& options, const cv::Mat& mask) {
  if (image.empty()) throw InputError("ExtractRootSift: empty image");
  cv::Mat gray;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else gray = image;
  auto sift = cv::SIFT::create(options.max_features, options.octave_layers, options.contrast_threshold,
                               options.edge_threshold);
  Features features;
  cv::Mat raw;
  sift->detectAndCompute(gray, mask, features.keypoints, raw);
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
