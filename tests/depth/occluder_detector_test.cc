// The optional person detector on the real TUM walking frame (two people).
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/fs.h"
#include "depth/people/person_detector.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

fs::path FirstFile(const fs::path& dir) {
  for (const auto& entry : fs::directory_iterator(dir)) return entry.path();
  return {};
}

TEST(OccluderDetector, FindsTheTwoPeopleOnTheWalkingFrame) {
  const fs::path data = test::SharedDataDir();
  DND_REQUIRE_SHARED_DATA(data);
  const fs::path frame = data / "tum_fr3_walking_frame";
  const fs::path model = data.parent_path() / "models" / "yolo-fastest-1.1-body";
  if (!fs::is_directory(frame) || !fs::is_directory(model)) GTEST_SKIP() << "walking frame or detector model absent";
  const cv::Mat image = ReadImage(FirstFile(frame / "rgb").string());
  // The frame's mask: 0 = person, 255 = background.
  const cv::Mat person = cv::imread(FirstFile(frame / "mask").string(), cv::IMREAD_GRAYSCALE) == 0;
  ASSERT_EQ(person.size(), image.size());

  PersonDetectorOptions options;
  options.model_dir = model.string();
  PersonDetector detector(options);
  const std::vector<PersonBox> boxes = detector.Detect(image);
  ASSERT_EQ(boxes.size(), 2u);
  cv::Mat covered(image.size(), CV_8U, cv::Scalar(0));
  for (const PersonBox& b : boxes) {
    EXPECT_GT(b.confidence, 0.9);
    const cv::Rect r = cv::Rect(b.box) & cv::Rect(0, 0, image.cols, image.rows);
    // Each box is mostly person.
    EXPECT_GT(cv::countNonZero(person(r)), 0.3 * r.area());
    covered(r).setTo(255);
  }
  // Together the boxes cover nearly all person pixels.
  EXPECT_GT(cv::countNonZero(person & covered), 0.85 * cv::countNonZero(person));

  const cv::Mat instances = BoxesToInstanceMask(boxes, image.size());
  double max_label = 0;
  cv::minMaxLoc(instances, nullptr, &max_label);
  EXPECT_EQ(max_label, 2.0);
}

TEST(OccluderDetector, BoxMaskNearerPersonWins) {
  std::vector<PersonBox> boxes = {{cv::Rect2d(10, 10, 20, 40), 0.9}, {cv::Rect2d(20, 20, 20, 40), 0.8}};
  const cv::Mat mask = BoxesToInstanceMask(boxes, {80, 80});
  EXPECT_EQ(mask.at<uint16_t>(25, 25), 2);  // box 2's bottom (y = 60) is lower: nearer
  EXPECT_EQ(mask.at<uint16_t>(12, 12), 1);
  EXPECT_EQ(mask.at<uint16_t>(70, 70), 0);
}

TEST(OccluderDetector, MissingModelIsAnInputError) {
  PersonDetectorOptions options;
  options.model_dir = "/nonexistent/detector";
  EXPECT_THROW(PersonDetector detector(options), InputError);
  options.model_dir = "";
  EXPECT_THROW(PersonDetector detector(options), InputError);
}

}  // namespace
}  // namespace dnd
