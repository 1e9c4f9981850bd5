#include "localize/retrieval_recall.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace dnd {
namespace {

// A query at the origin looking down +z (100x100 px, f = 100) and four database
// images, with points whose visibility is known by construction.
class CovisibilityTest : public ::testing::Test {
 protected:
  void SetUp() override {
    camera_ = Camera::Pinhole(100, 100, 100, 100, 49.5, 49.5);
    auto add_point = [&](double x, double y, double z) {
      MapPoint p;
      p.point_in_world = Eigen::Vector3f(x, y, z);
      map_.points.push_back(p);
      return static_cast<int32_t>(map_.points.size() - 1);
    };
    const int32_t a = add_point(0, 0, 5);     // in view, on the query's depth (5 m)
    const int32_t b = add_point(0, 0, -5);    // behind the query
    const int32_t c = add_point(10, 0, 5);    // outside its field of view
    const int32_t d = add_point(0, 0.1, 10);  // in view, behind the surface at 5 m
    auto add_image = [&](const Eigen::Vector3d& centre, std::vector<int32_t> ids) {
      MapImage image;
      image.name = "db" + std::to_string(map_.images.size());
      image.cam_from_world = Rigid3d(Eigen::Quaterniond::Identity(), -centre);
      image.point_ids = std::move(ids);
      map_.images.push_back(image);
    };
    add_image(Eigen::Vector3d(0, 0, 0), {a, a, b, c, d, -1});  // at the query; a observed twice
    add_image(Eigen::Vector3d(0, 0, 10), {a});                 // a seen from the opposite side
    add_image(Eigen::Vector3d(0, 0, -20), {a});                // a from 5x the query's distance
    add_image(Eigen::Vector3d(1, 0, 0), {a, d});               // beside the query: 11 deg at a
    depth_ = cv::Mat(100, 100, CV_32FC1, cv::Scalar(5.0f));
  }
  Camera camera_;
  MapBundle map_;
  cv::Mat depth_;
};

TEST_F(CovisibilityTest, CountsPointsVisibleFromBothCameras) {
  RetrievalRelevanceOptions options;
  const std::vector<int> with_depth = CovisiblePointsPerImage(map_, camera_, Rigid3d(), depth_, options);
  EXPECT_EQ(with_depth, (std::vector<int>{1, 0, 0, 1}));
  // Without depth the occluded point d counts too.
  const std::vector<int> without = CovisiblePointsPerImage(map_, camera_, Rigid3d(), cv::Mat(), options);
  EXPECT_EQ(without, (std::vector<int>{2, 0, 0, 2}));
  EXPECT_EQ(RelevantImages(without, 2), (std::vector<int>{0, 3}));
  EXPECT_EQ(RelevantImages(with_depth, 2), (std::vector<int>{}));
  // A looser distance ratio admits image 2 (5x), a looser angle image 1 (180 deg).
  options.max_distance_ratio = 6;
  options.max_view_angle_deg = 180;
  EXPECT_EQ(CovisiblePointsPerImage(map_, camera_, Rigid3d(), depth_, options), (std::vector<int>{1, 1, 1, 1}));
}

TEST_F(CovisibilityTest, RefusesBadInput) {
  EXPECT_THROW(CovisiblePointsPerImage(map_, camera_, Rigid3d(), cv::Mat(50, 100, CV_32FC1), {}), InputError);
  EXPECT_THROW(CovisiblePointsPerImage(map_, camera_, Rigid3d(), cv::Mat(100, 100, CV_16UC1), {}), InputError);
  RetrievalRelevanceOptions bad;
  bad.min_shared_points = 0;
  EXPECT_THROW(CovisiblePointsPerImage(map_, camera_, Rigid3d(), depth_, bad), InputError);
}

TEST(RecallAtKTest, KnownAnswer) {
  // Query 0: its only relevant image is ranked third; query 1 has none (not judged);
  // query 2's relevant image is not in its shortlist; query 3's is first.
  const std::vector<std::vector<int>> ranked = {{3, 1, 2}, {0, 1}, {5, 6}, {7, 8}};
  const std::vector<std::vector<int>> relevant = {{2}, {}, {9}, {7, 2}};
  const RecallAtK r = ComputeRecallAtK(ranked, relevant, {1, 2, 3, 10});
  EXPECT_EQ(r.queries, 4);
  EXPECT_EQ(r.judged, 3);
  ASSERT_EQ(r.recall.size(), 4u);
  EXPECT_DOUBLE_EQ(r.recall[0], 1.0 / 3);
  EXPECT_DOUBLE_EQ(r.recall[1], 1.0 / 3);
  EXPECT_DOUBLE_EQ(r.recall[2], 2.0 / 3);
  EXPECT_DOUBLE_EQ(r.recall[3], 2.0 / 3);
  EXPECT_THROW(ComputeRecallAtK(ranked, {{1}}, {1}), InputError);
  EXPECT_THROW(ComputeRecallAtK(ranked, relevant, {0}), InputError);
  EXPECT_EQ(ComputeRecallAtK({}, {}, {5}).recall, (std::vector<double>{0.0}));
}

}  // namespace
}  // namespace dnd
