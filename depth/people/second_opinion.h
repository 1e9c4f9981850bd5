#pragma once
// A second segmenter's people, admitted only where the map confirms them.
//
// A venue's own segmenter (fine-tuned by dnd map on its recording's mover masks)
// knows the venue's people as its mapping camera saw them; queried from another
// height or distance it misses people, or parts of them, that the shipped
// segmenter (trained on many query-like views) finds. The shipped one in turn
// marks furniture as people in a real room. Where the two disagree, the map
// decides: a person hides the map behind it, so the map's colours disagree with
// the image over the person's pixels, while furniture shows the mapped surface
// itself. A second-opinion instance's pixels that the first mask lacks are added
// when their prior pixels fail the appearance test at least `min_lift` times as
// often as the frame's prior pixels outside the first mask (docs/mapping.md,
// "A second opinion confirmed by the map").
#include <string>

#include <opencv2/core.hpp>

#include "depth/people/person_segmenter.h"
#include "depth/reproject_map.h"

namespace dnd {

struct SecondOpinionOptions {
  // The second segmenter: a .pt; "auto" = the shipped segmenter when the first
  // segmenter is another model (a venue's own), else none; "none" or empty = none.
  std::string model_path = "auto";
  // Inconsistent share of the proposal's new prior pixels over InconsistentShareOutside:
  // 10, because real frames' colours disagree with their maps on 8-40 % of the pixels
  // (TUM fr1, Bonn), and furniture that the shipped segmenter calls people reaches 4-10x that.
  double min_lift = 10.0;
  double min_inconsistent = 0.3;  // and at least this share inside
  int min_prior_pixels = 30;      // prior pixels the proposal adds; fewer: not judged (not added)
  // Ask the second segmenter only on frames where the map could confirm a person:
  // where min_lift times the outside share exceeds 1, no proposal can pass, and the
  // second segmenter's time is saved (real frames, whose colours differ from the
  // map's more than synthetic ones, mostly). It then runs after localisation; off:
  // on every frame, beside localisation.
  bool only_when_decidable = true;
  bool Check(std::string* why) const;
};

struct SecondOpinionStats {
  bool asked = false;          // the second segmenter ran on this frame
  int proposals = 0;   // second-opinion instances that add pixels to the first mask
  int confirmed = 0;   // of those, admitted by the map
  int added_pixels = 0;
  double outside_share = 0;  // InconsistentShareOutside
};

// The share of the prior pixels farther than 2 px from the first mask (CV_16U, may be
// empty) that fail the appearance test (`inconsistent`, CV_8U): the frame's own rate
// of disagreement between map and image where the first segmenter saw nobody. A
// person it missed counts in it too, so a missed person who holds more than about a
// tenth of the frame's prior is not confirmed (the cautious side: the first mask
// stays as it was). Leaving each proposal's own pixels out of it gave the same
// numbers (docs/mapping.md) and would need the second segmenter on every frame.
double InconsistentShareOutside(const SparsePrior& prior, const cv::Mat& inconsistent, const cv::Mat& first_instances);
// Whether a proposal could pass at this outside share (its own share is at most 1).
bool SecondOpinionCanConfirm(double outside_share, const SecondOpinionOptions& options);

// The first segmenter's people (`instances` CV_16U, `probability` and `head_width`
// CV_32F, the latter two possibly empty) with the confirmed pixels of the second's
// (`second`, its `second_instances` CV_16U) added in place: added pixels join the
// first-mask instance they overlap most, else a new instance; their probability and
// head width are the second's. `inconsistent`: AppearanceInconsistency of `prior`;
// `outside_share`: InconsistentShareOutside(prior, inconsistent, *instances), which the
// caller has already computed to decide whether to ask the second segmenter.
// Returns the number of instances confirmed. Throws InputError on size mismatch.
int AddConfirmedPeople(const SparsePrior& prior, const cv::Mat& inconsistent, double outside_share,
                       const PersonProbabilities& second,
                       const cv::Mat& second_instances, const SecondOpinionOptions& options, cv::Mat* instances,
                       cv::Mat* probability, cv::Mat* head_width, SecondOpinionStats* stats = nullptr);

}  // namespace dnd
