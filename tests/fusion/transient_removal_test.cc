// The transient test (fusion/transient_removal.h) on an analytic scene with exact depth:
// a panel that stands in front of the wall in one view only ("a person who walked
// by") must be found in that view and nowhere else; the same panel standing in
// every view is a static object and must be kept.
#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "fusion/transient_removal.h"
#include "tests/fusion/synthetic_planes.h"

namespace dnd {
namespace {

constexpr int kViews = 9;
constexpr int kWidth = 160, kHeight = 120;

test::SynthPlane Mover() {
  // 0.6 m x 1.2 m panel, 2 m from the cameras, the wall 4 m behind at z = 4.
  return test::MakePlane({0.1, 0.0, 2.0}, {1, 0, 0}, {0, 1, 0}, 0.3, 0.6, 51);
}

std::vector<TransientView> MakeViews(const std::vector<test::SynthView>& rendered,
                                     const TransientTestOptions& options) {
  std::vector<TransientView> views;
  for (const test::SynthView& v : rendered)
    views.push_back(MakeTransientView(v.camera, v.cam_from_world, v.depth, options));
  return views;
}

// Renders kViews views of the planes scene; view `with_mover` (or every view when
// -1) also shows the mover. Fills `mover_pixels` of that view.
std::vector<test::SynthView> Render(int with_mover, cv::Mat* mover_pixels) {
  std::vector<test::SynthPlane> planes = test::MakePlanesScene();
  const std::vector<test::SynthView> without = test::RenderPlanesViews(kViews, kWidth, kHeight, 0.25, planes);
  planes.push_back(Mover());
  const std::vector<test::SynthView> with = test::RenderPlanesViews(kViews, kWidth, kHeight, 0.25, planes);
  std::vector<test::SynthView> views;
  for (int i = 0; i < kViews; ++i) views.push_back(with_mover < 0 || i == with_mover ? with[i] : without[i]);
  if (mover_pixels) {
    const int i = std::max(with_mover, 0);
    // Where the mover's depth differs from the scene without it.
    cv::Mat diff;
    cv::absdiff(with[i].depth, without[i].depth, diff);
    *mover_pixels = diff > 0.1f;
  }
  return views;
}

TEST(TransientTest, FindsWhatOnlyOneViewSaw) {
  const TransientTestOptions options;
  const int mover_view = 4;
  cv::Mat mover;
  const std::vector<TransientView> views = MakeViews(Render(mover_view, &mover), options);
  ASSERT_GT(cv::countNonZero(mover), 1500);
  const TransientPixelsResult result = FindTransientPixels(views, options);
  ASSERT_EQ(result.cell_masks.size(), static_cast<size_t>(kViews));
  for (int i = 0; i < kViews; ++i) {
    const cv::Mat mask = FullResolutionMask(result.cell_masks[i], kWidth, kHeight, options);
    ASSERT_EQ(mask.size(), cv::Size(kWidth, kHeight));
    if (i == mover_view) {
      const double found = static_cast<double>(cv::countNonZero(mask & mover)) / cv::countNonZero(mover);
      // The mask is grown by grow_px around the silhouette and rounded to cells: beyond
      // that band nothing may be marked.
      cv::Mat band;
      const int r = 2 * TransientCellPx(options, kWidth);  // grow_px -1: the cell size
      cv::dilate(mover, band, cv::getStructuringElement(cv::MORPH_RECT, cv::Size(2 * r + 1, 2 * r + 1)));
      const int beyond = cv::countNonZero(mask & ~band);
      std::printf("mover view: %.3f of the mover found, %d pixels marked beyond the band\n", found, beyond);
      EXPECT_GT(found, 0.95);
      EXPECT_EQ(beyond, 0);
    } else {
      EXPECT_EQ(cv::countNonZero(mask), 0) << "view " << i << " has nothing that moved";
    }
  }
}

TEST(TransientTest, KeepsWhatEveryViewSaw) {
  const TransientTestOptions options;
  cv::Mat mover;
  const std::vector<TransientView> views = MakeViews(Render(-1, &mover), options);
  const TransientPixelsResult result = FindTransientPixels(views, options);
  EXPECT_EQ(result.transient_cells, 0) << result.Summary();
}

// A person seen against a far hall: the other views read the wall beyond
// max_depth_m. Such a reading is still free space up to max_depth_m, so they see
// through the mover (tiny seed 2's mapping run: a third of some frames read > 10 m,
// and the test missed the torsos in front of them). A sensor's 0 (no reading)
// says nothing.
TEST(TransientTest, ReadingsBeyondTheRangeSeeThrough) {
  TransientTestOptions options;
  options.max_depth_m = 3.5;  // the wall is at z = 4: every wall pixel reads beyond it
  const int mover_view = 4;
  cv::Mat mover;
  std::vector<test::SynthView> rendered = Render(mover_view, &mover);
  const TransientPixelsResult result = FindTransientPixels(MakeViews(rendered, options), options);
  const cv::Mat mask = FullResolutionMask(result.cell_masks[mover_view], kWidth, kHeight, options);
  const double found = static_cast<double>(cv::countNonZero(mask & mover)) / cv::countNonZero(mover);
  std::printf("wall beyond the range: %.3f of the mover found\n", found);
  EXPECT_GT(found, 0.95);
  for (int i = 0; i < kViews; ++i)
    if (i != mover_view) EXPECT_EQ(cv::countNonZero(result.cell_masks[i]), 0) << "view " << i;

  // The other views reading nothing at all (0) say nothing about it.
  for (int i = 0; i < kViews; ++i)
    if (i != mover_view) rendered[i].depth.setTo(0.f);
  const TransientPixelsResult silent = FindTransientPixels(MakeViews(rendered, options), options);
  EXPECT_EQ(cv::countNonZero(silent.cell_masks[mover_view]), 0);
}

TEST(TransientTest, PointVotes) {
  const TransientTestOptions options;
  const std::vector<TransientView> views = MakeViews(Render(4, nullptr), options);
  // On the mover (seen through by the eight other views), on the wall, and on the
  // panel in front of the wall that every view sees.
  const std::vector<Eigen::Vector3f> points = {{0.1f, 0.f, 2.f}, {0.3f, 0.1f, 4.f}, {-0.5f, -0.1f, 2.8f}};
  const std::vector<TransientPointVotes> votes = VoteOnPoints(views, points, options);
  ASSERT_EQ(votes.size(), 3u);
  EXPECT_GE(votes[0].seen_through, 7);
  EXPECT_LE(votes[0].support, 1);
  EXPECT_TRUE(IsTransient(votes[0], options));
  EXPECT_EQ(votes[1].seen_through, 0);
  EXPECT_FALSE(IsTransient(votes[1], options));
  EXPECT_EQ(votes[2].seen_through, 0);
  EXPECT_GE(votes[2].support, 7);
  EXPECT_FALSE(IsTransient(votes[2], options));
}

TEST(TransientTest, RejectsBadInput) {
  TransientTestOptions options;
  const Camera camera = Camera::Pinhole(40, 30, 30, 30, 20, 15);
  EXPECT_THROW(MakeTransientView(camera, Rigid3d(), cv::Mat::zeros(30, 40, CV_8UC1), options), std::exception);
  EXPECT_THROW(MakeTransientView(camera, Rigid3d(), cv::Mat::zeros(31, 40, CV_32FC1), options), std::exception);
  options.min_seen_through_share = 0;
  std::string why;
  EXPECT_FALSE(options.Check(&why));
  EXPECT_NE(why.find("min_seen_through_share"), std::string::npos);
  EXPECT_THROW(FindTransientPixels({}, options), std::exception);
}

}  // namespace
}  // namespace dnd
