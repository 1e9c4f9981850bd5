#include "fusion/prior_fusion.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>

#include "core/error.h"

namespace dnd {

bool PriorFusionOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = "prior fusion: " + m;
    return false;
  };
  if (!(prior_sigma_rel > 0)) return fail("prior_sigma_rel must be > 0");
  if (!(prediction_sigma_rel > 0)) return fail("prediction_sigma_rel must be > 0");
  if (!(influence_radius_px > 0)) return fail("influence_radius_px must be > 0");
  if (min_points_for_scale < 1) return fail("min_points_for_scale must be >= 1");
  if (!(max_relative_disagreement > 0)) return fail("max_relative_disagreement must be > 0");
  return true;
}

std::string PriorFusionResult::Summary() const {
  return fmt::format("prior fusion: scale {:.4f}, {} of {} prior pixels used", scale, prior_inliers, prior_pixels);
}

namespace {
bool Valid(float d) { return d > 0.f && std::isfinite(d); }
}  // namespace

PriorFusionResult FusePriorWithPrediction(const cv::Mat& prior, const cv::Mat& prediction,
                                          const cv::Mat& prediction_confidence, const PriorFusionOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  if (prediction.empty() || prediction.type() != CV_32FC1) throw InputError("prior fusion: prediction must be CV_32FC1");
  if (prior.type() != CV_32FC1 || prior.size() != prediction.size())
    throw InputError("prior fusion: prior must be CV_32FC1 of the prediction's size");
  if (!prediction_confidence.empty() &&
      (prediction_confidence.type() != CV_32FC1 || prediction_confidence.size() != prediction.size()))
    throw InputError("prior fusion: prediction confidence must be CV_32FC1 of the prediction's size");

  PriorFusionResult result;
  const int h = prediction.rows, w = prediction.cols;
  const double log_tol = std::log1p(options.max_relative_disagreement);

  // Log-ratios at prior pixels where the prediction is valid.
  std::vector<double> ratios;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float p = prior.at<float>(y, x), d = prediction.at<float>(y, x);
      if (!Valid(p)) continue;
      ++result.prior_pixels;
      if (Valid(d)) ratios.push_back(std::log(p / d));
    }

  // Step 1: robust global scale. The median over all pairs would be pulled by
  // occluded prior points when the prediction is already close, so take the
  // median first, then re-take it over the inliers of that median.
  double log_scale = 0.0;
  if (options.align_scale && static_cast<int>(ratios.size()) >= options.min_points_for_scale) {
    auto median = [](std::vector<double> v) {
      std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
      return v[v.size() / 2];
    };
    const double m0 = median(ratios);
    std::vector<double> inliers;
    for (double r : ratios)
      if (std::abs(r - m0) <= log_tol) inliers.push_back(r);
    if (static_cast<int>(inliers.size()) >= options.min_points_for_scale) log_scale = median(inliers);
  }
  result.scale = std::exp(log_scale);

  // Step 2: residual field by normalised convolution.
  cv::Mat residual_sum(h, w, CV_32FC1, cv::Scalar(0)), support(h, w, CV_32FC1, cv::Scalar(0));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const float p = prior.at<float>(y, x), d = prediction.at<float>(y, x);
      if (!Valid(p) || !Valid(d)) continue;
      const double r = std::log(p / d) - log_scale;
      if (std::abs(r) > log_tol) continue;
      ++result.prior_inliers;
      residual_sum.at<float>(y, x) = static_cast<float>(r);
      support.at<float>(y, x) = 1.f;
    }
  const double sigma = options.influence_radius_px;
  const int ksize = 2 * static_cast<int>(std::ceil(3 * sigma)) + 1;
  cv::Mat residual_blur, support_blur;
  // Unnormalised Gaussian (peak 1) so that `support` counts nearby prior pixels:
  // a pixel on a prior point gets support >= 1, far from all of them ~0.
  const double peak = 2.0 * M_PI * sigma * sigma;
  cv::GaussianBlur(residual_sum, residual_blur, cv::Size(ksize, ksize), sigma, sigma, cv::BORDER_CONSTANT);
  cv::GaussianBlur(support, support_blur, cv::Size(ksize, ksize), sigma, sigma, cv::BORDER_CONSTANT);
  residual_blur *= peak;
  support_blur *= peak;

  // Step 3: inverse-variance weighting in log-depth. exp(log d + log s + c w) is
  // written d s exp(c w), so that a pixel with no prior near it (w = 0) costs a
  // multiplication instead of a log and an exp (about 5 ms of a 640x480 frame).
  result.depth = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
  result.confidence = cv::Mat(h, w, CV_32FC1, cv::Scalar(0));
  const float scale = static_cast<float>(result.scale);
  const float prior_precision = static_cast<float>(1.0 / (options.prior_sigma_rel * options.prior_sigma_rel));
  const float pred_precision = static_cast<float>(1.0 / (options.prediction_sigma_rel * options.prediction_sigma_rel));
  for (int y = 0; y < h; ++y) {
    const float* pred_row = prediction.ptr<float>(y);
    const float* conf_row = prediction_confidence.empty() ? nullptr : prediction_confidence.ptr<float>(y);
    const float* own_row = support.ptr<float>(y);
    const float* support_row = support_blur.ptr<float>(y);
    const float* residual_row = residual_sum.ptr<float>(y);
    const float* blur_row = residual_blur.ptr<float>(y);
    float* depth_row = result.depth.ptr<float>(y);
    float* confidence_row = result.confidence.ptr<float>(y);
    for (int x = 0; x < w; ++x) {
      const float d = pred_row[x];
      if (!Valid(d)) continue;
      float pp = 0.f, correction = 0.f;
      const float s = support_row[x];
      if (own_row[x] > 0.f) {
        // On a prior pixel its own measurement is what counts, not the blur.
        pp = prior_precision;
        correction = residual_row[x];
      } else if (s > 1e-6f) {
        pp = prior_precision * std::min(1.0f, s);
        correction = blur_row[x] / s;
      }
      float np = pred_precision;
      if (conf_row) np *= std::max(1e-3f, conf_row[x]);
      const float weight = pp / (pp + np);
      depth_row[x] = weight > 0.f ? d * scale * std::exp(correction * weight) : d * scale;
      confidence_row[x] = weight;
    }
  }
  return result;
}

}  // namespace dnd
