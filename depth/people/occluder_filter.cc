#include "depth/people/occluder_filter.h"

#include <algorithm>
#include <array>
#include <map>
#include <vector>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "depth/people/internal/mask_ops.h"

namespace dnd {

std::string OccluderMaskSourceToString(OccluderMaskSource source) {
  switch (source) {
    case OccluderMaskSource::kNone: return "none";
    case OccluderMaskSource::kAppearance: return "appearance";
    case OccluderMaskSource::kGt: return "gt";
    case OccluderMaskSource::kDetector: return "detector";
    case OccluderMaskSource::kLearned: return "learned";
  }
  return "unknown";
}

OccluderMaskSource OccluderMaskSourceFromString(const std::string& name) {
  for (auto source : {OccluderMaskSource::kNone, OccluderMaskSource::kAppearance, OccluderMaskSource::kGt,
                      OccluderMaskSource::kDetector, OccluderMaskSource::kLearned})
    if (name == OccluderMaskSourceToString(source)) return source;
  throw InputError("unknown mask source '" + name + "' (expected learned, appearance, gt, detector or none)");
}

bool AppearanceTestOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (patch_radius < 0 || patch_radius > 5) return fail("patch_radius must be in [0, 5] pixels");
  if (!(colour_threshold > 0)) return fail("colour_threshold must be > 0");
  if (vote_window < 1 || vote_window % 2 == 0) return fail("vote_window must be odd and >= 1");
  if (!(vote_fraction > 0 && vote_fraction <= 1)) return fail("vote_fraction must be in (0, 1]");
  if (mask_closing < 0) return fail("mask_closing must be >= 0");
  if (!(min_blob_area >= 0 && min_blob_area <= 1)) return fail("min_blob_area must be in [0, 1] of the image");
  return true;
}

bool OccluderFilterOptions::Check(std::string* why) const {
  if (!appearance.Check(why)) return false;
  if (mask_dilation < 0) {
    if (why) *why = "mask_dilation must be >= 0";
    return false;
  }
  return true;
}

namespace {

void CheckSizes(const SparsePrior& prior, const cv::Mat& image) {
  if (prior.depth.type() != CV_32FC1 || prior.color.type() != CV_8UC3 || prior.color.size() != prior.depth.size())
    throw InputError("occluder filter: the prior needs CV_32F depth and CV_8UC3 colour of one size");
  if (image.type() != CV_8UC3 || image.size() != prior.depth.size())
    throw InputError("occluder filter: the image must be CV_8UC3 of the prior's size");
}

// Per-channel gain query/map, as the median ratio over prior pixels; 1 where
// there are too few.
std::array<double, 3> ColourGain(const SparsePrior& prior, const cv::Mat& image) {
  std::array<std::vector<float>, 3> ratios;
  const int n = cv::countNonZero(prior.depth > 0);
  for (auto& r : ratios) r.reserve(n);
  for (int v = 0; v < image.rows; ++v)
    for (int u = 0; u < image.cols; ++u) {
      if (!(prior.depth.at<float>(v, u) > 0)) continue;
      const cv::Vec3b m = prior.color.at<cv::Vec3b>(v, u), q = image.at<cv::Vec3b>(v, u);
      for (int c = 0; c < 3; ++c) ratios[c].push_back((q[c] + 4.f) / (m[c] + 4.f));
    }
  std::array<double, 3> gain = {1, 1, 1};
  for (int c = 0; c < 3; ++c) {
    if (ratios[c].size() < 20) continue;
    auto mid = ratios[c].begin() + ratios[c].size() / 2;
    std::nth_element(ratios[c].begin(), mid, ratios[c].end());
    gain[c] = std::clamp(static_cast<double>(*mid), 0.25, 4.0);
  }
  return gain;
}

// The per-pixel test on the pixels of `roi`; the colour gain is the whole prior's.
cv::Mat InconsistencyWithin(const SparsePrior& prior, const cv::Mat& image, const AppearanceTestOptions& options,
                            const cv::Rect& roi) {
  const std::array<double, 3> gain =
      options.compensate_gain ? ColourGain(prior, image) : std::array<double, 3>{1, 1, 1};
  const double threshold = 3 * options.colour_threshold;  // summed over channels
  const int r = options.patch_radius;
  cv::Mat inconsistent(image.size(), CV_8U, cv::Scalar(0));
  cv::parallel_for_(cv::Range(roi.y, roi.y + roi.height), [&](const cv::Range& rows) {
    for (int v = rows.start; v < rows.end; ++v)
      for (int u = roi.x; u < roi.x + roi.width; ++u) {
        if (!(prior.depth.at<float>(v, u) > 0)) continue;
        const cv::Vec3b m = prior.color.at<cv::Vec3b>(v, u);
        const double expected[3] = {m[0] * gain[0], m[1] * gain[1], m[2] * gain[2]};
        double best = 1e9;
        for (int y = std::max(0, v - r); y <= std::min(image.rows - 1, v + r); ++y)
          for (int x = std::max(0, u - r); x <= std::min(image.cols - 1, u + r); ++x) {
            const cv::Vec3b q = image.at<cv::Vec3b>(y, x);
            const double diff = std::abs(q[0] - expected[0]) + std::abs(q[1] - expected[1]) + std::abs(q[2] - expected[2]);
            best = std::min(best, diff);
          }
        if (best > threshold) inconsistent.at<uint8_t>(v, u) = 255;
      }
  });
  return inconsistent;
}

// The appearance test followed by the neighbourhood vote, on the pixels of `roi`
// (the whole image by default): CV_8U 255 = remove, 0 outside the roi. `tested`: the
// per-pixel test over the whole image when the caller has it, else empty.
cv::Mat AppearanceRemoval(const SparsePrior& prior, const cv::Mat& image, const AppearanceTestOptions& options,
                          cv::Rect roi = {}, const cv::Mat& tested = {}) {
  const cv::Rect whole(0, 0, image.cols, image.rows);
  roi = roi.area() > 0 ? roi & whole : whole;
  const int half = options.vote_window / 2;
  // The vote reads a window around each pixel: the test runs on a margin around the roi.
  const cv::Rect outer = cv::Rect(roi.x - half, roi.y - half, roi.width + 2 * half, roi.height + 2 * half) & whole;
  const cv::Mat inconsistent = tested.empty() ? InconsistencyWithin(prior, image, options, outer) : tested;
  cv::Mat valid_f, bad_f, valid_count, bad_count;
  cv::Mat(prior.depth(outer) > 0).convertTo(valid_f, CV_32F, 1.0 / 255);
  inconsistent(outer).convertTo(bad_f, CV_32F, 1.0 / 255);
  const cv::Size window(options.vote_window, options.vote_window);
  cv::boxFilter(valid_f, valid_count, CV_32F, window, {-1, -1}, false);
  cv::boxFilter(bad_f, bad_count, CV_32F, window, {-1, -1}, false);
  cv::Mat removal(image.size(), CV_8U, cv::Scalar(0));
  inconsistent(roi).copyTo(removal(roi));
  for (int v = roi.y; v < roi.y + roi.height; ++v)
    for (int u = roi.x; u < roi.x + roi.width; ++u) {
      if (!(prior.depth.at<float>(v, u) > 0)) continue;
      const float n = valid_count.at<float>(v - outer.y, u - outer.x);
      if (n >= options.vote_min_pixels && bad_count.at<float>(v - outer.y, u - outer.x) >= options.vote_fraction * n)
        removal.at<uint8_t>(v, u) = 255;
    }
  return removal;
}

// Removed prior pixels closed into blobs, reported as occluder instances.
cv::Mat BlobsFromRemoval(const cv::Mat& removal, const AppearanceTestOptions& options) {
  cv::Mat closed = removal.clone();
  if (options.mask_closing > 0)
    cv::morphologyEx(removal, closed, cv::MORPH_CLOSE,
                     cv::getStructuringElement(cv::MORPH_ELLIPSE, {options.mask_closing | 1, options.mask_closing | 1}));
  cv::Mat labels, stats, centroids;
  const int n = cv::connectedComponentsWithStats(closed, labels, stats, centroids, 8, CV_32S);
  const int min_blob_pixels = PixelsOfArea(options.min_blob_area, removal.size());
  std::vector<int> new_label(n, 0);
  int next = 1;
  for (int i = 1; i < n; ++i)
    if (stats.at<int>(i, cv::CC_STAT_AREA) >= min_blob_pixels) new_label[i] = next++;
  cv::Mat instances(removal.size(), CV_16U, cv::Scalar(0));
  for (int v = 0; v < labels.rows; ++v)
    for (int u = 0; u < labels.cols; ++u)
      instances.at<uint16_t>(v, u) = static_cast<uint16_t>(new_label[labels.at<int>(v, u)]);
  return instances;
}

}  // namespace

cv::Mat AppearanceInconsistency(const SparsePrior& prior, const cv::Mat& image, const AppearanceTestOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("AppearanceTestOptions: " + why);
  CheckSizes(prior, image);
  return InconsistencyWithin(prior, image, options, cv::Rect(0, 0, image.cols, image.rows));
}

namespace {

// Zeroes the instances (CV_16U) whose prior pixels mostly pass the appearance test
// (`inconsistent`, the per-pixel test over the whole image).
void DropInstancesShowingTheMap(const SparsePrior& prior, const cv::Mat& inconsistent,
                                const PersonVerificationOptions& options, cv::Mat* instances) {
  const int min_pixels = options.min_prior_points;
  std::map<int, std::pair<int, int>> counts;  // id -> (prior pixels, inconsistent ones)
  for (int v = 0; v < instances->rows; ++v)
    for (int u = 0; u < instances->cols; ++u) {
      const int id = instances->at<uint16_t>(v, u);
      if (id == 0 || !(prior.depth.at<float>(v, u) > 0)) continue;
      auto& [pixels, bad] = counts[id];
      ++pixels;
      bad += inconsistent.at<uint8_t>(v, u) != 0;
    }
  for (const auto& [id, count] : counts) {
    const auto [pixels, bad] = count;
    if (pixels >= min_pixels && bad < options.min_inconsistent * pixels) instances->setTo(0, *instances == id);
  }
}

// Grows the instances (CV_16U) step by step into `region` (CV_8U), at most `steps`
// pixels; where two reach one pixel the larger id takes it.
cv::Mat GrowInstancesInto(const cv::Mat& instances, const cv::Mat& region, int steps) {
  const cv::Mat kernel = cv::getStructuringElement(cv::MORPH_RECT, {3, 3});
  cv::Mat grown = instances.clone();
  for (int i = 0; i < steps; ++i) {
    cv::Mat dilated;
    cv::dilate(grown, dilated, kernel);
    const cv::Mat reached = (grown == 0) & region & (dilated > 0);
    if (cv::countNonZero(reached) == 0) break;
    dilated.copyTo(grown, reached);
  }
  return grown;
}

// The learned instances grown through the map's disagreement with the image
// (MaskGrowthOptions): returns the pixels reached, and labels the confident ones
// into `instances`. `tested`: the per-pixel appearance test over the whole image, or
// empty (then it runs near the instances alone).
cv::Mat GrowThroughInconsistentMap(const SparsePrior& prior, const cv::Mat& image, const cv::Mat& probability,
                                   const AppearanceTestOptions& appearance, const MaskGrowthOptions& growth,
                                   const cv::Mat& tested, cv::Mat* instances) {
  if (probability.type() != CV_32FC1 || probability.size() != image.size())
    throw InputError("occluder filter: the person probabilities must be CV_32F of the image's size");
  // Only the pixels within reach of an instance matter: the test runs there alone.
  const cv::Rect box = cv::boundingRect(*instances > 0);
  const int reach = growth.pixels + 1, margin = reach + growth.bridge_pixels;
  const cv::Rect whole(0, 0, image.cols, image.rows);
  const cv::Rect grow_roi = cv::Rect(box.x - reach, box.y - reach, box.width + 2 * reach, box.height + 2 * reach) & whole;
  const cv::Rect test_roi =
      cv::Rect(box.x - margin, box.y - margin, box.width + 2 * margin, box.height + 2 * margin) & whole;
  const cv::Mat region =
      DilateDisc(AppearanceRemoval(prior, image, appearance, test_roi, tested), growth.bridge_pixels)(grow_roi);
  cv::Mat reached(image.size(), CV_8U, cv::Scalar(0));
  cv::Mat(GrowInstancesInto((*instances)(grow_roi), region, growth.pixels) > 0).copyTo(reached(grow_roi));
  const cv::Mat confident = region & (probability(grow_roi) > growth.label_probability);
  GrowInstancesInto((*instances)(grow_roi), confident, growth.pixels).copyTo((*instances)(grow_roi));
  return reached;
}

// kLearned: the given instances verified and grown against the map; returns the
// prior pixels to remove.
cv::Mat LearnedRemoval(const SparsePrior& prior, const cv::Mat& image, const cv::Mat& probability,
                       const OccluderFilterOptions& options, const PeopleOptions& people, cv::Mat inconsistent,
                       cv::Mat* instances) {
  if (people.verification.min_inconsistent > 0) {
    if (inconsistent.empty())
      inconsistent = InconsistencyWithin(prior, image, options.appearance, cv::Rect(0, 0, image.cols, image.rows));
    DropInstancesShowingTheMap(prior, inconsistent, people.verification, instances);
  }
  if (people.growth.pixels <= 0 || probability.empty() || cv::countNonZero(*instances) == 0)
    return DilateDisc(*instances > 0, options.mask_dilation);
  const cv::Mat reached =
      GrowThroughInconsistentMap(prior, image, probability, options.appearance, people.growth, inconsistent, instances);
  return DilateDisc(*instances > 0, options.mask_dilation) | reached;
}

}  // namespace

OccluderFilterResult FilterOccluders(const SparsePrior& prior, const cv::Mat& image, const cv::Mat& given_mask,
                                     const OccluderFilterOptions& options, const cv::Mat& person_probability,
                                     const PeopleOptions& people, const cv::Mat& inconsistent) {
  std::string why;
  if (!options.Check(&why)) throw InputError("OccluderFilterOptions: " + why);
  if (!people.Check(&why)) throw InputError("occluder filter: " + why);
  CheckSizes(prior, image);
  const cv::Size size = image.size();
  if (!inconsistent.empty() && (inconsistent.type() != CV_8UC1 || inconsistent.size() != size))
    throw InputError("occluder filter: the appearance test must be CV_8U of the image's size");
  OccluderFilterResult result;
  result.prior_pixels = cv::countNonZero(prior.depth > 0);
  cv::Mat removal(size, CV_8U, cv::Scalar(0));
  switch (options.source) {
    case OccluderMaskSource::kNone: break;
    case OccluderMaskSource::kAppearance:
      removal = AppearanceRemoval(prior, image, options.appearance);
      result.person_mask = BlobsFromRemoval(removal, options.appearance);
      // Points inside an occluder blob go too: clothing matches the background by
      // chance in places, and such islands are enclosed by inconsistent points.
      removal |= result.person_mask > 0;
      break;
    case OccluderMaskSource::kGt:
      removal = DilateDisc(ToBinary(given_mask, size), options.mask_dilation);
      result.person_mask = ToInstances(given_mask, size);
      break;
    case OccluderMaskSource::kLearned:
      result.person_mask = ToInstances(given_mask, size);
      removal = LearnedRemoval(prior, image, person_probability, options, people, inconsistent, &result.person_mask);
      break;
    case OccluderMaskSource::kDetector: {
      const cv::Mat box = DilateDisc(ToBinary(given_mask, size), options.mask_dilation);
      if (options.detector_mode == DetectorMaskMode::kBox) removal = box;
      else removal = AppearanceRemoval(prior, image, options.appearance) & box;
      result.person_mask = ToInstances(given_mask, size);
      break;
    }
  }
  removal &= (prior.depth > 0);
  result.depth = prior.depth.clone();
  result.depth.setTo(0, removal);
  result.removed = removal;
  result.removed_pixels = cv::countNonZero(removal);
  return result;
}

}  // namespace dnd
