// Image bytes from strangers (issue 23): the header is read before decoding, so a
// small file declaring a huge image, another format or truncated data is refused.
#include "core/image_decode.h"

#include <gtest/gtest.h>

#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <zlib.h>

#include "core/error.h"
#include "core/timer.h"
#include "tests/core/png_chunks.h"

namespace dnd {
namespace {

std::vector<unsigned char> Encode(const std::string& ext, int width, int height) {
  cv::Mat image(height, width, CV_8UC3);
  cv::randu(image, 0, 255);
  std::vector<unsigned char> bytes;
  EXPECT_TRUE(cv::imencode(ext, image, bytes));
  return bytes;
}

using test::PutBigEndian32;
using test::PutChunk;

// A valid grey PNG of width x height, all zero, made without allocating the image:
// rows of zeros deflate to about 1 KB per 1M pixels.
std::vector<unsigned char> ZeroPng(uint32_t width, uint32_t height) {
  std::vector<unsigned char> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<unsigned char> ihdr;
  PutBigEndian32(&ihdr, width);
  PutBigEndian32(&ihdr, height);
  ihdr.insert(ihdr.end(), {8, 0, 0, 0, 0});  // 8-bit grey
  PutChunk(&png, "IHDR", ihdr);
  z_stream z{};
  deflateInit(&z, 9);
  const std::vector<unsigned char> row(width + 1, 0);  // filter byte + pixels
  std::vector<unsigned char> idat;
  std::vector<unsigned char> buffer(1 << 16);
  for (uint32_t y = 0; y < height; ++y) {
    z.next_in = const_cast<unsigned char*>(row.data());
    z.avail_in = static_cast<uInt>(row.size());
    do {
      z.next_out = buffer.data();
      z.avail_out = static_cast<uInt>(buffer.size());
      deflate(&z, y + 1 == height ? Z_FINISH : Z_NO_FLUSH);
      idat.insert(idat.end(), buffer.data(), buffer.data() + (buffer.size() - z.avail_out));
    } while (z.avail_out == 0);
  }
  deflateEnd(&z);
  PutChunk(&png, "IDAT", idat);
  PutChunk(&png, "IEND", {});
  return png;
}

void ExpectRefused(const std::vector<unsigned char>& bytes, const ImageDecodeOptions& options, const std::string& what) {
  try {
    DecodeImage(bytes.data(), bytes.size(), options, "body");
    ADD_FAILURE() << "decoded; expected a refusal mentioning " << what;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(ImageDecode, ProbeReadsSizeAndCompletenessOfJpegAndPng) {
  for (const std::string ext : {".png", ".jpg"}) {
    SCOPED_TRACE(ext);
    const auto bytes = Encode(ext, 37, 21);
    const EncodedImageInfo info = ProbeEncodedImage(bytes.data(), bytes.size());
    EXPECT_EQ(ImageFormatToString(info.format), ext == ".png" ? "PNG" : "JPEG");
    EXPECT_EQ(info.width, 37);
    EXPECT_EQ(info.height, 21);
    EXPECT_TRUE(info.complete);
    const cv::Mat image = DecodeImage(bytes.data(), bytes.size(), {}, "body");
    EXPECT_EQ(image.cols, 37);
    EXPECT_EQ(image.type(), CV_8UC3);
  }
  // Progressive JPEG: several scans, markers between them.
  std::vector<unsigned char> progressive;
  cv::Mat image(40, 48, CV_8UC3, cv::Scalar(10, 100, 200));
  ASSERT_TRUE(cv::imencode(".jpg", image, progressive, {cv::IMWRITE_JPEG_PROGRESSIVE, 1}));
  EXPECT_TRUE(ProbeEncodedImage(progressive.data(), progressive.size()).complete);
}

TEST(ImageDecode, HugeDeclaredSizeIsRefusedBeforeDecoding) {
  const auto png = ZeroPng(32768, 32767);  // 1 Gpx of zeros in about 1 MB
  ASSERT_LT(png.size(), 4u << 20);
  const EncodedImageInfo info = ProbeEncodedImage(png.data(), png.size());
  EXPECT_EQ(info.width, 32768);
  EXPECT_EQ(info.height, 32767);
  Timer timer;
  ExpectRefused(png, {}, "larger than");
  ImageDecodeOptions camera;
  camera.expected_width = 640;
  camera.expected_height = 480;
  ExpectRefused(png, camera, "32768x32767, expected 640x480");
  // Decoding would take seconds and gigabytes: the refusal takes neither.
  EXPECT_LT(timer.ElapsedMs(), 1000.0);
}

TEST(ImageDecode, OtherFormatsAreRefusedByName) {
  for (const auto& [ext, name] : {std::pair{".bmp", "BMP"}, std::pair{".tiff", "TIFF"}, std::pair{".ppm", "PNM"},
                                   std::pair{".webp", "WebP"}}) {
    SCOPED_TRACE(ext);
    std::vector<unsigned char> bytes;
    if (!cv::imencode(ext, cv::Mat(8, 8, CV_8UC3, cv::Scalar(1, 2, 3)), bytes)) continue;  // codec not built
    ExpectRefused(bytes, {}, name);
  }
  const std::string exr = "\x76\x2f\x31\x01 rest of an EXR header";
  ExpectRefused(std::vector<unsigned char>(exr.begin(), exr.end()), {}, "OpenEXR");
  const std::string text = "this is not an image";
  ExpectRefused(std::vector<unsigned char>(text.begin(), text.end()), {}, "not a decodable");
  ExpectRefused({}, {}, "empty");
}

TEST(ImageDecode, TruncatedDataIsRefusedUnlessAllowed) {
  for (const std::string ext : {".png", ".jpg"}) {
    SCOPED_TRACE(ext);
    const auto bytes = Encode(ext, 64, 48);
    for (size_t keep : {bytes.size() - 2, bytes.size() * 3 / 4, bytes.size() / 2, size_t{40}}) {
      SCOPED_TRACE(keep);
      const std::vector<unsigned char> cut(bytes.begin(), bytes.begin() + keep);
      ExpectRefused(cut, {}, "truncated");
    }
    // Allowed, a JPEG cut in its scan decodes (grey-filled); a PNG is left to libpng.
    if (ext == ".jpg") {
      ImageDecodeOptions lenient;
      lenient.allow_truncated = true;
      const std::vector<unsigned char> cut(bytes.begin(), bytes.begin() + bytes.size() * 3 / 4);
      EXPECT_EQ(DecodeImage(cut.data(), cut.size(), lenient, "body").cols, 64);
    }
  }
  // Headers cut before the size are damaged, whatever the option.
  const auto jpg = Encode(".jpg", 64, 48);
  ImageDecodeOptions lenient;
  lenient.allow_truncated = true;
  ExpectRefused(std::vector<unsigned char>(jpg.begin(), jpg.begin() + 20), lenient, "frame header");
  const auto png = Encode(".png", 64, 48);
  ExpectRefused(std::vector<unsigned char>(png.begin(), png.begin() + 20), lenient, "IHDR");
}

// Found by the image fuzz target (fuzz/corpus/image/regress_two_frame_headers.jpg): a
// first frame header of 11536x64524 (what libjpeg allocates for) and, after the scan,
// a second of 12079x58 that the probe used to report: 2.2 GB for 59 bytes.
TEST(ImageDecode, SecondJpegFrameHeaderIsRefused) {
  const std::vector<unsigned char> jpg = {
      0xff, 0xd8, 0xff, 0xe0, 0x00, 0x06, 0x08, 0x0d, 0x0a, 0x0a, 0x0a, 0xff, 0xc0, 0x00, 0x0b, 0x08,
      0xfc, 0x0c, 0x2d, 0x10, 0x01, 0x01, 0x11, 0x3f, 0x0b, 0x2f, 0x52, 0xaa, 0x07, 0x09, 0xfa, 0xff,
      0xda, 0x00, 0x08, 0x01, 0x01, 0x00, 0x00, 0xac, 0x0a, 0xff, 0xc0, 0x00, 0x0b, 0x08, 0x00, 0x3a,
      0x2f, 0x2f, 0x01, 0x31, 0x31, 0x31, 0x0a, 0x31, 0x31, 0xff, 0xd9};
  ImageDecodeOptions options;
  options.max_pixels = int64_t{1} << 22;
  ExpectRefused(jpg, options, "more than one frame header");
}

}  // namespace
}  // namespace dnd
