#pragma once
// Joint-bilateral fill guided by the RGB image (Kopf et al., "Joint Bilateral
// Upsampling", SIGGRAPH 2007, applied to scattered samples as a normalised
// convolution): every empty pixel p becomes the weighted mean of the prior samples
// q around it, w = exp(-|p-q|^2 / 2 sigma_s^2) * exp(-|I(p)-I(q)|^2 / 2 sigma_r^2),
// so depth does not bleed across colour edges. The support radius adapts to the
// local sample density (a multiple of the distance to the nearest sample), which
// makes the result dense however sparse the prior is.
#include <string>

#include <opencv2/core.hpp>

namespace dnd {

struct JointBilateralOptions {
  double radius_factor = 2.5;   // support radius = max(min_radius, factor * nearest-sample distance + 1)
  double min_radius = 4.0;      // pixels
  double sigma_colour = 12.0;   // mean absolute BGR difference, 0..255 levels
  bool keep_prior = true;       // valid prior pixels keep their value
  int max_samples_per_pixel = 64;   // larger supports are visited with a stride (speed bound)
  bool Check(std::string* why) const;
};

// `sparse_depth`: CV_32F metres, 0 = empty; `image`: CV_8UC3 of the same size (the
// guide). Returns a dense CV_32F map; all zero when the prior has no valid pixel.
// Throws InputError on mismatched sizes or types.
cv::Mat JointBilateralFill(const cv::Mat& sparse_depth, const cv::Mat& image,
                           const JointBilateralOptions& options = {});

}  // namespace dnd
