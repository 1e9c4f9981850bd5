#include "core/features.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numeric>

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

bool FeatureOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) { if (why) *why = m; return false; };
  if (max_features < 0) return fail("features.max_features must be >= 0");
  if (!(contrast_threshold > 0)) return fail("features.contrast_threshold must be > 0");
  if (!(edge_threshold > 0)) return fail("features.edge_threshold must be > 0");
  if (octave_layers < 1) return fail("features.octave_layers must be >= 1");
  if (first_octave != -1 && first_octave != 0) return fail("features.first_octave must be -1 or 0");
  if (double_below_long_side < 0) return fail("features.double_below_long_side must be >= 0");
  if (target_features < 0) return fail("features.target_features must be >= 0 (0 = off)");
  if (soft_target_features < 0) return fail("features.soft_target_features must be >= 0 (0 = off)");
  if (!(min_contrast_threshold > 0)) return fail("features.min_contrast_threshold must be > 0");
  if (!(full_contrast_spread >= 0 && full_contrast_spread <= 1))
    return fail("features.full_contrast_spread must be in [0, 1] (0 = absolute thresholds)");
  return true;
}

double FeatureOptions::ContrastScale(double spread) const {
  // The bound keeps a flat image's thresholds above zero (OpenCV would then keep every
  // extremum of its noise).
  constexpr double kMinScale = 1.0 / 20.0;
  if (!(full_contrast_spread > 0) || spread >= full_contrast_spread) return 1.0;
  return std::max(kMinScale, spread / full_contrast_spread);
}

int FeatureOptions::TargetFor(const cv::Size& size, double spread) const {
  const bool soft = full_contrast_spread > 0 && spread < full_contrast_spread;
  const int wanted = std::max(target_features, soft ? soft_target_features : 0);
  // The target is for 640x480, scaled by the image's pixel count.
  int target = static_cast<int>(std::lround(wanted * (static_cast<double>(size.area()) / (640.0 * 480.0))));
  if (max_features > 0) target = std::min(target, max_features);
  return target;
}

namespace {

// The strongest `count` keypoints (and their descriptor rows), in their order.
void KeepStrongest(int count, std::vector<cv::KeyPoint>* keypoints, cv::Mat* raw) {
  if (static_cast<int>(keypoints->size()) <= count) return;
  std::vector<int> order(keypoints->size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(),
                   [&](int a, int b) { return (*keypoints)[a].response > (*keypoints)[b].response; });
  order.resize(count);
  std::sort(order.begin(), order.end());
  std::vector<cv::KeyPoint> kept;
  cv::Mat kept_raw(count, raw->cols, raw->type());
  for (int k = 0; k < count; ++k) {
    kept.push_back((*keypoints)[order[k]]);
    raw->row(order[k]).copyTo(kept_raw.row(k));
  }
  *keypoints = std::move(kept);
  *raw = kept_raw;
}

// One SIFT detection + description of `gray` from first octave `octave` (-1 or 0)
// at `contrast_threshold`, keeping the strongest `max_features` (0 = all) that the
// mask allows.
void DetectSift(const cv::Mat& gray, const cv::Mat& mask, int octave, double contrast_threshold, int max_features,
                const FeatureOptions& options, std::vector<cv::KeyPoint>* keypoints, cv::Mat* raw) {
  // OpenCV's SIFT keeps its strongest nfeatures before it applies the mask, so a
  // masked crowd would still take the budget and leave the rest of the image empty
  // (a 300 budget, 60 % of the view masked: 0 keypoints): with a mask it keeps all
  // and the strongest allowed ones are chosen here.
  const bool budget_after_mask = !mask.empty() && max_features > 0;
  auto sift = cv::SIFT::create(budget_after_mask ? 0 : max_features, options.octave_layers, contrast_threshold,
                               options.edge_threshold);
  keypoints->clear();
  if (octave == 0 && gray.cols >= 2 && gray.rows >= 2) {
    // OpenCV's SIFT doubles its input: give it the image halved (an even crop,
    // exactly 2x, so half-image pixel i covers full pixels 2i and 2i + 1), then map
    // the keypoints back. OpenCV reports a keypoint of the doubled image's pixel x at
    // x / 2, which is 0.25 px right of the input pixel that pixel interpolates
    // (bilinear doubling samples input x / 2 - 0.25); half-image u = i + 0.25 then
    // sits at full 2i + 0.5 + 0.5: full = 2u is unbiased in the OpenCV pixel
    // convention (centre of pixel 0 at 0).
    const cv::Rect even(0, 0, gray.cols & ~1, gray.rows & ~1);
    cv::Mat half, half_mask;
    cv::resize(gray(even), half, cv::Size(even.width / 2, even.height / 2), 0, 0, cv::INTER_AREA);
    if (!mask.empty()) {
      // A half-image pixel is allowed when most of its four full pixels are.
      cv::Mat binary = (mask(even) != 0);
      cv::resize(binary, half_mask, half.size(), 0, 0, cv::INTER_AREA);
      half_mask = half_mask > 127;
    }
    sift->detectAndCompute(half, half_mask, *keypoints, *raw);
    for (cv::KeyPoint& kp : *keypoints) {
      kp.pt *= 2.f;
      kp.size *= 2.f;
      // OpenCV packs octave (low byte, signed), layer and sub-layer offset.
      const int kp_octave = static_cast<int8_t>(kp.octave & 255) + 1;
      kp.octave = (kp.octave & ~255) | (kp_octave & 255);
    }
  } else {
    sift->detectAndCompute(gray, mask, *keypoints, *raw);
  }
  if (budget_after_mask) KeepStrongest(max_features, keypoints, raw);
}

// The 1st to 99th percentile of an 8-bit image's grey levels (over `mask` when given),
// as a share of 255; 1 for other depths (their range is not known).
double GreySpread(const cv::Mat& gray, const cv::Mat& mask) {
  if (gray.depth() != CV_8U) return 1.0;
  const int channels[] = {0}, bins[] = {256};
  const float range[] = {0.f, 256.f};
  const float* ranges[] = {range};
  cv::Mat hist;
  cv::calcHist(&gray, 1, channels, mask, hist, 1, bins, ranges);
  const double total = cv::sum(hist)[0];
  if (total <= 0) return 1.0;
  int lo = -1, hi = -1;
  double seen = 0;
  for (int v = 0; v < 256; ++v) {
    seen += hist.at<float>(v);
    if (lo < 0 && seen >= 0.01 * total) lo = v;
    if (hi < 0 && seen >= 0.99 * total) hi = v;
  }
  return (hi - lo) / 255.0;
}

}  // namespace

Features ExtractRootSift(const cv::Mat& image, const FeatureOptions& options, const cv::Mat& mask,
                         FeatureReport* report) {
  if (image.empty()) throw InputError("ExtractRootSift: empty image");
  std::string why;
  if (!options.Check(&why)) throw InputError("ExtractRootSift: " + why);
  cv::Mat gray;
  if (image.channels() == 3) cv::cvtColor(image, gray, cv::COLOR_BGR2GRAY);
  else if (image.channels() == 4) cv::cvtColor(image, gray, cv::COLOR_BGRA2GRAY);
  else gray = image;
  if (!mask.empty() && (mask.size() != gray.size() || mask.type() != CV_8U)) {
    throw InputError("ExtractRootSift: mask must be CV_8U at the image size");
  }
  FeatureReport done;
  done.first_octave = options.FirstOctaveFor(gray.size());
  if (options.full_contrast_spread > 0) done.grey_spread = GreySpread(gray, mask);
  done.contrast_scale = options.ContrastScale(done.grey_spread);
  const double nominal_threshold = options.contrast_threshold * done.contrast_scale;
  const double floor_threshold = options.min_contrast_threshold * done.contrast_scale;
  done.contrast_threshold = nominal_threshold;
  Features features;
  cv::Mat raw;
  DetectSift(gray, mask, done.first_octave, nominal_threshold, options.max_features, options, &features.keypoints,
             &raw);
  done.nominal_count = static_cast<int>(features.keypoints.size());
  const int target = options.TargetFor(gray.size(), done.grey_spread);
  if (target > 0 && done.nominal_count < target && floor_threshold < nominal_threshold) {
    // The threshold lowered until the count reaches the target. OpenCV keeps the
    // strongest `target` keypoints by response (|DoG| at the extremum, what the
    // threshold bounds), i.e. those a threshold lowered just far enough keeps. The
    // first try is at the threshold the first count predicts (on TUM frames, soft
    // or not, the count grows about as 1 / threshold below the default), aimed at
    // 1.5x the target; the floor only when that falls short (a third pass).
    const double predicted = nominal_threshold * std::max(1, done.nominal_count) / (1.5 * target);
    // One more detection, kept when it gives more keypoints than the set so far.
    auto detect_more = [&](int octave, double threshold) {
      std::vector<cv::KeyPoint> kps;
      cv::Mat desc;
      DetectSift(gray, mask, octave, threshold, target, options, &kps, &desc);
      ++done.passes;
      if (kps.size() <= features.keypoints.size()) return;
      float weakest = std::numeric_limits<float>::infinity();
      for (const cv::KeyPoint& kp : kps) weakest = std::min(weakest, kp.response);
      features.keypoints = std::move(kps);
      raw = desc;
      done.first_octave = octave;
      // OpenCV's test is |contrast| * octave_layers >= threshold.
      done.contrast_threshold = std::max(threshold, static_cast<double>(weakest) * options.octave_layers);
    };
    double threshold = std::max(floor_threshold, predicted);
    for (;;) {
      detect_more(done.first_octave, threshold);
      if (static_cast<int>(features.keypoints.size()) >= target || threshold <= floor_threshold) break;
      threshold = floor_threshold;
    }
    // A soft image still short at octave 0's floor has no more extrema there; the
    // doubled octave has finer ones (FeatureOptions::double_soft_images).
    if (options.double_soft_images && done.first_octave == 0 && done.grey_spread < options.full_contrast_spread &&
        static_cast<int>(features.keypoints.size()) < target) {
      detect_more(-1, floor_threshold);
    }
  }
  if (report) *report = done;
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
