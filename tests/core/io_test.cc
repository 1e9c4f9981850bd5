#include <gtest/gtest.h>

#include <fstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/colorize.h"
#include "core/depth_io.h"
#include "core/error.h"
#include "core/features.h"
#include "core/fs.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

cv::Mat Ramp(int w, int h) {
  cv::Mat d(h, w, CV_32F);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) d.at<float>(y, x) = 0.5f + 0.01f * x + 0.003f * y;
  d.at<float>(0, 0) = 0.f;  // invalid stays invalid
  return d;
}

TEST(DepthIo, KaptureDepthRoundTripIsExact) {
  const auto dir = test::MakeTempDir("depth_io");
  const cv::Mat depth = Ramp(37, 23);
  const std::string path = (dir / "a" / "b.depth").string();
  WriteKaptureDepth(path, depth);
  EXPECT_EQ(fs::file_size(path), 37u * 23u * 4u);
  const cv::Mat back = ReadKaptureDepth(path, 37, 23);
  EXPECT_EQ(cv::norm(back, depth, cv::NORM_INF), 0.0);
}

TEST(DepthIo, WrongSizeNamesTheFile) {
  const auto dir = test::MakeTempDir("depth_io");
  const std::string path = (dir / "x.depth").string();
  WriteKaptureDepth(path, Ramp(10, 10));
  try {
    ReadKaptureDepth(path, 11, 10);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("x.depth"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("400 bytes"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ReadKaptureDepth((dir / "missing.depth").string(), 1, 1), InputError);
}

TEST(DepthIo, Png16RoundTripWithScale) {
  const auto dir = test::MakeTempDir("depth_io");
  const cv::Mat depth = Ramp(20, 10);
  const std::string path = (dir / "d.png").string();
  WriteDepthPng16(path, depth, 5000.0);
  const cv::Mat back = ReadDepthPng16(path, 5000.0);
  EXPECT_EQ(back.at<float>(0, 0), 0.f);
  EXPECT_LE(cv::norm(back, depth, cv::NORM_INF), 0.5 / 5000.0 + 1e-7);
  const auto bytes = EncodeDepthPng16(depth, 1000.0);
  const cv::Mat decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  EXPECT_EQ(decoded.type(), CV_16UC1);
  EXPECT_EQ(decoded.at<uint16_t>(5, 10), static_cast<uint16_t>(std::lround((0.5 + 0.1 + 0.015) * 1000)));
}

// The service's own PNG writer (two deflate parts on two threads above 64 rows):
// every pixel decodes back, at a size that takes both parts, an odd one, and one
// small enough for a single part.
TEST(DepthIo, EncodedPngDecodesToEveryPixelAtAnySize) {
  cv::RNG rng(5);
  for (const cv::Size size : {cv::Size(640, 480), cv::Size(333, 131), cv::Size(7, 3), cv::Size(1, 1)}) {
    cv::Mat depth(size, CV_32F);
    for (int y = 0; y < size.height; ++y)
      for (int x = 0; x < size.width; ++x)
        depth.at<float>(y, x) = (x + y) % 17 == 0 ? 0.f : 0.5f + 0.01f * x + 0.02f * y + rng.uniform(0.f, 0.3f);
    const std::vector<unsigned char> bytes = EncodeDepthPng16(depth, 1000.0);
    const cv::Mat decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    ASSERT_EQ(decoded.type(), CV_16UC1) << size;
    ASSERT_EQ(decoded.size(), size);
    for (int y = 0; y < size.height; ++y)
      for (int x = 0; x < size.width; ++x) {
        const float d = depth.at<float>(y, x);
        ASSERT_EQ(decoded.at<uint16_t>(y, x), d > 0 ? static_cast<uint16_t>(std::lround(double(d) * 1000)) : 0)
            << size << " at " << x << "," << y;
      }
  }
  EXPECT_THROW(EncodeDepthPng16(cv::Mat(), 1000.0), InputError);
}

TEST(DepthIo, MaskRoundTrip) {
  const auto dir = test::MakeTempDir("mask");
  cv::Mat mask(8, 8, CV_16U, cv::Scalar(0));
  mask.at<uint16_t>(3, 4) = 300;
  WriteMask16((dir / "m.png").string(), mask);
  EXPECT_EQ(cv::norm(ReadMask16((dir / "m.png").string()), mask, cv::NORM_INF), 0.0);
  EXPECT_THROW(ReadImage((dir / "none.png").string()), InputError);
}

TEST(Colorize, InvalidIsBlackAndLegendAppended) {
  const cv::Mat depth = Ramp(64, 48);
  ColorizeOptions options;
  options.legend = false;
  const cv::Mat c = ColorizeDepth(depth, options);
  EXPECT_EQ(c.type(), CV_8UC3);
  EXPECT_EQ(c.size(), depth.size());
  EXPECT_EQ(c.at<cv::Vec3b>(0, 0), cv::Vec3b(0, 0, 0));
  EXPECT_NE(c.at<cv::Vec3b>(20, 20), cv::Vec3b(0, 0, 0));
  options.legend = true;
  EXPECT_GT(ColorizeDepth(depth, options).rows, depth.rows);
  EXPECT_TRUE(ColorizeDepth(cv::Mat(), options).empty());
}

TEST(Fs, StagingDirLeavesNothingUnlessCommitted) {
  const auto dir = test::MakeTempDir("staging");
  const fs::path out = dir / "bundle";
  {
    StagingDir staging(out);
    WriteTextFile(staging.path() / "x.txt", "hello");
  }
  EXPECT_FALSE(fs::exists(out));
  EXPECT_EQ(std::distance(fs::directory_iterator(dir), fs::directory_iterator()), 0);
  {
    StagingDir staging(out);
    WriteTextFile(staging.path() / "x.txt", "v2");
    staging.Commit();
  }
  EXPECT_EQ(ReadTextFile(out / "x.txt"), "v2");
}

TEST(Features, RootSiftOnTexturedImage) {
  cv::Mat image(240, 320, CV_8UC3);
  cv::RNG rng(3);
  rng.fill(image, cv::RNG::UNIFORM, 0, 255);
  cv::Mat blurred;
  cv::GaussianBlur(image, blurred, cv::Size(5, 5), 1.5);
  const Features f = ExtractRootSift(blurred);
  ASSERT_GT(f.keypoints.size(), 100u);
  EXPECT_EQ(f.descriptors.cols, 128);
  EXPECT_EQ(f.descriptors.type(), CV_8U);
  const cv::Mat fl = f.DescriptorsFloat();
  EXPECT_NEAR(cv::norm(fl.row(0)), 1.0, 1e-5);
}

// A 640x480 texture with structure at several scales (blurred noise + blobs).
cv::Mat MultiScaleTexture() {
  cv::Mat noise(480, 640, CV_8UC1);
  cv::RNG rng(11);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 255);
  cv::Mat fine, coarse;
  cv::GaussianBlur(noise, fine, cv::Size(0, 0), 1.5);
  cv::GaussianBlur(noise, coarse, cv::Size(0, 0), 6.0);
  cv::normalize(coarse, coarse, 0, 255, cv::NORM_MINMAX);
  cv::Mat image;
  cv::addWeighted(fine, 0.5, coarse, 0.5, 0, image);
  for (int i = 0; i < 40; ++i)
    cv::circle(image, cv::Point(rng.uniform(20, 620), rng.uniform(20, 460)), rng.uniform(3, 25),
               cv::Scalar(rng.uniform(0, 255)), cv::FILLED, cv::LINE_AA);
  return image;
}

// Median distance between matched keypoints of `b` and those of `a` moved by `shift`
// (mutual nearest descriptors); `matched` is their number.
double MedianMatchOffset(const Features& a, const Features& b, const cv::Point2f& shift, int* matched) {
  const cv::Mat fa = a.DescriptorsFloat(), fb = b.DescriptorsFloat();
  const cv::Mat dots = fa * fb.t();
  std::vector<double> offsets;
  for (int i = 0; i < dots.rows; ++i) {
    cv::Point best;
    cv::minMaxLoc(dots.row(i), nullptr, nullptr, nullptr, &best);
    cv::Point back;
    cv::minMaxLoc(dots.col(best.x), nullptr, nullptr, nullptr, &back);
    if (back.y != i || dots.at<float>(i, best.x) < 0.9f) continue;
    offsets.push_back(cv::norm(b.keypoints[best.x].pt - (a.keypoints[i].pt + shift)));
  }
  *matched = static_cast<int>(offsets.size());
  if (offsets.empty()) return 1e9;
  std::nth_element(offsets.begin(), offsets.begin() + offsets.size() / 2, offsets.end());
  return offsets[offsets.size() / 2];
}

// first_octave 0 (SIFT on the halved image, keypoints scaled back) finds a database
// image in its own shifted copy, at the shifted place: an odd shift (3, 5) moves
// the halved images by half a pixel, so a wrong mapping back shows as an offset.
TEST(Features, FirstOctaveZeroMatchesAShiftedCopyAtTheShiftedPlace) {
  const cv::Mat image = MultiScaleTexture();
  cv::Mat shifted;
  const cv::Mat translate = (cv::Mat_<double>(2, 3) << 1, 0, 3, 0, 1, 5);
  cv::warpAffine(image, shifted, translate, image.size(), cv::INTER_NEAREST, cv::BORDER_REFLECT);
  FeatureOptions options;
  options.first_octave = 0;
  const Features a = ExtractRootSift(image, options), b = ExtractRootSift(shifted, options);
  ASSERT_GT(a.keypoints.size(), 200u);
  for (const cv::KeyPoint& kp : a.keypoints) {
    ASSERT_GE(static_cast<int8_t>(kp.octave & 255), 0) << "no keypoint below the image's resolution";
    ASSERT_TRUE(kp.pt.x >= 0 && kp.pt.y >= 0 && kp.pt.x < image.cols && kp.pt.y < image.rows);
  }
  int matched = 0;
  const double offset = MedianMatchOffset(a, b, cv::Point2f(3, 5), &matched);
  EXPECT_GT(matched, static_cast<int>(a.keypoints.size() / 2));
  EXPECT_LT(offset, 0.3);
  // An unmoved copy matches itself exactly.
  const double self = MedianMatchOffset(a, ExtractRootSift(image, options), cv::Point2f(0, 0), &matched);
  EXPECT_GE(matched, static_cast<int>(0.95 * a.keypoints.size()));
  EXPECT_LT(self, 1e-4);
}

// The same keypoints as the doubled first octave's at octaves >= 0 (OpenCV places
// those 0.25 px right and down of ours, see ExtractRootSift), fewer and cheaper, and
// descriptors that match them.
TEST(Features, FirstOctaveZeroAgreesWithTheDoubledFirstOctave) {
  const cv::Mat image = MultiScaleTexture();
  FeatureOptions zero, doubled;
  zero.first_octave = 0;
  doubled.first_octave = -1;
  zero.max_features = doubled.max_features = 0;
  const Features a = ExtractRootSift(image, zero), b = ExtractRootSift(image, doubled);
  EXPECT_LT(a.keypoints.size(), b.keypoints.size());
  int matched = 0;
  const double offset = MedianMatchOffset(a, b, cv::Point2f(0.25f, 0.25f), &matched);
  EXPECT_GT(matched, static_cast<int>(a.keypoints.size() / 2));
  EXPECT_LT(offset, 0.3);
  // Below double_below_long_side (640) the image is doubled whatever first_octave says.
  cv::Mat small;
  cv::resize(image, small, cv::Size(320, 240), 0, 0, cv::INTER_AREA);
  const Features s0 = ExtractRootSift(small, zero), s1 = ExtractRootSift(small, doubled);
  ASSERT_EQ(s0.keypoints.size(), s1.keypoints.size());
  EXPECT_EQ(cv::norm(s0.descriptors, s1.descriptors, cv::NORM_L1), 0.0);
  zero.double_below_long_side = 0;
  EXPECT_LT(ExtractRootSift(small, zero).keypoints.size(), s1.keypoints.size());
  FeatureOptions bad;
  bad.first_octave = 1;
  EXPECT_THROW(ExtractRootSift(image, bad), InputError);
}

}  // namespace
}  // namespace dnd
