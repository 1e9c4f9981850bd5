#include "localize/localizer.h"

#include <functional>

#include <tbb/parallel_for.h>

#include <gtest/gtest.h>

#include "core/error.h"
#include "mapping/build_map.h"
#include "tests/localize/test_scene.h"

namespace dnd {
namespace {

// Database: 24 views on a ring, distorted TUM fr1 camera. Queries: new positions
// (smaller radius, lower, yaw between database views).
class LocalizerTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    scene_ = new test::RoomScene(test::RoomScene::Make(5));
    camera_ = new Camera(test::TumFr1Camera());
    map_ = std::make_shared<MapBundle>(test::BuildRoomMap(*scene_, *camera_, test::RingPoses(24, 1.0, 1.5)));
  }
  static void TearDownTestSuite() {
    delete scene_;
    delete camera_;
    map_.reset();
  }
  static Rigid3d QueryPose(int i) {
    const double yaw = 2.0 * M_PI * (i * 5 + 0.5) / 24;
    return test::LookingPose(Eigen::Vector3d(0.7 * std::cos(yaw), 0.7 * std::sin(yaw), 1.35), yaw + 0.05, 0.1);
  }
  static test::RoomScene* scene_;
  static Camera* camera_;
  static std::shared_ptr<MapBundle> map_;
};
test::RoomScene* LocalizerTest::scene_ = nullptr;
Camera* LocalizerTest::camera_ = nullptr;
std::shared_ptr<MapBundle> LocalizerTest::map_;

TEST_F(LocalizerTest, LocalisesNovelViewsWithin5cm1deg) {
  auto localizer = Localizer::Create(map_, LocalizerOptions{});
  for (int i = 0; i < 4; ++i) {
    const Rigid3d gt = QueryPose(i);
    cv::Mat image;
    scene_->Render(*camera_, gt, &image);
    const LocalizationResult r = localizer->Localize(image, *camera_);
    ASSERT_TRUE(r.registered) << r.reason;
    EXPECT_LT(CenterErrorM(r.cam_from_world, gt), 0.05) << r.Summary();
    EXPECT_LT(RotationErrorDeg(r.cam_from_world, gt), 1.0) << r.Summary();
    EXPECT_EQ(r.retrieved.size(), 5u);
    EXPECT_GE(r.num_inliers, 50);
    EXPECT_LT(r.reprojection_error_px, 2.0);
    EXPECT_GT(r.covariance.trace(), 0.0);
    for (const char* stage : {"features", "retrieval", "matching", "ransac", "refinement", "total"}) {
      EXPECT_TRUE(r.timing_ms.count(stage)) << stage;
    }
    const nlohmann::json j = r.ToJson();
    EXPECT_TRUE(j["registered"].get<bool>());
    EXPECT_TRUE(j.contains("pose"));
  }
}

// Maps are built with the doubled first octave (MapBuildOptions' default) and
// 640x480 queries are extracted at octave 0 against them, whatever the bundle
// records: the manifest of `dnd map` (first_octave -1) and one from before the
// option (no first_octave: also doubled). --query-first-octave -1 gives the doubled
// extractor back.
TEST_F(LocalizerTest, DoubledOctaveMapLocalisesOctaveZeroQueries) {
  const FeatureOptions doubled = MapFeatureOptions();
  ASSERT_EQ(doubled.first_octave, -1);
  FeatureOptions zero;
  ASSERT_EQ(LocalizerOptions{}.features.first_octave, 0);
  std::vector<Rigid3d> poses = test::RingPoses(24, 1.0, 1.5);
  poses.resize(8);  // the ring's first third, around query 0
  auto map = std::make_shared<MapBundle>(test::BuildRoomMap(*scene_, *camera_, poses, doubled));
  const Rigid3d gt = QueryPose(0);
  cv::Mat image;
  scene_->Render(*camera_, gt, &image);
  const int zero_features = static_cast<int>(ExtractRootSift(image, zero).keypoints.size());
  const int doubled_features = static_cast<int>(ExtractRootSift(image, doubled).keypoints.size());
  ASSERT_NE(zero_features, doubled_features);
  const nlohmann::json manifests[] = {
      {{"max_features", doubled.max_features}, {"first_octave", -1}, {"double_below_long_side", 640}},
      {{"max_features", doubled.max_features}}};  // before the option
  for (const nlohmann::json& recorded : manifests) {
    map->info["options"]["features"] = recorded;
    FeatureOptions map_features;
    ASSERT_TRUE(RecordedOctaves(*map, &map_features));
    EXPECT_EQ(map_features.first_octave, -1);
    const LocalizationResult r = Localizer::Create(map, LocalizerOptions{})->Localize(image, *camera_);
    ASSERT_TRUE(r.registered) << r.reason << " " << recorded.dump();
    EXPECT_LT(CenterErrorM(r.cam_from_world, gt), 0.05) << r.Summary();
    EXPECT_LT(RotationErrorDeg(r.cam_from_world, gt), 1.0) << r.Summary();
    EXPECT_GE(r.num_inliers, 50) << r.Summary();
    EXPECT_EQ(r.num_features, zero_features) << recorded.dump();
  }
  LocalizerOptions query_doubled;
  query_doubled.features.first_octave = -1;
  const LocalizationResult r = Localizer::Create(map, query_doubled)->Localize(image, *camera_);
  ASSERT_TRUE(r.registered) << r.reason;
  EXPECT_LT(CenterErrorM(r.cam_from_world, gt), 0.05) << r.Summary();
  EXPECT_EQ(r.num_features, doubled_features);
}

// A 640x480 query that octave 0 leaves unregistered is extracted again at the
// doubled octave and localised once more (LocalizerOptions::doubled_octave_retry);
// one whose octave-0 pose is refused by the verification is not (more keypoints of
// the same view would be asked to overturn the refusal).
TEST_F(LocalizerTest, UnregisteredOctaveZeroQueryIsRetriedAtTheDoubledOctave) {
  std::vector<Rigid3d> poses = test::RingPoses(24, 1.0, 1.5);
  poses.resize(8);
  auto map = std::make_shared<MapBundle>(test::BuildRoomMap(*scene_, *camera_, poses, MapFeatureOptions()));
  const Rigid3d gt = QueryPose(0);
  cv::Mat image;
  scene_->Render(*camera_, gt, &image);
  LocalizerOptions once;
  once.doubled_octave_retry = false;
  LocalizerOptions doubled_once = once;
  doubled_once.features.first_octave = -1;
  const LocalizationResult zero = Localizer::Create(map, once)->Localize(image, *camera_);
  const LocalizationResult doubled = Localizer::Create(map, doubled_once)->Localize(image, *camera_);
  ASSERT_TRUE(zero.registered && doubled.registered) << zero.reason << " / " << doubled.reason;
  ASSERT_GT(doubled.num_inliers, zero.num_inliers + 20) << "the doubled octave must give more inliers here";
  // Between the two counts, octave 0 fails and the doubled octave registers.
  LocalizerOptions strict;
  strict.min_inliers = (zero.num_inliers + doubled.num_inliers) / 2;
  LocalizerOptions strict_once = strict;
  strict_once.doubled_octave_retry = false;
  const LocalizationResult without = Localizer::Create(map, strict_once)->Localize(image, *camera_);
  EXPECT_FALSE(without.registered) << without.Summary();
  const LocalizationResult with = Localizer::Create(map, strict)->Localize(image, *camera_);
  ASSERT_TRUE(with.registered) << with.reason;
  EXPECT_EQ(with.query_first_octave, -1);
  EXPECT_EQ(with.num_features, doubled.num_features);
  EXPECT_EQ(with.fallback_reason.rfind("octave 0: ", 0), 0u) << with.fallback_reason;
  EXPECT_LT(CenterErrorM(with.cam_from_world, gt), 0.05) << with.Summary();
  EXPECT_EQ(with.ToJson()["query_first_octave"].get<int>(), -1);
  // The retry counts only with retry_min_inliers.
  LocalizerOptions demanding = strict;
  demanding.retry_min_inliers = doubled.num_inliers + 1;
  demanding.verification.min_confidence = 0.0;
  const LocalizationResult short_of_good = Localizer::Create(map, demanding)->Localize(image, *camera_);
  EXPECT_FALSE(short_of_good.registered) << short_of_good.Summary();
  EXPECT_EQ(short_of_good.query_first_octave, 0);
  EXPECT_NE(short_of_good.reason.find("; doubled octave: "), std::string::npos) << short_of_good.reason;
  // Refused at octave 0: no retry.
  LocalizerOptions refusing;
  refusing.verification.min_confidence = 1.0;
  refusing.verification.good_inliers = 100000;
  const LocalizationResult refused = Localizer::Create(map, refusing)->Localize(image, *camera_);
  ASSERT_FALSE(refused.registered);
  EXPECT_TRUE(refused.refused_pose_valid) << refused.reason;
  EXPECT_EQ(refused.query_first_octave, 0);
  EXPECT_EQ(refused.num_features, zero.num_features);
}

TEST_F(LocalizerTest, ConcurrentQueriesMatchSequentialOnes) {
  auto localizer = Localizer::Create(map_, LocalizerOptions{});
  std::vector<cv::Mat> images(3);
  for (int i = 0; i < 3; ++i) scene_->Render(*camera_, QueryPose(i), &images[i]);
  std::vector<LocalizationResult> sequential(3), parallel(3);
  for (int i = 0; i < 3; ++i) sequential[i] = localizer->Localize(images[i], *camera_);
  tbb::parallel_for(0, 3, [&](int i) { parallel[i] = localizer->Localize(images[i], *camera_); });
  for (int i = 0; i < 3; ++i) {
    ASSERT_TRUE(parallel[i].registered);
    EXPECT_EQ(parallel[i].num_inliers, sequential[i].num_inliers);
    EXPECT_EQ(parallel[i].cam_from_world.translation, sequential[i].cam_from_world.translation);
  }
}

// Two localisers built from one map (their FLANN forests built separately), with
// queries and matching running in parallel, give bit-identical results: the forests
// are seeded (Debian's libflann seeded them from std::random_device, so runs of
// `dnd localize` differed) and the per-image matches merge in retrieval order.
TEST_F(LocalizerTest, TwoLocalizersOnOneMapAgreeBitForBit) {
  LocalizerOptions options;
  options.matching.exhaustive_max_pairs = 0;  // FLANN for every image, the randomised path
  auto first = Localizer::Create(map_, options);
  auto second = Localizer::Create(map_, options);
  constexpr int kQueries = 4;
  std::vector<cv::Mat> images(kQueries);
  for (int i = 0; i < kQueries; ++i) scene_->Render(*camera_, QueryPose(i), &images[i]);
  std::vector<LocalizationResult> a(kQueries), b(kQueries);
  tbb::parallel_for(0, kQueries, [&](int i) { a[i] = first->Localize(images[i], *camera_); });
  tbb::parallel_for(0, kQueries, [&](int i) { b[i] = second->Localize(images[i], *camera_); });
  for (int i = 0; i < kQueries; ++i) {
    ASSERT_TRUE(a[i].registered) << a[i].reason;
    nlohmann::json ja = a[i].ToJson(), jb = b[i].ToJson();
    ja.erase("timing_ms");
    jb.erase("timing_ms");
    EXPECT_EQ(ja.dump(), jb.dump()) << "query " << i;
    EXPECT_EQ(a[i].matches_per_image, b[i].matches_per_image);
    EXPECT_EQ(a[i].cam_from_world.rotation.coeffs(), b[i].cam_from_world.rotation.coeffs());
    EXPECT_EQ(a[i].cam_from_world.translation, b[i].cam_from_world.translation);
  }
}

TEST_F(LocalizerTest, UnlocalisableFrameIsReportedNotPosed) {
  auto localizer = Localizer::Create(map_, LocalizerOptions{});
  // A textured image from elsewhere (another room's texture, never mapped).
  cv::Mat foreign = test::MakeTexture(640, 480, 424242);
  cv::cvtColor(foreign, foreign, cv::COLOR_GRAY2BGR);
  const LocalizationResult r = localizer->Localize(foreign, *camera_);
  EXPECT_FALSE(r.registered);
  EXPECT_FALSE(r.reason.empty());
  EXPECT_FALSE(r.ToJson().contains("pose"));
  // A blank frame has no features at all.
  const LocalizationResult blank = localizer->Localize(cv::Mat(480, 640, CV_8UC3, cv::Scalar(90, 90, 90)), *camera_);
  EXPECT_FALSE(blank.registered);
  EXPECT_NE(blank.reason.find("features"), std::string::npos);
}

TEST_F(LocalizerTest, BadInputThrows) {
  auto localizer = Localizer::Create(map_, LocalizerOptions{});
  EXPECT_THROW(localizer->Localize(cv::Mat(), *camera_), InputError);
  EXPECT_THROW(localizer->Localize(cv::Mat(240, 320, CV_8UC3, cv::Scalar(0)), *camera_), InputError);
  auto no_index = std::make_shared<MapBundle>(*map_);
  no_index->retrieval_blob.clear();
  EXPECT_THROW(Localizer::Create(no_index, LocalizerOptions{}), InputError);
  EXPECT_THROW(Localizer::Create(std::make_shared<MapBundle>(), LocalizerOptions{}), InputError);
  LocalizerOptions bad;
  bad.retrieval.top_k = 0;
  EXPECT_THROW(Localizer::Create(map_, bad), InputError);
  LocalizerOptions bad_matching;
  bad_matching.matching.mutual_checks = -1;
  EXPECT_THROW(Localizer::Create(map_, bad_matching), InputError);
  // The runner-up and active-search options are checked too.
  const std::vector<std::function<void(LocalizerOptions*)>> bad_options = {
      [](LocalizerOptions* o) { o->pose.ransac.max_alternatives = -1; },
      [](LocalizerOptions* o) { o->active_search.min_alternative_inlier_fraction = 1.5; },
      [](LocalizerOptions* o) { o->active_search.words = -1; },
      [](LocalizerOptions* o) { o->active_search.skip_inliers = -1; },
      [](LocalizerOptions* o) { o->active_search.radius_deg = 50; },
      [](LocalizerOptions* o) { o->active_search.initial_radius_deg = 0; },
  };
  for (size_t i = 0; i < bad_options.size(); ++i) {
    LocalizerOptions o;
    bad_options[i](&o);
    EXPECT_THROW(Localizer::Create(map_, o), InputError) << "option " << i;
  }
}

}  // namespace
}  // namespace dnd
