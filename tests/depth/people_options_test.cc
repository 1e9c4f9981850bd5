// PeopleOptions (depth/people/people_options.h): pixel thresholds as fractions of
// the image, which give the former absolute counts at 320 x 240 and 4x at 640 x 480.
#include <gtest/gtest.h>

#include <string>

#include <opencv2/core.hpp>

#include "core/error.h"
#include "depth/people/ground_contact.h"
#include "depth/people/occluder_filter.h"
#include "depth/people/people_options.h"
#include "depth/people/person_segmenter.h"

namespace dnd {
namespace {

const cv::Size kReference(320, 240), kDouble(640, 480);

TEST(PeopleOptions, AreaThresholdsGiveTheFormerCountsAtTheReferenceSizeAndScaleWithTheImage) {
  const PeopleOptions people;
  const PersonSegmenterOptions segmenter;
  const AppearanceTestOptions appearance;
  struct Case {
    const char* name;
    double fraction;
    int at_reference;
  };
  for (const Case& c : {Case{"segmenter min_blob_area", segmenter.min_blob_area, 12},
                        Case{"appearance min_blob_area", appearance.min_blob_area, 150},
                        Case{"contact min_instance_area", people.contact.min_instance_area, 30}}) {
    SCOPED_TRACE(c.name);
    EXPECT_EQ(PixelsOfArea(c.fraction, kReference), c.at_reference);
    EXPECT_EQ(PixelsOfArea(c.fraction, kDouble), 4 * c.at_reference);
  }
}

// The verification counts map points, which do not multiply with the image's pixels.
TEST(PeopleOptions, MapPointCountsStayCounts) {
  const PeopleOptions people;
  EXPECT_EQ(people.verification.min_prior_points, 30);
  EXPECT_EQ(people.verification.refute_min_points, 30);
  PeopleOptions bad = people;
  bad.verification.refute_min_points = -1;
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_NE(why.find("refute_min_points"), std::string::npos) << why;
}

TEST(PeopleOptions, PixelsOfAreaRoundsToTheNearestPixelAndKeepsOne) {
  EXPECT_EQ(PixelsOfArea(0.0, kReference), 0);
  EXPECT_EQ(PixelsOfArea(1e-9, kReference), 1);                       // positive: at least one pixel
  EXPECT_EQ(PixelsOfArea(2.4 / kReferenceImageArea, kReference), 2);  // 2.4 -> 2
  EXPECT_EQ(PixelsOfArea(2.6 / kReferenceImageArea, kReference), 3);  // 2.6 -> 3
  EXPECT_EQ(PixelsOfArea(1.0, kDouble), 640 * 480);
}

// The segmenter drops a 20-pixel blob as speckle at 640 x 480 (threshold 48) but
// keeps it at 320 x 240 (threshold 12); a 60-pixel blob stays at both.
TEST(PeopleOptions, SegmenterSpeckleThresholdFollowsTheImageSize) {
  for (const cv::Size size : {kReference, kDouble}) {
    PersonProbabilities p;
    p.person = cv::Mat(size, CV_32F, cv::Scalar(0));
    p.person(cv::Rect(10, 10, 4, 5)).setTo(0.9);     // 20 px
    p.person(cv::Rect(100, 100, 6, 10)).setTo(0.9);  // 60 px
    PersonSegmenterOptions options;
    options.grow_pixels = 0;
    const cv::Mat instances = InstancesFromProbabilities(p, options);
    EXPECT_EQ(cv::countNonZero(instances(cv::Rect(100, 100, 6, 10))), 60);
    EXPECT_EQ(cv::countNonZero(instances(cv::Rect(10, 10, 4, 5))), size == kReference ? 20 : 0)
        << size.width << "x" << size.height;
  }
}

TEST(PeopleOptions, CheckRefusesOutOfRangeValues) {
  std::string why;
  EXPECT_TRUE(PeopleOptions().Check(&why)) << why;
  PeopleOptions bad;
  bad.contact.min_instance_area = 0;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_NE(why.find("min_instance_area"), std::string::npos);
  bad = PeopleOptions();
  bad.verification.refute_min_points = -5;
  EXPECT_FALSE(bad.Check(&why));
  bad = PeopleOptions();
  bad.growth.label_probability = -0.1;
  EXPECT_FALSE(bad.Check(&why));
  bad = PeopleOptions();
  bad.head.width_m = 0;
  EXPECT_FALSE(bad.Check(&why));
  GroundContactOptions ground;
  ground.people.head.contact_scale_check = 1;
  EXPECT_FALSE(ground.Check(&why));
  CompletionOptions completion;
  completion.people.verification.min_inconsistent = 2;
  EXPECT_FALSE(completion.Check(&why));
}

TEST(PeopleOptions, EnumsSpellTheFormerStrings) {
  EXPECT_EQ(PersonDepthSourceToString(PersonDepthSource::kBackground), "background");
  EXPECT_EQ(PersonDepthSourceToString(PersonDepthSource::kContact), "contact");
  EXPECT_EQ(PersonDepthSourceToString(PersonDepthSource::kHead), "head");
  EXPECT_EQ(PersonDepthSourceToString(PersonDepthSource::kLearnedHead), "learned head");
  EXPECT_EQ(PersonDepthSourceToString(PersonDepthSource::kContactUpperBound), "contact (upper bound)");
  EXPECT_EQ(PersonDepthSourceToString(PersonDepthSource::kRefuted), "refuted");
  for (PeopleDepth d : {PeopleDepth::kNetwork, PeopleDepth::kContact})
    EXPECT_EQ(PeopleDepthFromString(PeopleDepthToString(d)), d);
  EXPECT_THROW(PeopleDepthFromString("head"), InputError);
}

}  // namespace
}  // namespace dnd
