#include "core/colorize.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

namespace dnd {
namespace {

double Percentile(std::vector<float>& values, double q) {
  if (values.empty()) return 0.0;
  const size_t k = std::min(values.size() - 1, static_cast<size_t>(q * (values.size() - 1)));
  std::nth_element(values.begin(), values.begin() + k, values.end());
  return values[k];
}

}  // namespace

cv::Mat ColorizeDepth(const cv::Mat& depth, const ColorizeOptions& options) {
  // cv::applyColorMap divides by the image size: an empty map has no preview.
  if (depth.empty()) return cv::Mat();
  cv::Mat d;
  depth.convertTo(d, CV_32F);
  std::vector<float> valid;
  valid.reserve(d.total());
  for (int y = 0; y < d.rows; ++y) {
    const float* row = d.ptr<float>(y);
    for (int x = 0; x < d.cols; ++x)
      if (row[x] > 0.f && std::isfinite(row[x])) valid.push_back(row[x]);
  }
  double lo = options.min_value, hi = options.max_value;
  if (lo < 0) lo = Percentile(valid, 0.02);
  if (hi < 0) hi = Percentile(valid, 0.98);
  if (hi <= lo) hi = lo + 1e-3;

  cv::Mat gray(d.size(), CV_8UC1);
  cv::Mat invalid(d.size(), CV_8UC1, cv::Scalar(0));
  for (int y = 0; y < d.rows; ++y) {
    const float* row = d.ptr<float>(y);
    uint8_t* g = gray.ptr<uint8_t>(y);
    uint8_t* inv = invalid.ptr<uint8_t>(y);
    for (int x = 0; x < d.cols; ++x) {
      if (!(row[x] > 0.f) || !std::isfinite(row[x])) {
        g[x] = 0;
        inv[x] = 255;
        continue;
      }
      const double t = std::clamp((row[x] - lo) / (hi - lo), 0.0, 1.0);
      g[x] = static_cast<uint8_t>(std::lround(t * 255.0));
    }
  }
  const int cv_map = options.colormap == Colormap::kTurbo ? cv::COLORMAP_TURBO : cv::COLORMAP_JET;
  cv::Mat color;
  cv::applyColorMap(gray, color, cv_map);
  color.setTo(cv::Scalar(0, 0, 0), invalid);
  if (!options.legend) return color;

  // Colour bar with min / max labels under the image.
  const int bar_h = std::max(14, d.rows / 16);
  cv::Mat ramp(1, color.cols, CV_8UC1);
  for (int x = 0; x < color.cols; ++x) ramp.at<uint8_t>(0, x) = static_cast<uint8_t>(255 * x / std::max(1, color.cols - 1));
  cv::Mat ramp_color;
  cv::applyColorMap(ramp, ramp_color, cv_map);
  cv::Mat bar;
  cv::resize(ramp_color, bar, cv::Size(color.cols, bar_h), 0, 0, cv::INTER_NEAREST);
  cv::Mat labels(bar_h + 4, color.cols, CV_8UC3, cv::Scalar(255, 255, 255));
  const double font = std::max(0.3, bar_h / 30.0);
  const std::string lo_text = fmt::format("{:.2f} {}", lo, options.unit);
  const std::string hi_text = fmt::format("{:.2f} {}", hi, options.unit);
  int baseline = 0;
  const cv::Size hi_size = cv::getTextSize(hi_text, cv::FONT_HERSHEY_SIMPLEX, font, 1, &baseline);
  cv::putText(labels, lo_text, {2, bar_h}, cv::FONT_HERSHEY_SIMPLEX, font, cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::putText(labels, hi_text, {color.cols - hi_size.width - 2, bar_h}, cv::FONT_HERSHEY_SIMPLEX, font,
              cv::Scalar(0, 0, 0), 1, cv::LINE_AA);
  cv::Mat out;
  cv::vconcat(std::vector<cv::Mat>{color, bar, labels}, out);
  return out;
}

}  // namespace dnd
