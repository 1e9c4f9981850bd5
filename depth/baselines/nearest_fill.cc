#include "depth/baselines/nearest_fill.h"

#include <vector>

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

cv::Mat NearestFill(const cv::Mat& sparse_depth) {
  if (sparse_depth.type() != CV_32FC1) throw InputError("NearestFill: depth must be CV_32FC1");
  cv::Mat filled(sparse_depth.size(), CV_32F, cv::Scalar(0));
  if (sparse_depth.empty() || cv::countNonZero(sparse_depth > 0) == 0) return filled;
  // distanceTransform measures the distance to the nearest zero pixel and, with
  // DIST_LABEL_PIXEL, labels each zero pixel uniquely: make the valid pixels the
  // zeros, then map labels back to their depth.
  const cv::Mat empty = (sparse_depth <= 0) / 255;
  cv::Mat distance, labels;
  cv::distanceTransform(empty, distance, labels, cv::DIST_L2, cv::DIST_MASK_5, cv::DIST_LABEL_PIXEL);
  std::vector<float> depth_of_label(static_cast<size_t>(sparse_depth.total()) + 1, 0.f);
  for (int v = 0; v < sparse_depth.rows; ++v) {
    const float* d = sparse_depth.ptr<float>(v);
    const int* l = labels.ptr<int>(v);
    for (int u = 0; u < sparse_depth.cols; ++u)
      if (d[u] > 0) depth_of_label[l[u]] = d[u];
  }
  for (int v = 0; v < sparse_depth.rows; ++v) {
    const float* d = sparse_depth.ptr<float>(v);
    const int* l = labels.ptr<int>(v);
    float* out = filled.ptr<float>(v);
    for (int u = 0; u < sparse_depth.cols; ++u) out[u] = d[u] > 0 ? d[u] : depth_of_label[l[u]];
  }
  return filled;
}

}  // namespace dnd
