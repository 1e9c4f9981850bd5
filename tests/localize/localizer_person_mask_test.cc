// Localize's person mask: no keypoint on the masked pixels or within
// LocalizerOptions::person_mask_growth_px of them, so that a crowd's texture does not
// take the keypoint budget from the static scene.
#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

#include "core/error.h"
#include "localize/localizer.h"
#include "tests/localize/test_scene.h"

namespace dnd {
namespace {

class LocalizerPersonMaskTest : public ::testing::Test {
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
  static cv::Mat Render(const Rigid3d& cam_from_world) {
    cv::Mat image;
    scene_->Render(*camera_, cam_from_world, &image);
    return image;
  }
  static test::RoomScene* scene_;
  static Camera* camera_;
  static std::shared_ptr<MapBundle> map_;
};
test::RoomScene* LocalizerPersonMaskTest::scene_ = nullptr;
Camera* LocalizerPersonMaskTest::camera_ = nullptr;
std::shared_ptr<MapBundle> LocalizerPersonMaskTest::map_;

// A "crowd" in front of the room: texture from no mapped surface, at twice the
// room's contrast, over the left `share` of the image; its mask (CV_16U, instance 1).
cv::Mat PasteCrowd(cv::Mat* image, double share) {
  cv::Mat crowd = test::MakeTexture(image->cols, image->rows, 777);
  crowd.convertTo(crowd, CV_8U, 2.0, -128.0);
  cv::cvtColor(crowd, crowd, cv::COLOR_GRAY2BGR);
  const cv::Rect region(0, 0, static_cast<int>(share * image->cols), image->rows);
  crowd(region).copyTo((*image)(region));
  cv::Mat mask(image->size(), CV_16U, cv::Scalar(0));
  mask(region).setTo(1);
  return mask;
}

// Keypoints are detected only where the grown mask leaves room: everything but a
// window masked and grown by g px leaves the window shrunk by g on each side (the
// disc's erosion of a rectangle), so the localiser's query keypoints are exactly
// those of the extractor on that smaller window.
TEST_F(LocalizerPersonMaskTest, KeypointsOnlyOutsideTheGrownMask) {
  const cv::Mat image = Render(QueryPose(0));
  const cv::Rect window(200, 140, 240, 200);
  cv::Mat people(image.size(), CV_8U, cv::Scalar(255));
  people(window).setTo(0);
  for (const int growth : {0, 12}) {
    LocalizerOptions options;
    options.person_mask_growth_px = growth;
    const auto localizer = Localizer::Create(map_, options);
    const LocalizationResult r = localizer->Localize(image, *camera_, people);
    cv::Mat allowed(image.size(), CV_8U, cv::Scalar(0));
    allowed(cv::Rect(window.x + growth, window.y + growth, window.width - 2 * growth, window.height - 2 * growth))
        .setTo(255);
    const int expected = static_cast<int>(ExtractRootSift(image, options.features, allowed).keypoints.size());
    EXPECT_GT(expected, 50) << "growth " << growth;
    EXPECT_EQ(r.num_features, expected) << "growth " << growth;
  }
  // The window grown shut: no keypoint anywhere, reported as such.
  LocalizerOptions closed;
  closed.person_mask_growth_px = 120;
  const LocalizationResult none = Localizer::Create(map_, closed)->Localize(image, *camera_, people);
  EXPECT_FALSE(none.registered);
  EXPECT_EQ(none.num_features, 0);
  EXPECT_NE(none.reason.find("features"), std::string::npos) << none.reason;
}

// A crowd over 60 % of the view holds most of the strongest extrema: unmasked, it
// takes most of a 300-keypoint budget and leaves few correspondences; masked, the
// budget goes to the room and the pose is found within 5 cm / 1 deg with more inliers.
TEST_F(LocalizerPersonMaskTest, MaskedCrowdLeavesTheBudgetToTheRoom) {
  LocalizerOptions options;
  options.features.max_features = 300;
  const auto localizer = Localizer::Create(map_, options);
  for (int i = 0; i < 3; ++i) {
    const Rigid3d gt = QueryPose(i);
    cv::Mat image = Render(gt);
    const cv::Mat people = PasteCrowd(&image, 0.6);
    const LocalizationResult unmasked = localizer->Localize(image, *camera_);
    const LocalizationResult masked = localizer->Localize(image, *camera_, people);
    ASSERT_TRUE(masked.registered) << masked.reason;
    EXPECT_LT(CenterErrorM(masked.cam_from_world, gt), 0.05) << masked.Summary();
    EXPECT_LT(RotationErrorDeg(masked.cam_from_world, gt), 1.0) << masked.Summary();
    EXPECT_GE(masked.num_inliers, 2 * unmasked.num_inliers) << "query " << i << ": " << unmasked.Summary();
  }
}

TEST_F(LocalizerPersonMaskTest, BadMaskThrows) {
  const auto localizer = Localizer::Create(map_, LocalizerOptions{});
  const cv::Mat image = Render(QueryPose(0));
  EXPECT_THROW(localizer->Localize(image, *camera_, cv::Mat(240, 320, CV_8U, cv::Scalar(0))), InputError);
  EXPECT_THROW(localizer->Localize(image, *camera_, cv::Mat(480, 640, CV_8UC3, cv::Scalar(0))), InputError);
  EXPECT_THROW(localizer->Localize(image, *camera_, cv::Mat(480, 640, CV_32F, cv::Scalar(0))), InputError);
  LocalizerOptions bad;
  bad.person_mask_growth_px = -1;
  EXPECT_THROW(Localizer::Create(map_, bad), InputError);
}

}  // namespace
}  // namespace dnd
