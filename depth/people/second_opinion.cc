#include "depth/people/second_opinion.h"

#include <algorithm>
#include <map>
#include <vector>

#include "core/error.h"
#include "depth/people/internal/mask_ops.h"

namespace dnd {

bool SecondOpinionOptions::Check(std::string* why) const {
  if (!(min_lift >= 1) || !(min_inconsistent >= 0 && min_inconsistent <= 1) || min_prior_pixels < 1) {
    if (why) *why = "second opinion: min_lift must be >= 1, min_inconsistent in [0, 1], min_prior_pixels >= 1";
    return false;
  }
  return true;
}

namespace {

struct Proposal {
  int pixels = 0;        // pixels the first mask lacks
  int prior_pixels = 0;  // of those, with a prior point
  int inconsistent = 0;  // of those, failing the appearance test
  std::map<int, int> overlap;  // first-mask instance -> pixels shared
};

}  // namespace

double InconsistentShareOutside(const SparsePrior& prior, const cv::Mat& inconsistent, const cv::Mat& first_instances) {
  if (inconsistent.size() != prior.depth.size() || (!first_instances.empty() && first_instances.size() != prior.depth.size()))
    throw InputError("second opinion: the inconsistency and the first mask must be of the prior's size");
  cv::Mat outside = prior.depth > 0;
  if (!first_instances.empty()) outside &= ~DilateDisc(first_instances > 0, 2);
  const int n = cv::countNonZero(outside);
  return n > 0 ? static_cast<double>(cv::countNonZero(outside & (inconsistent > 0))) / n : 0.0;
}

bool SecondOpinionCanConfirm(double outside_share, const SecondOpinionOptions& options) {
  return options.min_lift * outside_share <= 1.0;
}

int AddConfirmedPeople(const SparsePrior& prior, const cv::Mat& inconsistent, double outside_share,
                       const PersonProbabilities& second,
                       const cv::Mat& second_instances, const SecondOpinionOptions& options, cv::Mat* instances,
                       cv::Mat* probability, cv::Mat* head_width, SecondOpinionStats* stats) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  const cv::Size size = prior.depth.size();
  if (instances->size() != size || instances->type() != CV_16UC1 || second_instances.size() != size ||
      second_instances.type() != CV_16UC1 || inconsistent.size() != size || inconsistent.type() != CV_8UC1 ||
      second.person.size() != size)
    throw InputError("second opinion: masks, probabilities and the prior must be of one size (CV_16U instances)");
  // A second-opinion edge along a first-mask edge is the same person: only what
  // lies beyond a 2 px margin counts as new.
  const cv::Mat first_near = DilateDisc(*instances > 0, 2);
  std::map<int, Proposal> proposals;
  for (int v = 0; v < size.height; ++v)
    for (int u = 0; u < size.width; ++u) {
      const int s = second_instances.at<uint16_t>(v, u);
      if (s == 0) continue;
      const bool has_prior = prior.depth.at<float>(v, u) > 0;
      const bool bad = inconsistent.at<uint8_t>(v, u) != 0;
      Proposal& p = proposals[s];
      if (const int f = instances->at<uint16_t>(v, u); f != 0) ++p.overlap[f];
      if (first_near.at<uint8_t>(v, u)) continue;
      ++p.pixels;
      p.prior_pixels += has_prior;
      p.inconsistent += has_prior && bad;
    }
  if (stats) stats->outside_share = outside_share;

  double max_id = 0;
  cv::minMaxLoc(*instances, nullptr, &max_id);
  int next_id = static_cast<int>(max_id) + 1;
  int confirmed = 0;
  for (const auto& [s, p] : proposals) {
    if (p.pixels == 0) continue;
    if (stats) ++stats->proposals;
    if (p.prior_pixels < options.min_prior_pixels) continue;
    const double rate = static_cast<double>(p.inconsistent) / p.prior_pixels;
    if (rate < options.min_inconsistent || rate < options.min_lift * outside_share) continue;
    if (next_id > 65535) break;
    int id = 0, best = 0;
    for (const auto& [f, n] : p.overlap)
      if (n > best) id = f, best = n;
    if (id == 0) id = next_id++;
    const cv::Mat added = (second_instances == s) & (*instances == 0);
    instances->setTo(id, added);
    if (!probability->empty()) second.person.copyTo(*probability, added);
    if (!head_width->empty() && !second.head_width.empty()) second.head_width.copyTo(*head_width, added);
    ++confirmed;
    if (stats) {
      ++stats->confirmed;
      stats->added_pixels += cv::countNonZero(added);
    }
  }
  return confirmed;
}

}  // namespace dnd
