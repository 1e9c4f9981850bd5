#include <gtest/gtest.h>

#include <cstdlib>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <zlib.h>

#include "core/image_decode.h"
#include "core/png_decode.h"
#include "tests/core/png_chunks.h"

namespace dnd {
namespace {

using test::PutBigEndian32;
using test::PutChunk;

int PaethPredictor(int a, int b, int c) {
  const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
}

// A PNG written by the specification's own formulas (not OpenCV's encoder), so that
// every filter type is exercised: row y uses filter (y + first_filter) % 5.
// `samples` holds the raw PNG samples of each row (RGB order, big-endian 16-bit).
struct PngSpec {
  int width = 0, height = 0, bit_depth = 8, colour_type = 2, interlace = 0, first_filter = 0;
  std::vector<std::vector<unsigned char>> extra_chunks_before_idat;  // whole chunks, already framed
  int idat_chunk_bytes = 1000;  // the stream split over several IDAT chunks, as libpng writes it
};

std::vector<unsigned char> WritePng(const PngSpec& spec, const std::vector<std::vector<unsigned char>>& samples) {
  const int channels = spec.colour_type == 0 || spec.colour_type == 3 ? 1 : spec.colour_type == 2 ? 3 : 4;
  const int bpp = channels * spec.bit_depth / 8;
  const std::size_t stride = static_cast<std::size_t>(spec.width) * bpp;
  std::vector<unsigned char> filtered;
  std::vector<unsigned char> prior(stride, 0);
  for (int y = 0; y < spec.height; ++y) {
    const int filter = (y + spec.first_filter) % 5;
    filtered.push_back(static_cast<unsigned char>(filter));
    const std::vector<unsigned char>& x = samples[y];
    for (std::size_t i = 0; i < stride; ++i) {
      const int a = i >= static_cast<std::size_t>(bpp) ? x[i - bpp] : 0, b = prior[i];
      const int c = i >= static_cast<std::size_t>(bpp) ? prior[i - bpp] : 0;
      const int predicted = filter == 0 ? 0 : filter == 1 ? a : filter == 2 ? b : filter == 3 ? (a + b) / 2
                                                                                           : PaethPredictor(a, b, c);
      filtered.push_back(static_cast<unsigned char>(x[i] - predicted));
    }
    prior = x;
  }
  uLongf compressed_size = compressBound(static_cast<uLong>(filtered.size()));
  std::vector<unsigned char> compressed(compressed_size);
  compress2(compressed.data(), &compressed_size, filtered.data(), static_cast<uLong>(filtered.size()), 6);
  compressed.resize(compressed_size);

  std::vector<unsigned char> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<unsigned char> ihdr;
  PutBigEndian32(&ihdr, spec.width);
  PutBigEndian32(&ihdr, spec.height);
  ihdr.insert(ihdr.end(), {static_cast<unsigned char>(spec.bit_depth), static_cast<unsigned char>(spec.colour_type),
                           0, 0, static_cast<unsigned char>(spec.interlace)});
  PutChunk(&png, "IHDR", ihdr);
  for (const auto& chunk : spec.extra_chunks_before_idat) png.insert(png.end(), chunk.begin(), chunk.end());
  for (std::size_t at = 0; at < compressed.size(); at += spec.idat_chunk_bytes) {
    const std::size_t end = std::min(compressed.size(), at + spec.idat_chunk_bytes);
    PutChunk(&png, "IDAT", std::vector<unsigned char>(compressed.begin() + at, compressed.begin() + end));
  }
  PutChunk(&png, "IEND", {});
  return png;
}

// Samples with every byte value and sharp steps, so that every predictor's branch
// (and the wrap-around of the byte sums) is taken.
std::vector<std::vector<unsigned char>> NoisySamples(int width, int height, int bytes_per_pixel, unsigned seed) {
  cv::RNG rng(seed);
  std::vector<std::vector<unsigned char>> rows(height, std::vector<unsigned char>(width * bytes_per_pixel));
  for (int y = 0; y < height; ++y)
    for (int i = 0; i < width * bytes_per_pixel; ++i)
      rows[y][i] = (i / bytes_per_pixel + y) % 7 < 3 ? static_cast<unsigned char>(rng.uniform(0, 256))
                                                      : static_cast<unsigned char>((i * 37 + y * 11) & 0xff);
  return rows;
}

cv::Mat OpenCvDecode(const std::vector<unsigned char>& png, int flags) {
  return cv::imdecode(cv::Mat(1, static_cast<int>(png.size()), CV_8U, const_cast<unsigned char*>(png.data())), flags);
}

bool SamePixels(const cv::Mat& a, const cv::Mat& b) {
  return a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
}

TEST(PngDecode, EveryFilterAndPixelFormatDecodesAsOpenCvDoes) {
  struct Format {
    int bit_depth, colour_type, bytes_per_pixel;
  };
  for (const Format f : {Format{8, 0, 1}, Format{8, 2, 3}, Format{8, 6, 4}, Format{16, 0, 2}})
    for (int first_filter = 0; first_filter < 5; ++first_filter) {
      PngSpec spec;
      spec.width = 37;
      spec.height = 23;
      spec.bit_depth = f.bit_depth;
      spec.colour_type = f.colour_type;
      spec.first_filter = first_filter;
      const auto png = WritePng(spec, NoisySamples(spec.width, spec.height, f.bytes_per_pixel, 7 + first_filter));
      SCOPED_TRACE(testing::Message() << "bit depth " << f.bit_depth << ", colour type " << f.colour_type
                                      << ", first filter " << first_filter);
      const cv::Mat unchanged = DecodeCommonPng(png.data(), png.size(), PngRead::kUnchanged);
      ASSERT_FALSE(unchanged.empty());
      EXPECT_TRUE(SamePixels(unchanged, OpenCvDecode(png, cv::IMREAD_UNCHANGED)));
      const cv::Mat colour = DecodeCommonPng(png.data(), png.size(), PngRead::kColor);
      if (f.bit_depth == 16) {
        EXPECT_TRUE(colour.empty()) << "16-bit to 8-bit BGR is left to OpenCV";
      } else {
        ASSERT_FALSE(colour.empty());
        EXPECT_TRUE(SamePixels(colour, OpenCvDecode(png, cv::IMREAD_COLOR)));
      }
    }
}

TEST(PngDecode, OpenCvsOwnPngsDecodeToTheSamePixels) {
  cv::Mat bgr(240, 320, CV_8UC3), bgra(31, 17, CV_8UC4), depth(48, 64, CV_16UC1);
  cv::randu(bgr, 0, 256);
  bgr(cv::Rect(0, 0, 160, 240)).setTo(cv::Scalar(10, 200, 30));  // smooth half: other filters
  cv::randu(bgra, 0, 256);
  cv::randu(depth, 0, 65536);
  for (const cv::Mat& image : {bgr, bgra, depth}) {
    std::vector<unsigned char> png;
    ASSERT_TRUE(cv::imencode(".png", image, png));
    const cv::Mat fast = DecodeCommonPng(png.data(), png.size(), PngRead::kUnchanged);
    EXPECT_TRUE(SamePixels(fast, image));
  }
}

TEST(PngDecode, WhatTheFastPathDoesNotReadIsLeftToOpenCv) {
  PngSpec base;
  base.width = 16;
  base.height = 9;
  const auto samples = NoisySamples(base.width, base.height, 3, 1);
  const auto good = WritePng(base, samples);
  ASSERT_FALSE(DecodeCommonPng(good.data(), good.size(), PngRead::kColor).empty());

  std::vector<unsigned char> text;
  const std::string comment("Comment\0made by a test", 22);  // keyword, NUL, text
  PutChunk(&text, "tEXt", std::vector<unsigned char>(comment.begin(), comment.end()));
  PngSpec with_text = base;
  with_text.extra_chunks_before_idat = {text};
  const auto texted = WritePng(with_text, samples);
  EXPECT_TRUE(SamePixels(DecodeCommonPng(texted.data(), texted.size(), PngRead::kColor),
                         OpenCvDecode(good, cv::IMREAD_COLOR)))
      << "a text chunk changes no pixel";

  std::vector<unsigned char> gamma;
  PutChunk(&gamma, "gAMA", {0, 0, 0xb1, 0x8f});
  PngSpec with_gamma = base;
  with_gamma.extra_chunks_before_idat = {gamma};
  const auto gammaed = WritePng(with_gamma, samples);
  EXPECT_TRUE(DecodeCommonPng(gammaed.data(), gammaed.size(), PngRead::kColor).empty());

  PngSpec interlaced = base;
  interlaced.interlace = 1;
  const auto adam7 = WritePng(interlaced, samples);
  EXPECT_TRUE(DecodeCommonPng(adam7.data(), adam7.size(), PngRead::kColor).empty());

  std::vector<unsigned char> bad_crc = good;
  bad_crc[45] ^= 0x01;  // inside the first IDAT's data
  EXPECT_TRUE(DecodeCommonPng(bad_crc.data(), bad_crc.size(), PngRead::kColor).empty());

  const std::vector<unsigned char> truncated(good.begin(), good.end() - 12);  // no IEND
  EXPECT_TRUE(DecodeCommonPng(truncated.data(), truncated.size(), PngRead::kColor).empty());

  PngSpec taller = base;  // the header claims one row more than the stream holds
  taller.height = base.height + 1;
  auto short_stream = WritePng(base, samples);
  const auto tall_header = WritePng(taller, NoisySamples(base.width, taller.height, 3, 1));
  std::copy(tall_header.begin() + 8, tall_header.begin() + 33, short_stream.begin() + 8);  // IHDR with its CRC
  EXPECT_TRUE(DecodeCommonPng(short_stream.data(), short_stream.size(), PngRead::kColor).empty());

  std::vector<unsigned char> palette(good);
  palette[25] = 3;  // colour type 3 (its IHDR CRC is now wrong too: either way not ours)
  EXPECT_TRUE(DecodeCommonPng(palette.data(), palette.size(), PngRead::kColor).empty());
  EXPECT_TRUE(DecodeCommonPng(nullptr, 0, PngRead::kColor).empty());
}

// The service's decoder (DecodeImage) hands what the fast path does not read to
// OpenCV: a palette PNG still decodes, to its palette's colours.
TEST(PngDecode, APaletteImageStillDecodesThroughOpenCv) {
  PngSpec spec;
  spec.width = 8;
  spec.height = 4;
  spec.colour_type = 3;  // palette: one byte per pixel, an index into PLTE
  std::vector<unsigned char> plte;
  const unsigned char palette[3][3] = {{255, 0, 0}, {0, 255, 0}, {0, 0, 255}};  // RGB
  for (const auto& rgb : palette) plte.insert(plte.end(), rgb, rgb + 3);
  std::vector<unsigned char> chunk;
  PutChunk(&chunk, "PLTE", plte);
  spec.extra_chunks_before_idat = {chunk};
  std::vector<std::vector<unsigned char>> indices(spec.height, std::vector<unsigned char>(spec.width));
  for (int y = 0; y < spec.height; ++y)
    for (int x = 0; x < spec.width; ++x) indices[y][x] = static_cast<unsigned char>((x + y) % 3);
  const auto png = WritePng(spec, indices);
  EXPECT_TRUE(DecodeCommonPng(png.data(), png.size(), PngRead::kColor).empty());
  const cv::Mat image = DecodeImage(png.data(), png.size(), ImageDecodeOptions{}, "body");
  ASSERT_EQ(image.type(), CV_8UC3);
  ASSERT_EQ(image.size(), cv::Size(spec.width, spec.height));
  for (int y = 0; y < spec.height; ++y)
    for (int x = 0; x < spec.width; ++x) {
      const unsigned char* rgb = palette[(x + y) % 3];
      EXPECT_EQ(image.at<cv::Vec3b>(y, x), cv::Vec3b(rgb[2], rgb[1], rgb[0])) << x << "," << y;
    }
}

}  // namespace
}  // namespace dnd
