#include "mapping/pair_selection.h"

#include <algorithm>

#include <gtest/gtest.h>

#include "core/error.h"
#include "core/features.h"
#include "tests/mapping/mini_scene.h"

namespace dnd {
namespace {

bool Has(const std::vector<std::pair<int, int>>& pairs, int a, int b) {
  return std::find(pairs.begin(), pairs.end(), std::make_pair(std::min(a, b), std::max(a, b))) != pairs.end();
}

TEST(PairSelection, SequentialOverlapOnly) {
  PairSelectionOptions o;
  o.sequential_overlap = 2;
  o.pose_neighbors = 0;
  o.retrieval_neighbors = 0;
  const auto pairs = SelectImagePairs(5, {}, {}, o);
  const std::vector<std::pair<int, int>> expected = {{0, 1}, {0, 2}, {1, 2}, {1, 3}, {2, 3}, {2, 4}, {3, 4}};
  EXPECT_EQ(pairs, expected);
}

TEST(PairSelection, ExhaustiveUpToGivesAllPairsOfSmallSetsOnly) {
  PairSelectionOptions o;
  o.sequential_overlap = 1;
  o.pose_neighbors = 0;
  o.retrieval_neighbors = 0;
  o.exhaustive_up_to = 4;
  const std::vector<std::pair<int, int>> all4 = {{0, 1}, {0, 2}, {0, 3}, {1, 2}, {1, 3}, {2, 3}};
  EXPECT_EQ(SelectImagePairs(4, {}, {}, o), all4);
  const std::vector<std::pair<int, int>> seq5 = {{0, 1}, {1, 2}, {2, 3}, {3, 4}};
  EXPECT_EQ(SelectImagePairs(5, {}, {}, o), seq5);
  o.exhaustive_up_to = -1;
  EXPECT_THROW(SelectImagePairs(4, {}, {}, o), InputError);
}

TEST(PairSelection, PoseNeighboursCloseALoopAndSkipOppositeViews) {
  // A loop: the last view returns to the first one's place and heading.
  std::vector<Rigid3d> poses;
  for (int i = 0; i < 12; ++i) {
    const double a = 2 * M_PI * i / 12;
    poses.push_back(test::MiniLookPose(Eigen::Vector3d(std::cos(a), std::sin(a), 1.5), 0.0, 0.0));
  }
  poses.push_back(test::MiniLookPose(Eigen::Vector3d(1.01, 0.0, 1.5), 0.0, 0.0));
  // A view at the start, looking the other way.
  poses.push_back(test::MiniLookPose(Eigen::Vector3d(1.0, 0.02, 1.5), 180.0, 0.0));
  PairSelectionOptions o;
  o.sequential_overlap = 1;
  o.pose_neighbors = 2;
  o.retrieval_neighbors = 0;
  const auto pairs = SelectImagePairs(static_cast<int>(poses.size()), poses, {}, o);
  EXPECT_TRUE(Has(pairs, 0, 12));   // loop closure by pose
  EXPECT_FALSE(Has(pairs, 0, 13));  // same place, opposite view: not a neighbour
  EXPECT_TRUE(Has(pairs, 12, 13));  // ... except as a sequential pair
  for (const auto& [a, b] : pairs) EXPECT_LT(a, b);
}

TEST(PairSelection, RetrievalPairsFindTheRevisitedPlace) {
  // Images 0 and 9 show the same surface; the others differ.
  const Camera cam = test::MiniCamera(false);
  std::vector<cv::Mat> descriptors;
  FeatureOptions fo;
  fo.max_features = 500;
  std::vector<Rigid3d> poses;
  for (int i = 0; i < 10; ++i) {
    const double yaw = i == 9 ? 0.0 : 36.0 * i;
    poses.push_back(test::MiniLookPose(Eigen::Vector3d(0, 0, 1.5), yaw, 0.0));
  }
  for (const Rigid3d& p : poses) {
    cv::Mat bgr, depth;
    test::RenderMini(cam, p, &bgr, &depth);
    descriptors.push_back(ExtractRootSift(bgr, fo).descriptors);
  }
  PairSelectionOptions o;
  o.sequential_overlap = 1;
  o.pose_neighbors = 0;
  o.retrieval_neighbors = 1;
  o.vocabulary_size = 64;
  const auto pairs = SelectImagePairs(10, {}, descriptors, o);
  EXPECT_TRUE(Has(pairs, 0, 9));
  EXPECT_EQ(pairs, SelectImagePairs(10, {}, descriptors, o));  // deterministic
}

}  // namespace
}  // namespace dnd
