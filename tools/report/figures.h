#pragma once
// Per-frame pictures and plot data for the report: depth previews on a shared
// colour scale, error maps, and AbsRel binned by GT depth.
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace dnd {

// Colourised depth (core ColorizeDepth, turbo, legend) on a fixed [min, max] range so
// that the prior, the prediction and GT of a frame are comparable. Invalid = black.
// An empty depth gives an empty picture.
cv::Mat DepthPreview(const cv::Mat& depth, double min_depth, double max_depth);

// |pred - gt| / gt per pixel, colourised on [0, max_abs_rel]; pixels without GT or
// without a prediction are black. `mask` (optional) outlines the person pixels in white.
cv::Mat ErrorMapPreview(const cv::Mat& pred, const cv::Mat& gt, double max_abs_rel = 0.5,
                        const cv::Mat& mask = cv::Mat());

// Resizes to `height` rows keeping the aspect ratio, and writes a caption on top.
cv::Mat CaptionedPanel(const cv::Mat& image, const std::string& caption, int height = 180);

// Mean AbsRel per GT depth bin, pooled over frames (the report's "error vs depth").
class AbsRelByDepth {
 public:
  AbsRelByDepth(double min_depth, double max_depth, double bin_width);
  // Adds the pixels where gt in [min, max] and pred > 0. `mask` (optional, non-zero =
  // keep) restricts them (F: person pixels).
  void Add(const cv::Mat& gt, const cv::Mat& pred, const cv::Mat& mask = cv::Mat());
  std::vector<double> BinCenters() const;   // metres, bins with at least one pixel only
  std::vector<double> MeanAbsRel() const;   // same bins

 private:
  double min_, max_, width_;
  std::vector<double> sum_;
  std::vector<long long> count_;
};

}  // namespace dnd
