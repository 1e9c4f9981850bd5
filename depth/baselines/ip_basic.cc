#include "depth/baselines/ip_basic.h"

#include <algorithm>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "depth/baselines/nearest_fill.h"

namespace dnd {

bool IpBasicOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(max_depth > 0.2)) return fail("max_depth must be > 0.2 m");
  for (int size : {dilation_size, closing_size, small_fill_size, large_fill_size})
    if (size < 1 || size % 2 == 0) return fail("kernel sizes must be odd and >= 1");
  if (median_size != 0 && median_size != 3 && median_size != 5)
    return fail("median_size must be 0, 3 or 5");
  if (max_large_fill_iterations < 1) return fail("max_large_fill_iterations must be >= 1");
  if (!(bilateral_sigma_depth > 0) || !(bilateral_sigma_space > 0))
    return fail("bilateral sigmas must be > 0");
  return true;
}

namespace {

constexpr float kEmpty = 0.1f;  // the paper's threshold for "no value" in the inverted map

cv::Mat Kernel(IpBasicKernel kind, int size) {
  cv::Mat kernel(size, size, CV_8U, cv::Scalar(0));
  const int c = size / 2;
  for (int y = 0; y < size; ++y)
    for (int x = 0; x < size; ++x) {
      const int dx = std::abs(x - c), dy = std::abs(y - c);
      bool on = true;
      if (kind == IpBasicKernel::kCross) on = dx == 0 || dy == 0;
      if (kind == IpBasicKernel::kDiamond) on = dx + dy <= c;
      kernel.at<uint8_t>(y, x) = on ? 1 : 0;
    }
  return kernel;
}

cv::Mat Full(int size) { return cv::Mat::ones(size, size, CV_8U); }

// Empty pixels take the dilated value; filled ones stay.
void FillEmptyWithDilation(cv::Mat& inverted, int size) {
  cv::Mat dilated;
  cv::dilate(inverted, dilated, Full(size));
  dilated.copyTo(inverted, inverted < kEmpty);
}

}  // namespace

cv::Mat IpBasicComplete(const cv::Mat& sparse_depth, const IpBasicOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("IpBasicOptions: " + why);
  if (sparse_depth.type() != CV_32FC1) throw InputError("IpBasicComplete: depth must be CV_32FC1");
  if (sparse_depth.empty() || cv::countNonZero(sparse_depth > 0) == 0)
    return cv::Mat(sparse_depth.size(), CV_32F, cv::Scalar(0));

  const float max_depth = static_cast<float>(options.max_depth);
  // Invert: near points become large values, so dilation favours them (occlusion).
  cv::Mat inverted(sparse_depth.size(), CV_32F, cv::Scalar(0));
  for (int v = 0; v < sparse_depth.rows; ++v) {
    const float* d = sparse_depth.ptr<float>(v);
    float* out = inverted.ptr<float>(v);
    for (int u = 0; u < sparse_depth.cols; ++u)
      if (d[u] > 0) out[u] = max_depth - std::min(d[u], max_depth - 2 * kEmpty);
  }

  cv::dilate(inverted, inverted, Kernel(options.dilation_kernel, options.dilation_size));
  cv::morphologyEx(inverted, inverted, cv::MORPH_CLOSE, Full(options.closing_size));
  FillEmptyWithDilation(inverted, options.small_fill_size);

  if (options.extrapolate_columns) {
    for (int u = 0; u < inverted.cols; ++u) {
      int top = 0;
      while (top < inverted.rows && inverted.at<float>(top, u) < kEmpty) ++top;
      if (top == inverted.rows) continue;
      const float value = inverted.at<float>(top, u);
      for (int v = 0; v < top; ++v) inverted.at<float>(v, u) = value;
    }
  }

  for (int i = 0; i < options.max_large_fill_iterations; ++i) {
    if (cv::countNonZero(inverted < kEmpty) == 0) break;
    FillEmptyWithDilation(inverted, options.large_fill_size);
  }
  if (cv::countNonZero(inverted < kEmpty) > 0) {
    cv::Mat holes = inverted.clone();
    holes.setTo(0, inverted < kEmpty);
    inverted = NearestFill(holes);
  }

  if (options.median_size > 0) cv::medianBlur(inverted, inverted, options.median_size);
  if (options.bilateral_blur) {
    cv::Mat blurred;
    cv::bilateralFilter(inverted, blurred, 5, options.bilateral_sigma_depth, options.bilateral_sigma_space);
    inverted = blurred;
  }

  cv::Mat dense(inverted.size(), CV_32F);
  for (int v = 0; v < inverted.rows; ++v) {
    const float* in = inverted.ptr<float>(v);
    float* out = dense.ptr<float>(v);
    // The blurs never produce values below the smallest inverted input, so every
    // pixel maps back to a depth in (0, max_depth].
    for (int u = 0; u < inverted.cols; ++u) out[u] = std::max(max_depth - in[u], 1e-3f);
  }
  return dense;
}

}  // namespace dnd
