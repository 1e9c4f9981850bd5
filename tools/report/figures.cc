#include "tools/report/figures.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/colorize.h"

namespace dnd {

cv::Mat DepthPreview(const cv::Mat& depth, double min_depth, double max_depth) {
  if (depth.empty()) return cv::Mat();  // CaptionedPanel draws an empty panel
  ColorizeOptions options;
  options.min_value = min_depth;
  options.max_value = max_depth;
  return ColorizeDepth(depth, options);
}

cv::Mat ErrorMapPreview(const cv::Mat& pred, const cv::Mat& gt, double max_abs_rel,
                        const cv::Mat& mask) {
  if (gt.empty()) return cv::Mat();
  cv::Mat error(gt.size(), CV_32F, cv::Scalar(0));
  if (!pred.empty() && pred.size() == gt.size()) {
    for (int v = 0; v < gt.rows; ++v) {
      for (int u = 0; u < gt.cols; ++u) {
        const float g = gt.at<float>(v, u), p = pred.at<float>(v, u);
        if (g > 0 && std::isfinite(g) && p > 0 && std::isfinite(p)) {
          // ColorizeDepth shows 0 as invalid; a perfect pixel gets a tiny positive value.
          error.at<float>(v, u) = std::max(1e-6f, std::fabs(p - g) / g);
        }
      }
    }
  }
  ColorizeOptions options;
  options.min_value = 0.0;
  options.max_value = max_abs_rel;
  options.unit = "AbsRel";
  cv::Mat image = ColorizeDepth(error, options);
  if (!mask.empty() && mask.size() == gt.size()) {
    cv::Mat binary;
    if (mask.type() == CV_8U) {
      binary = mask > 0;
    } else {
      cv::Mat m32;
      mask.convertTo(m32, CV_32F);
      binary = m32 > 0;
    }
    std::vector<std::vector<cv::Point>> contours;
    cv::findContours(binary, contours, cv::RETR_EXTERNAL, cv::CHAIN_APPROX_SIMPLE);
    cv::drawContours(image, contours, -1, cv::Scalar(255, 255, 255), 1);
  }
  return image;
}

cv::Mat CaptionedPanel(const cv::Mat& image, const std::string& caption, int height) {
  cv::Mat bgr;
  if (image.empty()) {
    bgr = cv::Mat(height, height * 4 / 3, CV_8UC3, cv::Scalar(60, 60, 60));
  } else if (image.channels() == 1) {
    cv::cvtColor(image, bgr, cv::COLOR_GRAY2BGR);
  } else {
    bgr = image;
  }
  cv::Mat resized;
  const int width = std::max(1, static_cast<int>(std::lround(bgr.cols * double(height) / bgr.rows)));
  cv::resize(bgr, resized, cv::Size(width, height), 0, 0, cv::INTER_AREA);
  cv::rectangle(resized, cv::Rect(0, 0, width, 18), cv::Scalar(0, 0, 0), cv::FILLED);
  cv::putText(resized, caption, cv::Point(4, 13), cv::FONT_HERSHEY_SIMPLEX, 0.42,
              cv::Scalar(255, 255, 255), 1, cv::LINE_AA);
  return resized;
}

AbsRelByDepth::AbsRelByDepth(double min_depth, double max_depth, double bin_width)
    : min_(min_depth), max_(max_depth), width_(std::max(1e-3, bin_width)) {
  const int bins = std::max(1, static_cast<int>(std::ceil((max_ - min_) / width_)));
  sum_.assign(bins, 0.0);
  count_.assign(bins, 0);
}

void AbsRelByDepth::Add(const cv::Mat& gt, const cv::Mat& pred, const cv::Mat& mask) {
  if (gt.empty() || pred.empty() || pred.size() != gt.size()) return;
  cv::Mat keep;
  if (!mask.empty() && mask.size() == gt.size()) {
    cv::Mat m32;
    mask.convertTo(m32, CV_32F);
    keep = m32 > 0;
  }
  for (int v = 0; v < gt.rows; ++v) {
    for (int u = 0; u < gt.cols; ++u) {
      if (!keep.empty() && !keep.at<uint8_t>(v, u)) continue;
      const float g = gt.at<float>(v, u), p = pred.at<float>(v, u);
      if (!(g >= min_ && g <= max_) || !(p > 0) || !std::isfinite(p)) continue;
      const int bin = std::min<int>(sum_.size() - 1, static_cast<int>((g - min_) / width_));
      sum_[bin] += std::fabs(p - g) / g;
      ++count_[bin];
    }
  }
}

std::vector<double> AbsRelByDepth::BinCenters() const {
  std::vector<double> out;
  for (size_t i = 0; i < sum_.size(); ++i)
    if (count_[i] > 0) out.push_back(min_ + (i + 0.5) * width_);
  return out;
}

std::vector<double> AbsRelByDepth::MeanAbsRel() const {
  std::vector<double> out;
  for (size_t i = 0; i < sum_.size(); ++i)
    if (count_[i] > 0) out.push_back(sum_[i] / count_[i]);
  return out;
}

}  // namespace dnd
