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

}  // namespace
}  // namespace dnd
