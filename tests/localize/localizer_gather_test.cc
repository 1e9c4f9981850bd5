// localize/internal/gather_correspondences.h: per-image matches merged into 2D-3D
// correspondences, one per map point, on hand-made matches with a known answer.
#include "localize/internal/gather_correspondences.h"

#include <gtest/gtest.h>

namespace dnd {
namespace {

TEST(LocaliserGather, OnePerPointTheClosestDescriptorInFirstSeenOrder) {
  std::vector<cv::KeyPoint> keypoints;
  for (int k = 0; k < 5; ++k) keypoints.emplace_back(cv::Point2f(10.f * k, 100.f + k), 1.f);
  std::vector<MapPoint> points(4);
  for (int p = 0; p < 4; ++p) points[p].point_in_world = Eigen::Vector3f(p, 2.f * p, 3.f);
  // Image 0's rows see points 2, 0; image 1's rows see points 0, 3, 1.
  const std::vector<int32_t> ids0 = {2, 0}, ids1 = {0, 3, 1};
  const std::vector<std::vector<DescriptorMatch>> matches = {
      {{1, 0, 0.5f}, {3, 1, 0.4f}},                 // point 2 <- keypoint 1, point 0 <- keypoint 3
      {{0, 0, 0.2f}, {4, 1, 0.3f}, {2, 2, 0.6f}}};  // point 0 again (closer: keypoint 0), 3, 1
  const internal::GatheredCorrespondences g = internal::MergeImageMatches(matches, {&ids0, &ids1}, keypoints, points);
  EXPECT_EQ(g.matches_per_image, (std::vector<int>{2, 3}));
  ASSERT_EQ(g.pixels.size(), 4u);
  ASSERT_EQ(g.points_in_world.size(), 4u);
  // Order: point 2, 0, 3, 1 (as first seen); point 0 took keypoint 0 (0.2 < 0.4).
  const std::vector<int> expected_point = {2, 0, 3, 1}, expected_keypoint = {1, 0, 4, 2};
  for (int i = 0; i < 4; ++i) {
    EXPECT_EQ(g.points_in_world[i], points[expected_point[i]].point_in_world.cast<double>()) << i;
    EXPECT_EQ(g.pixels[i], Eigen::Vector2d(keypoints[expected_keypoint[i]].pt.x, keypoints[expected_keypoint[i]].pt.y))
        << i;
  }
}

TEST(LocaliserGather, ATieKeepsTheEarlierMatchAndNoMatchesGiveNothing) {
  std::vector<cv::KeyPoint> keypoints = {cv::KeyPoint(cv::Point2f(1, 1), 1.f), cv::KeyPoint(cv::Point2f(2, 2), 1.f)};
  std::vector<MapPoint> points(1);
  const std::vector<int32_t> ids = {0};
  const internal::GatheredCorrespondences tie =
      internal::MergeImageMatches({{{0, 0, 0.3f}}, {{1, 0, 0.3f}}}, {&ids, &ids}, keypoints, points);
  ASSERT_EQ(tie.pixels.size(), 1u);
  EXPECT_EQ(tie.pixels[0], Eigen::Vector2d(1, 1));
  const internal::GatheredCorrespondences none = internal::MergeImageMatches({{}, {}}, {&ids, &ids}, keypoints, points);
  EXPECT_TRUE(none.pixels.empty());
  EXPECT_EQ(none.matches_per_image, (std::vector<int>{0, 0}));
}

}  // namespace
}  // namespace dnd
