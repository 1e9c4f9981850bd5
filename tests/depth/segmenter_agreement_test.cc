// MeasureSegmenterAgreement: the shipped segmenter against a recording's person
// masks, as dnd map scores it against the mover masks to decide whether a venue
// needs its own segmenter.
#include "depth/people/segmenter_agreement.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

TEST(SegmenterAgreement, ShippedSegmenterAgreesWithTheMasksOfASyntheticRecordingAndNotWithNone) {
  const fs::path model = DefaultSegmenterPath();
  if (!fs::exists(model)) GTEST_SKIP() << "no shipped segmenter at " << model;
  const test::DndWorld world =
      test::CachedDndWorld("e2e_tiny7", "--preset tiny --seed 7 --threads 2", "--threads 2");
  DND_REQUIRE_WORLD(world);
  const auto segmenter = PersonSegmenter::Load({});
  const fs::path mapping = world.dataset / "mapping";
  ASSERT_TRUE(fs::is_directory(mapping / "masks"));

  // The recording's own (GT) masks: the frames are the synthetic venue's, which the
  // shipped model was trained on (other seeds).
  const SegmenterAgreement with_masks = MeasureSegmenterAgreement(*segmenter, mapping, mapping, 100);
  EXPECT_EQ(with_masks.frames, 40);
  EXPECT_GT(with_masks.overlap.Iou(), 0.6) << "precision " << with_masks.overlap.Precision() << " recall "
                                           << with_masks.overlap.Recall();

  // No masks at all: every frame shows nobody, so every predicted person pixel is
  // a false one and the IoU is 0.
  const fs::path empty = test::MakeTempDir("segmenter_agreement_none");
  const SegmenterAgreement without = MeasureSegmenterAgreement(*segmenter, mapping, empty, 10);
  EXPECT_EQ(without.frames, 10);
  EXPECT_EQ(without.overlap.truth, 0);
  EXPECT_GT(without.overlap.predicted, 0);
  EXPECT_EQ(without.overlap.Iou(), 0.0);
  const SegmenterAgreement all = MeasureSegmenterAgreement(*segmenter, mapping, empty, 1000);
  EXPECT_EQ(all.frames, 40);  // capped at the recording's frames
  EXPECT_GT(all.overlap.predicted, without.overlap.predicted);
  EXPECT_THROW(MeasureSegmenterAgreement(*segmenter, mapping, empty, 0), InputError);
  fs::remove_all(empty);
}

}  // namespace
}  // namespace dnd
