#include "localize/retrieval.h"

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/localize/test_scene.h"

namespace dnd {
namespace {

class RetrievalTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scene_ = new test::RoomScene(test::RoomScene::Make(3));
    camera_ = new Camera(Camera::Pinhole(640, 480, 500, 500, 319.5, 239.5));
    poses_ = new std::vector<Rigid3d>(test::RingPoses(12, 1.0, 1.5));
    descriptors_ = new std::vector<cv::Mat>();
    for (const Rigid3d& pose : *poses_) {
      cv::Mat image;
      scene_->Render(*camera_, pose, &image);
      descriptors_->push_back(ExtractRootSift(image).descriptors);
    }
  }
  static void TearDownTestSuite() {
    delete scene_;
    delete camera_;
    delete poses_;
    delete descriptors_;
  }
  static test::RoomScene* scene_;
  static Camera* camera_;
  static std::vector<Rigid3d>* poses_;
  static std::vector<cv::Mat>* descriptors_;
};
test::RoomScene* RetrievalTest::scene_ = nullptr;
Camera* RetrievalTest::camera_ = nullptr;
std::vector<Rigid3d>* RetrievalTest::poses_ = nullptr;
std::vector<cv::Mat>* RetrievalTest::descriptors_ = nullptr;

TEST_F(RetrievalTest, DatabaseImageRetrievesItselfFirst) {
  RetrievalOptions with_pca;
  with_pca.vocabulary_size = 64;
  with_pca.pca_min_images = 0;
  for (const RetrievalOptions& options : {RetrievalOptions{}, with_pca}) {
  auto index = RetrievalIndex::Create(options);
  index->Build(*descriptors_);
  ASSERT_EQ(index->NumImages(), 12);
  // Default: small database, raw VLAD; with PCA: clamped to N - 1 dimensions.
  EXPECT_EQ(index->Dimensions(), options.pca_min_images == 0 ? 11 : 256 * 128);
  for (int i = 0; i < 12; ++i) {
    const auto top = index->Query((*descriptors_)[i], 5);
    ASSERT_EQ(top.size(), 5u);
    EXPECT_EQ(top[0].image_index, i);
    EXPECT_NEAR(top[0].score, 1.0, 1e-4);
    for (size_t k = 1; k < top.size(); ++k) EXPECT_LE(top[k].score, top[k - 1].score);
  }
  }
}

// The PCA learned on a bounded sample of the database (max_pca_images, evenly spread):
// its dimensions are those of the sample (M - 1), every database image, sampled or
// not, still retrieves itself first, and a cap of at least N changes nothing.
TEST_F(RetrievalTest, PcaOnASampleOfTheDatabase) {
  RetrievalOptions options;
  options.vocabulary_size = 64;
  options.pca_min_images = 0;
  options.whiten = false;
  RetrievalOptions sampled = options;
  sampled.max_pca_images = 8;  // of 12
  auto index = RetrievalIndex::Create(sampled);
  index->Build(*descriptors_);
  EXPECT_EQ(index->Dimensions(), 7);
  for (int i = 0; i < 12; ++i) EXPECT_EQ(index->Query((*descriptors_)[i], 1)[0].image_index, i) << i;
  RetrievalOptions capped_at_n = options;
  capped_at_n.max_pca_images = 12;
  auto all = RetrievalIndex::Create(options), at_n = RetrievalIndex::Create(capped_at_n);
  all->Build(*descriptors_);
  at_n->Build(*descriptors_);
  EXPECT_EQ(all->Serialize(), at_n->Serialize());
  options.max_pca_images = 1;
  EXPECT_THROW(RetrievalIndex::Create(options), InputError);
}

TEST_F(RetrievalTest, NovelViewRetrievesANeighbour) {
  // Raw VLAD, PCA and PCA + whitening must all put an adjacent database view in the
  // top 2 for a view half-way between two.
  for (int pca : {0, 1, 2}) {
    RetrievalOptions options;
    options.vocabulary_size = 64;  // keeps the test fast
    options.pca_min_images = pca == 0 ? 1000 : 0;
    options.whiten = pca == 2;
    auto index = RetrievalIndex::Create(options);
    index->Build(*descriptors_);
    int hits = 0;
    for (int i = 0; i < 12; i += 3) {
      const double yaw = 2.0 * M_PI * (i + 0.4) / 12;
      const Rigid3d pose = test::LookingPose(Eigen::Vector3d(0.8 * std::cos(yaw), 0.8 * std::sin(yaw), 1.4), yaw);
      cv::Mat image;
      scene_->Render(*camera_, pose, &image);
      const auto top = index->Query(ExtractRootSift(image).descriptors, 2);
      bool hit = false;
      for (const auto& m : top) hit |= (m.image_index == i || m.image_index == (i + 1) % 12);
      hits += hit;
    }
    EXPECT_EQ(hits, 4) << "pca/whitening variant " << pca;
  }
}

TEST_F(RetrievalTest, SerializationRoundTripAndDeterminism) {
  RetrievalOptions options;
  options.seed = 9;
  options.vocabulary_size = 64;
  auto a = RetrievalIndex::Create(options);
  a->Build(*descriptors_);
  auto b = RetrievalIndex::Create(options);
  b->Build(*descriptors_);
  const std::vector<uint8_t> blob = a->Serialize();
  EXPECT_EQ(blob, b->Serialize());  // same seed, same bytes
  auto loaded = RetrievalIndex::Deserialize(blob, "retrieval.bin");
  EXPECT_EQ(loaded->NumImages(), a->NumImages());
  EXPECT_EQ(loaded->Describe((*descriptors_)[4]), a->Describe((*descriptors_)[4]));

  std::vector<uint8_t> truncated(blob.begin(), blob.begin() + blob.size() / 2);
  EXPECT_THROW(RetrievalIndex::Deserialize(truncated, "retrieval.bin"), InputError);
  std::vector<uint8_t> garbage(blob.size(), 7);
  EXPECT_THROW(RetrievalIndex::Deserialize(garbage, "retrieval.bin"), InputError);
  EXPECT_THROW(RetrievalIndex::Deserialize({}, "retrieval.bin"), InputError);
}

TEST_F(RetrievalTest, MapBundleIndexAndErrors) {
  MapBundle map;
  for (int i = 0; i < 12; ++i) {
    MapImage image;
    image.name = std::to_string(i);
    image.descriptors = (*descriptors_)[i];
    map.images.push_back(image);
  }
  EXPECT_THROW(LoadRetrievalIndex(map), InputError);  // no index yet
  RetrievalOptions small;
  small.vocabulary_size = 32;
  BuildRetrievalIndex(&map, small);
  EXPECT_EQ(map.info["retrieval"]["method"], "vlad");
  auto index = LoadRetrievalIndex(map);
  EXPECT_EQ(index->Query(map.images[7].descriptors, 1)[0].image_index, 7);
  map.images.pop_back();
  EXPECT_THROW(LoadRetrievalIndex(map), InputError);  // stale index
  MapBundle empty;
  EXPECT_THROW(BuildRetrievalIndex(&empty), InputError);
  RetrievalOptions bad;
  bad.vocabulary_size = 0;
  std::string why;
  EXPECT_FALSE(bad.Check(&why));
  EXPECT_THROW(RetrievalIndex::Create(bad), InputError);
}

}  // namespace
}  // namespace dnd
