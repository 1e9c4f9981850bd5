// A second segmenter's people admitted where the map confirms them.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "depth/people/occluder_filter.h"
#include "depth/people/second_opinion.h"

namespace dnd {
namespace {

constexpr int kW = 320, kH = 240;
const cv::Rect kPerson(120, 60, 60, 150);
const cv::Rect kCabinet(230, 80, 60, 100);  // furniture the second segmenter calls a person

struct Scene {
  cv::Mat query;
  SparsePrior prior;
};

// A textured room mapped as it is; the query shows a person in front of it.
// `disagreeing_share`: that share of the background's prior points gets a map
// colour unlike the image (a real frame's exposure, blur and pose error).
Scene MakeScene(uint32_t seed, double disagreeing_share = 0) {
  Scene s;
  cv::RNG rng(seed);
  cv::Mat noise(kH / 8, kW / 8, CV_8UC3), room;
  rng.fill(noise, cv::RNG::UNIFORM, 30, 220);
  cv::resize(noise, room, {kW, kH}, 0, 0, cv::INTER_LINEAR);
  s.query = room.clone();
  cv::Mat clothes(kPerson.height / 10, kPerson.width / 10, CV_8UC3), person;
  rng.fill(clothes, cv::RNG::UNIFORM, 0, 255);
  cv::resize(clothes, person, kPerson.size(), 0, 0, cv::INTER_NEAREST);
  person.copyTo(s.query(kPerson));
  s.prior.depth = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  s.prior.color = cv::Mat(kH, kW, CV_8UC3, cv::Scalar(0, 0, 0));
  for (int v = 0; v < kH; v += 3)
    for (int u = 0; u < kW; u += 3) {
      s.prior.depth.at<float>(v, u) = 5.f;
      cv::Vec3b colour = room.at<cv::Vec3b>(v, u);
      if (!kPerson.contains({u, v}) && rng.uniform(0.0, 1.0) < disagreeing_share) colour = colour / 4;
      s.prior.color.at<cv::Vec3b>(v, u) = colour;
    }
  return s;
}

struct Opinions {
  cv::Mat first, first_probability, first_head_width;
  PersonProbabilities second;
  cv::Mat second_instances;
};

// The first segmenter found the person's top third (instance 7); the second the
// whole person (instance 1) and the cabinet (instance 2).
Opinions MakeOpinions() {
  Opinions o;
  o.first = cv::Mat(kH, kW, CV_16U, cv::Scalar(0));
  o.first(cv::Rect(kPerson.x, kPerson.y, kPerson.width, kPerson.height / 3)).setTo(7);
  o.first_probability = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  o.first_probability.setTo(0.8, o.first > 0);
  o.first_head_width = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  o.first_head_width.setTo(20, o.first > 0);
  o.second_instances = cv::Mat(kH, kW, CV_16U, cv::Scalar(0));
  o.second_instances(kPerson).setTo(1);
  o.second_instances(kCabinet).setTo(2);
  o.second.person = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  o.second.person.setTo(0.9, o.second_instances > 0);
  o.second.head_width = cv::Mat(kH, kW, CV_32F, cv::Scalar(0));
  o.second.head_width.setTo(30, o.second_instances > 0);
  return o;
}

TEST(SecondOpinion, AddsThePersonTheMapContradictsNotTheFurnitureItShows) {
  const Scene s = MakeScene(3);
  Opinions o = MakeOpinions();
  const cv::Mat inconsistent = AppearanceInconsistency(s.prior, s.query);
  const double outside = InconsistentShareOutside(s.prior, inconsistent, o.first);
  EXPECT_LT(outside, 0.08);  // the person's lower two thirds count in it
  EXPECT_TRUE(SecondOpinionCanConfirm(outside, {}));

  SecondOpinionStats stats;
  const int confirmed = AddConfirmedPeople(s.prior, inconsistent, outside, o.second, o.second_instances, {}, &o.first,
                                           &o.first_probability, &o.first_head_width, &stats);
  EXPECT_EQ(confirmed, 1);
  EXPECT_DOUBLE_EQ(stats.outside_share, outside);
  EXPECT_EQ(stats.proposals, 2);
  EXPECT_EQ(stats.confirmed, 1);
  // The rest of the person joins the first mask's instance, with the second's
  // probability and head width; the top third keeps the first's.
  EXPECT_EQ(cv::countNonZero(o.first(kPerson) == 7), kPerson.area());
  EXPECT_EQ(stats.added_pixels, kPerson.area() - kPerson.width * (kPerson.height / 3));
  EXPECT_FLOAT_EQ(o.first_probability.at<float>(kPerson.y + 1, kPerson.x + 1), 0.8f);
  EXPECT_FLOAT_EQ(o.first_probability.at<float>(kPerson.br().y - 2, kPerson.x + 1), 0.9f);
  EXPECT_FLOAT_EQ(o.first_head_width.at<float>(kPerson.y + 1, kPerson.x + 1), 20.f);
  EXPECT_FLOAT_EQ(o.first_head_width.at<float>(kPerson.br().y - 2, kPerson.x + 1), 30.f);
  // The cabinet shows the mapped surface: not a person.
  EXPECT_EQ(cv::countNonZero(o.first(kCabinet)), 0);
}

// The first segmenter saw only the cabinet (instance 3) and the person's head and
// shoulders (instance 5); the person's body, 2 px below them, is a proposal that
// touches no first instance... it joins instance 5 only if it overlaps it; here it
// does not, so it becomes instance 6.
TEST(SecondOpinion, NewPeopleGetTheirOwnInstance) {
  const Scene s = MakeScene(4);
  Opinions o = MakeOpinions();
  o.first.setTo(0);
  o.first(kCabinet).setTo(3);
  const cv::Rect head(kPerson.x, kPerson.y, kPerson.width, 50);
  const cv::Rect body(kPerson.x, kPerson.y + 53, kPerson.width, kPerson.height - 53);
  o.first(head).setTo(5);
  o.second_instances(kPerson).setTo(0);
  o.second_instances(body).setTo(1);
  const cv::Mat inconsistent = AppearanceInconsistency(s.prior, s.query);
  EXPECT_EQ(AddConfirmedPeople(s.prior, inconsistent, InconsistentShareOutside(s.prior, inconsistent, o.first),
                               o.second, o.second_instances, {}, &o.first, &o.first_probability, &o.first_head_width),
            1);
  EXPECT_EQ(cv::countNonZero(o.first(body) == 6), body.area());
  EXPECT_EQ(cv::countNonZero(o.first(head) == 5), head.area());
  EXPECT_EQ(cv::countNonZero(o.first(kCabinet) == 3), kCabinet.area());
}

// A person the first mask missed altogether and who holds a tenth of the frame's
// prior raises the frame's own rate of disagreement to about a tenth: not confirmed
// (the cautious side), as documented.
TEST(SecondOpinion, AWholeLargeMissedPersonRaisesTheFramesRate) {
  const Scene s = MakeScene(7);
  Opinions o = MakeOpinions();
  const cv::Mat inconsistent = AppearanceInconsistency(s.prior, s.query);
  cv::Mat person_only(kH, kW, CV_16U, cv::Scalar(0));
  person_only(kPerson).setTo(1);
  EXPECT_LT(InconsistentShareOutside(s.prior, inconsistent, person_only), 0.01);
  o.first.setTo(0);
  EXPECT_GT(InconsistentShareOutside(s.prior, inconsistent, o.first), 0.08);
  EXPECT_EQ(AddConfirmedPeople(s.prior, inconsistent, InconsistentShareOutside(s.prior, inconsistent, o.first),
                               o.second, o.second_instances, {}, &o.first, &o.first_probability, &o.first_head_width),
            0);
}

// Where the map disagrees with the image everywhere (40 % of the background), a
// proposal cannot stand out by 10x: nothing is admitted, and the pipeline need not
// ask the second segmenter at all. At a lift of 1.2 the same person passes.
TEST(SecondOpinion, AFrameThatDisagreesEverywhereConfirmsNothing) {
  const Scene s = MakeScene(5, 0.4);
  Opinions o = MakeOpinions();
  const cv::Mat inconsistent = AppearanceInconsistency(s.prior, s.query);
  const double outside = InconsistentShareOutside(s.prior, inconsistent, o.first);
  EXPECT_GT(outside, 0.3);
  EXPECT_FALSE(SecondOpinionCanConfirm(outside, {}));
  Opinions strict = o;
  strict.first = o.first.clone();
  EXPECT_EQ(AddConfirmedPeople(s.prior, inconsistent, outside, o.second, o.second_instances, {}, &strict.first,
                               &strict.first_probability, &strict.first_head_width),
            0);
  EXPECT_EQ(cv::countNonZero(strict.first != o.first), 0);
  SecondOpinionOptions lenient;
  lenient.min_lift = 1.2;
  EXPECT_TRUE(SecondOpinionCanConfirm(outside, lenient));
  EXPECT_EQ(AddConfirmedPeople(s.prior, inconsistent, outside, o.second, o.second_instances, lenient, &o.first,
                               &o.first_probability, &o.first_head_width),
            1);
}

TEST(SecondOpinion, BadInput) {
  const Scene s = MakeScene(6);
  Opinions o = MakeOpinions();
  const cv::Mat inconsistent = AppearanceInconsistency(s.prior, s.query);
  SecondOpinionOptions bad;
  bad.min_lift = 0.5;
  EXPECT_THROW(
      AddConfirmedPeople(s.prior, inconsistent, InconsistentShareOutside(s.prior, inconsistent, o.first), o.second,
                         o.second_instances, bad, &o.first, &o.first_probability, &o.first_head_width),
      InputError);
  cv::Mat small(10, 10, CV_16U, cv::Scalar(0));
  EXPECT_THROW(AddConfirmedPeople(s.prior, inconsistent, InconsistentShareOutside(s.prior, inconsistent, o.first),
                                  o.second, small, {}, &o.first, &o.first_probability, &o.first_head_width),
               InputError);
  EXPECT_THROW(InconsistentShareOutside(s.prior, inconsistent, small), InputError);
}

}  // namespace
}  // namespace dnd
