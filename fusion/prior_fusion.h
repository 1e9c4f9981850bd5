#pragma once
// Confidence-weighted fusion of a sparse metric depth prior (the map projected at
// the pose) with a dense predicted depth (a network or a classical completion).
// Works in log-depth, where errors are relative:
//  1. optional global scale: the median of log(prior / prediction) over prior
//     pixels that agree with the prediction within max_relative_disagreement
//     (robust to a few occluded prior points) is applied to the prediction;
//  2. the remaining log-residuals at inlier prior pixels are spread by normalised
//     convolution with a Gaussian of sigma influence_radius_px (Knutsson &
//     Westin, "Normalized and differential convolution", CVPR 1993), giving a
//     residual field and its support;
//  3. per pixel, inverse-variance weighting of the prediction (variance from
//     prediction_sigma_rel, or scaled by 1 / confidence) and the spread prior
//     (variance prior_sigma_rel^2 / support).
// Depth maps are CV_32FC1 metres, z-depth, 0 = invalid. Knows nothing of networks.
#include <string>

#include <opencv2/core.hpp>

namespace dnd {

struct PriorFusionOptions {
  double prior_sigma_rel = 0.02;       // relative std. dev. of a prior depth
  double prediction_sigma_rel = 0.15;  // relative std. dev. of the prediction at confidence 1
  double influence_radius_px = 6.0;    // Gaussian sigma for spreading the prior, pixels
  bool align_scale = true;             // step 1 on/off
  int min_points_for_scale = 20;       // fewer inlier prior pixels -> scale stays 1
  // Prior pixels with |log(prior / scaled prediction)| > log(1 + this) are treated
  // as outliers (occluded or stale map) and ignored in steps 1-3.
  double max_relative_disagreement = 0.3;

  bool Check(std::string* why) const;
};

struct PriorFusionResult {
  cv::Mat depth;        // CV_32FC1 fused depth; 0 where the prediction is invalid
  cv::Mat confidence;   // CV_32FC1 in [0, 1]: the prior's share of the weight per pixel
  double scale = 1.0;   // applied to the prediction in step 1
  int prior_pixels = 0;           // valid prior pixels
  int prior_inliers = 0;          // used
  std::string Summary() const;    // one line
};

// `prior` and `prediction` must have the same size (CV_32FC1). `prediction_confidence`
// is optional (empty = 1 everywhere; CV_32FC1 in (0, 1]). Throws InputError on size
// or type mismatch, or when options fail Check().
PriorFusionResult FusePriorWithPrediction(const cv::Mat& prior, const cv::Mat& prediction,
                                          const cv::Mat& prediction_confidence,
                                          const PriorFusionOptions& options);

}  // namespace dnd
