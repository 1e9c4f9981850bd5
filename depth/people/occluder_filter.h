#pragma once
// Occluders at query time (DESIGN.md §6, "Person masks"). People stand in front of
// the mapped background, so their pixels receive background map points; those
// points must go before completion (the DnD paper removes points inside Mask R-CNN
// masks). Sources of the occluder mask:
//   appearance  (default) a map point whose colour disagrees with the query pixel it
//               lands on is occluded (by a person or a change in the venue). The
//               test tolerates a global gain between map and query (per-channel
//               median ratio) and small misalignment (best match in a patch); a
//               point whose neighbourhood is mostly inconsistent goes too, because
//               clothing can match the background by chance.
//   learned     the person segmenter's instances (depth/people/person_segmenter.h),
//               computed by the caller from the image and handled like gt, then
//               verified and grown against the map (PeopleOptions::verification,
//               PeopleOptions::growth).
//   gt          given instance masks (evaluation, ablations): points inside go.
//   detector    person boxes from a detector (depth/people/person_detector.h), turned into
//               a mask: the whole box, or box ∩ appearance-inconsistent points.
//   none        nothing is removed.
// The result also carries the occluder mask as instances, for completion methods
// that model people (ground contact).
#include <string>

#include <opencv2/core.hpp>

#include "depth/people/people_options.h"
#include "depth/reproject_map.h"

namespace dnd {

enum class OccluderMaskSource { kNone, kAppearance, kGt, kDetector, kLearned };
std::string OccluderMaskSourceToString(OccluderMaskSource source);   // "none", "appearance", "gt", "detector", "learned"
OccluderMaskSource OccluderMaskSourceFromString(const std::string& name);  // throws InputError

enum class DetectorMaskMode { kBox, kBoxAndInconsistent };

struct AppearanceTestOptions {
  int patch_radius = 1;             // pixels; the best match within (2r+1)^2 around the pixel counts
  double colour_threshold = 40.0;   // mean absolute BGR difference (0..255) above which a point is inconsistent
  bool compensate_gain = true;      // divide out a per-channel global gain between map and query colours
  int vote_window = 15;             // pixels (odd); neighbourhood for the majority vote
  double vote_fraction = 0.5;       // inconsistent share of the neighbourhood's prior pixels that removes a pixel
  int vote_min_pixels = 9;          // fewer prior pixels in the window: no vote
  int mask_closing = 15;            // pixels; inconsistent pixels are closed into occluder blobs
  // Smaller blobs (a fraction of the image's area; 150 px at 320 x 240) are not
  // reported as occluders; 0 = every blob.
  double min_blob_area = 150 / kReferenceImageArea;
  bool Check(std::string* why) const;
};

struct OccluderFilterOptions {
  OccluderMaskSource source = OccluderMaskSource::kAppearance;
  AppearanceTestOptions appearance;
  int mask_dilation = 2;            // pixels; given masks grow by this (splats straddle the edge)
  DetectorMaskMode detector_mode = DetectorMaskMode::kBox;
  bool Check(std::string* why) const;
};

struct OccluderFilterResult {
  cv::Mat depth;        // CV_32F metres: the prior without occluded points
  cv::Mat removed;      // CV_8U 255 where a prior pixel was removed
  cv::Mat person_mask;  // CV_16U occluder instances (0 = none); empty for kNone
  int prior_pixels = 0;    // valid prior pixels before filtering
  int removed_pixels = 0;
};

// Per-pixel appearance consistency of the prior: CV_8U 255 where a prior pixel's
// map colour disagrees with the query image (before the neighbourhood vote).
cv::Mat AppearanceInconsistency(const SparsePrior& prior, const cv::Mat& image,
                                const AppearanceTestOptions& options = {});

// `image`: CV_8UC3 BGR of the prior's size. `given_mask`: for kGt, kLearned and kDetector, a
// CV_16U instance mask or CV_8U (non-zero = occluder) of the same size; ignored
// otherwise (an empty one removes nothing). `person_probability`: kLearned only, the
// segmenter's CV_32F probabilities of the same size, for mask growth (empty = no
// growth). `people`: kLearned's verification and growth. `inconsistent`: the
// caller's AppearanceInconsistency(prior, image, options.appearance) when it has one
// (the second opinion's), which kLearned's tests then reuse; empty = computed here
// where needed. Throws InputError on size or type mismatch.
OccluderFilterResult FilterOccluders(const SparsePrior& prior, const cv::Mat& image,
                                     const cv::Mat& given_mask, const OccluderFilterOptions& options = {},
                                     const cv::Mat& person_probability = {}, const PeopleOptions& people = {},
                                     const cv::Mat& inconsistent = {});

}  // namespace dnd
