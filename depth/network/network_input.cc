#include "depth/network/network_input.h"

#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

cv::Mat ResizeSparseDepth(const cv::Mat& depth, const cv::Size& size) {
  if (depth.type() != CV_32F) throw InputError("sparse depth must be CV_32F");
  cv::Mat out(size, CV_32F, cv::Scalar(0));
  if (depth.size() == size) return depth.clone();
  const double sx = double(size.width) / depth.cols, sy = double(size.height) / depth.rows;
  for (int y = 0; y < depth.rows; ++y) {
    const float* row = depth.ptr<float>(y);
    // Pixel centres: source centre (x + 0.5) / src_w lands in target cell floor(.).
    const int ty = std::min(size.height - 1, int((y + 0.5) * sy));
    float* out_row = out.ptr<float>(ty);
    for (int x = 0; x < depth.cols; ++x) {
      const float d = row[x];
      if (!(d > 0)) continue;
      const int tx = std::min(size.width - 1, int((x + 0.5) * sx));
      float& o = out_row[tx];
      if (o == 0 || d < o) o = d;
    }
  }
  return out;
}

cv::Mat ResizeInstanceMask(const cv::Mat& mask, const cv::Size& size) {
  cv::Mat out;
  if (mask.empty()) return cv::Mat(size, CV_16U, cv::Scalar(0));
  cv::resize(mask, out, size, 0, 0, cv::INTER_NEAREST);
  return out;
}

cv::Mat NetworkImage(const cv::Mat& bgr, const cv::Size& size) {
  if (bgr.empty() || bgr.type() != CV_8UC3) throw InputError("network input image must be 8-bit BGR");
  cv::Mat resized, rgb, out;
  if (bgr.size() == size)
    resized = bgr;
  else
    cv::resize(bgr, resized, size, 0, 0, cv::INTER_AREA);
  cv::cvtColor(resized, rgb, cv::COLOR_BGR2RGB);
  rgb.convertTo(out, CV_32FC3, 1.0 / 255.0);
  return out;
}

void RemovePriorInsideMask(cv::Mat* depth, const cv::Mat& mask) {
  if (mask.empty()) return;
  if (mask.size() != depth->size()) throw InputError("person mask and depth differ in size");
  cv::Mat m;
  if (mask.type() == CV_8U)
    m = mask;
  else
    m = mask != 0;
  depth->setTo(0, m);
}

}  // namespace dnd
