// Occluder removal from the sparse prior: appearance consistency, GT masks, none.
#include <gtest/gtest.h>

#include <random>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "depth/people/occluder_filter.h"

namespace dnd {
namespace {

constexpr int kW = 320, kH = 240;
const cv::Rect kPerson(120, 60, 60, 150);

// A textured background (what the map saw) and a prior on it: every 3rd pixel,
// with the background's colour as the map point colour.
struct Scene {
  cv::Mat map_view;  // what the venue looked like when mapped
  cv::Mat query;     // with a person in front and a global exposure change
  SparsePrior prior;
};

Scene MakeScene(double gain, uint32_t seed) {
  Scene s;
  cv::RNG rng(seed);
  cv::Mat noise(kH / 8, kW / 8, CV_8UC3);
  rng.fill(noise, cv::RNG::UNIFORM, 30, 220);
  cv::resize(noise, s.map_view, {kW, kH}, 0, 0, cv::INTER_LINEAR);
  s.map_view.convertTo(s.query, -1, gain);
  // The person: clothing of other colours, with its own texture.
  cv::Mat clothes(kPerson.height / 10, kPerson.width / 10, CV_8UC3);
  rng.fill(clothes, cv::RNG::UNIFORM, 0, 255);
  cv::Mat person;
  cv::resize(clothes, person, kPerson.size(), 0, 0, cv::INTER_NEAREST);
  person.copyTo(s.query(kPerson));
  s.prior.depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  s.prior.mask = cv::Mat(kH, kW, CV_8U, cv::Scalar(0));
  s.prior.color = cv::Mat(kH, kW, CV_8UC3, cv::Scalar(0, 0, 0));
  s.prior.point_id = cv::Mat(kH, kW, CV_32S, cv::Scalar(-1));
  for (int v = 0; v < kH; v += 3)
    for (int u = 0; u < kW; u += 3) {
      s.prior.depth.at<float>(v, u) = 5.f;
      s.prior.mask.at<uint8_t>(v, u) = 255;
      s.prior.color.at<cv::Vec3b>(v, u) = s.map_view.at<cv::Vec3b>(v, u);
    }
  return s;
}

struct Counts {
  double removed_inside = 0, removed_outside = 0;  // fractions of prior pixels
};

Counts Count(const SparsePrior& prior, const OccluderFilterResult& result, const cv::Rect& person) {
  int in = 0, in_removed = 0, out = 0, out_removed = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) {
      if (!(prior.depth.at<float>(v, u) > 0)) continue;
      const bool removed = result.depth.at<float>(v, u) == 0;
      EXPECT_EQ(removed, result.removed.at<uint8_t>(v, u) == 255);
      if (person.contains({u, v})) ++in, in_removed += removed;
      else ++out, out_removed += removed;
    }
  return {static_cast<double>(in_removed) / in, static_cast<double>(out_removed) / out};
}

TEST(OccluderAppearance, DropsPointsWhoseColourDisagrees) {
  const Scene s = MakeScene(0.8, 11);
  const OccluderFilterResult result = FilterOccluders(s.prior, s.query, cv::Mat(), {});
  const Counts c = Count(s.prior, result, kPerson);
  // Clothing blocks on the person's outline that happen to match the background
  // are not enclosed by inconsistent points and survive: ~8 % here.
  EXPECT_GT(c.removed_inside, 0.9);
  EXPECT_LT(c.removed_outside, 0.02);
  EXPECT_EQ(result.prior_pixels, cv::countNonZero(s.prior.depth));
  // The occluder blob covers the person.
  ASSERT_EQ(result.person_mask.type(), CV_16UC1);
  const cv::Mat blob = result.person_mask(kPerson) > 0;
  EXPECT_GT(cv::countNonZero(blob), 0.8 * kPerson.area());
}

TEST(OccluderAppearance, GainCompensationMatters) {
  // A strong exposure change makes everything look inconsistent without it.
  const Scene s = MakeScene(0.55, 12);
  OccluderFilterOptions options;
  options.appearance.compensate_gain = false;
  options.appearance.colour_threshold = 25;
  const Counts raw = Count(s.prior, FilterOccluders(s.prior, s.query, cv::Mat(), options), kPerson);
  options.appearance.compensate_gain = true;
  const Counts compensated = Count(s.prior, FilterOccluders(s.prior, s.query, cv::Mat(), options), kPerson);
  EXPECT_GT(raw.removed_outside, 0.3);
  EXPECT_LT(compensated.removed_outside, 0.02);
  EXPECT_GT(compensated.removed_inside, 0.9);
}

TEST(OccluderAppearance, ConsistentPriorKeepsEverything) {
  const Scene s = MakeScene(1.0, 13);
  const OccluderFilterResult result = FilterOccluders(s.prior, s.map_view, cv::Mat(), {});
  EXPECT_EQ(result.removed_pixels, 0);
  EXPECT_EQ(cv::countNonZero(result.person_mask), 0);
}

TEST(OccluderGt, RemovesPointsInsideTheMask) {
  const Scene s = MakeScene(1.0, 14);
  cv::Mat mask(kH, kW, CV_16U, cv::Scalar(0));
  mask(kPerson).setTo(3);
  OccluderFilterOptions options;
  options.source = OccluderMaskSource::kGt;
  options.mask_dilation = 0;
  const OccluderFilterResult result = FilterOccluders(s.prior, s.query, mask, options);
  const Counts c = Count(s.prior, result, kPerson);
  EXPECT_DOUBLE_EQ(c.removed_inside, 1.0);
  EXPECT_DOUBLE_EQ(c.removed_outside, 0.0);
  EXPECT_EQ(result.person_mask.at<uint16_t>(kPerson.y + 5, kPerson.x + 5), 3);
  // Dilation grows the removed band by the given radius.
  options.mask_dilation = 3;
  const Counts grown = Count(s.prior, FilterOccluders(s.prior, s.query, mask, options), kPerson);
  EXPECT_GT(grown.removed_outside, 0.0);
  EXPECT_LT(grown.removed_outside, 0.02);
}

// Learned instances verified by appearance: one on the person (the map's colours
// disagree with the clothes) stays; a false one on the background (the map shows
// itself) goes, and its points stay in the prior. Off by default.
TEST(OccluderLearned, VerificationDropsInstancesThatShowTheMap) {
  const Scene s = MakeScene(0.8, 16);
  const cv::Rect fake(220, 40, 50, 80);
  cv::Mat mask(kH, kW, CV_16U, cv::Scalar(0));
  mask(kPerson).setTo(1);
  mask(fake).setTo(2);
  OccluderFilterOptions options;
  options.source = OccluderMaskSource::kLearned;
  options.mask_dilation = 0;
  const OccluderFilterResult kept = FilterOccluders(s.prior, s.query, mask, options);
  EXPECT_DOUBLE_EQ(Count(s.prior, kept, fake).removed_inside, 1.0);
  EXPECT_GT(cv::countNonZero(kept.person_mask == 2), 0);

  PeopleOptions people;
  people.verification.min_inconsistent = 0.35;
  const OccluderFilterResult verified = FilterOccluders(s.prior, s.query, mask, options, {}, people);
  EXPECT_DOUBLE_EQ(Count(s.prior, verified, kPerson).removed_inside, 1.0);
  EXPECT_DOUBLE_EQ(Count(s.prior, verified, fake).removed_inside, 0.0);
  EXPECT_EQ(cv::countNonZero(verified.person_mask == 2), 0);
  EXPECT_EQ(cv::countNonZero(verified.person_mask == 1), kPerson.area());
  // An instance with too few prior pixels to judge is kept.
  // The caller's appearance test (the second opinion's) gives the same verdict.
  const cv::Mat tested = AppearanceInconsistency(s.prior, s.query, options.appearance);
  const OccluderFilterResult reused = FilterOccluders(s.prior, s.query, mask, options, {}, people, tested);
  EXPECT_EQ(cv::countNonZero(reused.person_mask != verified.person_mask), 0);
  EXPECT_EQ(reused.removed_pixels, verified.removed_pixels);
  // An instance with too few prior pixels to judge is kept.
  PeopleOptions unjudged = people;
  unjudged.verification.min_prior_points = 1 << 30;
  EXPECT_GT(cv::countNonZero(FilterOccluders(s.prior, s.query, mask, options, {}, unjudged).person_mask == 2), 0);
  people.verification.min_inconsistent = 1.5;
  EXPECT_THROW(FilterOccluders(s.prior, s.query, mask, options, {}, people), InputError);
}

// A segmenter that found only the person's top third (a near person cut by the
// image border, of a kind its training frames did not show): the instance grows
// through the prior points whose map colour disagrees with the image, and stops at
// the person's outline, where the map shows itself again. Reached pixels join the
// person only where the segmenter gave them some probability.
TEST(OccluderLearned, MasksGrowThroughTheMapsDisagreement) {
  const Scene s = MakeScene(0.8, 17);
  const int third = kPerson.height / 3;
  const cv::Rect top(kPerson.x, kPerson.y, kPerson.width, third);
  const cv::Rect middle(kPerson.x, kPerson.y + third, kPerson.width, third);
  const cv::Rect bottom(kPerson.x, kPerson.y + 2 * third, kPerson.width, kPerson.height - 2 * third);
  cv::Mat mask(kH, kW, CV_16U, cv::Scalar(0));
  mask(top).setTo(4);
  cv::Mat probability(kH, kW, CV_32F, cv::Scalar(0));
  probability(top).setTo(0.9);
  probability(middle).setTo(0.3);
  probability(bottom).setTo(0.02);
  OccluderFilterOptions options;
  options.source = OccluderMaskSource::kLearned;
  options.mask_dilation = 0;
  PeopleOptions people;
  people.growth.pixels = 0;
  const OccluderFilterResult plain = FilterOccluders(s.prior, s.query, mask, options, probability, people);
  EXPECT_DOUBLE_EQ(Count(s.prior, plain, top).removed_inside, 1.0);
  EXPECT_DOUBLE_EQ(Count(s.prior, plain, bottom).removed_inside, 0.0);

  people.growth.pixels = 200;
  const OccluderFilterResult grown = FilterOccluders(s.prior, s.query, mask, options, probability, people);
  const Counts person = Count(s.prior, grown, kPerson);
  EXPECT_GT(person.removed_inside, 0.85);  // clothing blocks that match the background by chance stop it: 0.88
  EXPECT_LT(person.removed_outside, 0.02);
  EXPECT_GT(Count(s.prior, grown, bottom).removed_inside, 0.85);
  EXPECT_GT(cv::countNonZero(grown.person_mask(middle) == 4), 0.75 * middle.area());
  EXPECT_LT(cv::countNonZero(grown.person_mask(bottom) > 0), 0.02 * bottom.area());
  EXPECT_LT(cv::countNonZero(grown.person_mask > 0), kPerson.area() * 1.05);

  // The default reach: 15 pixels below the instance, not the whole person.
  people.growth = MaskGrowthOptions();
  const OccluderFilterResult near = FilterOccluders(s.prior, s.query, mask, options, probability, people);
  const cv::Rect beyond(kPerson.x, kPerson.y + third + people.growth.pixels + people.growth.bridge_pixels + 1,
                        kPerson.width, 20);
  EXPECT_DOUBLE_EQ(Count(s.prior, near, beyond).removed_inside, 0.0);
  EXPECT_GT(Count(s.prior, near, middle).removed_inside, 0.1);
  // Grown through the caller's appearance test over the whole image: the same pixels.
  const cv::Mat tested = AppearanceInconsistency(s.prior, s.query, options.appearance);
  const OccluderFilterResult reused = FilterOccluders(s.prior, s.query, mask, options, probability, people, tested);
  EXPECT_EQ(cv::countNonZero(reused.removed != near.removed), 0);
  EXPECT_EQ(cv::countNonZero(reused.person_mask != near.person_mask), 0);
  EXPECT_THROW(FilterOccluders(s.prior, s.query, mask, options, probability, people, cv::Mat(5, 5, CV_8U)), InputError);

  // Without probabilities (a caller with given masks) nothing grows.
  EXPECT_EQ(FilterOccluders(s.prior, s.query, mask, options).removed_pixels, plain.removed_pixels);
  EXPECT_THROW(FilterOccluders(s.prior, s.query, mask, options, cv::Mat(kH, kW, CV_8U, cv::Scalar(1))), InputError);
  people.growth.label_probability = 2;
  EXPECT_THROW(FilterOccluders(s.prior, s.query, mask, options, probability, people), InputError);
}

TEST(OccluderNone, KeepsEverything) {
  const Scene s = MakeScene(0.8, 15);
  OccluderFilterOptions options;
  options.source = OccluderMaskSource::kNone;
  const OccluderFilterResult result = FilterOccluders(s.prior, s.query, cv::Mat(), options);
  EXPECT_EQ(result.removed_pixels, 0);
  EXPECT_EQ(cv::norm(result.depth, s.prior.depth, cv::NORM_INF), 0.0);
}

TEST(OccluderFilter, NamesAndBadInput) {
  for (auto source : {OccluderMaskSource::kNone, OccluderMaskSource::kAppearance, OccluderMaskSource::kGt,
                      OccluderMaskSource::kDetector})
    EXPECT_EQ(OccluderMaskSourceFromString(OccluderMaskSourceToString(source)), source);
  EXPECT_THROW(OccluderMaskSourceFromString("psychic"), InputError);
  const Scene s = MakeScene(1.0, 16);
  EXPECT_THROW(FilterOccluders(s.prior, cv::Mat(10, 10, CV_8UC3), cv::Mat(), {}), InputError);
  OccluderFilterOptions gt;
  gt.source = OccluderMaskSource::kGt;
  EXPECT_THROW(FilterOccluders(s.prior, s.query, cv::Mat(5, 5, CV_16U), gt), InputError);
}

}  // namespace
}  // namespace dnd
