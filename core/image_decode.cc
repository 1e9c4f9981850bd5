// JPEG: ITU-T T.81 Annex B (marker segments). PNG: ISO/IEC 15948 §5 (chunks).
#include "core/image_decode.h"

#include <cstring>
#include <limits>
#include <vector>

#include <fmt/format.h>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/png_decode.h"

namespace dnd {
namespace {

uint32_t BigEndian32(const unsigned char* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}
uint16_t BigEndian16(const unsigned char* p) { return static_cast<uint16_t>((p[0] << 8) | p[1]); }

bool StartsWith(const unsigned char* data, std::size_t size, const char* magic, std::size_t n) {
  return size >= n && std::memcmp(data, magic, n) == 0;
}

// The name of a format OpenCV would also decode (or that clients commonly send) but
// the service does not take; "" when unrecognised.
std::string OtherFormatName(const unsigned char* d, std::size_t n) {
  if (StartsWith(d, n, "BM", 2)) return "BMP";
  if (StartsWith(d, n, "II*\0", 4) || StartsWith(d, n, "MM\0*", 4)) return "TIFF";
  if (n >= 12 && std::memcmp(d, "RIFF", 4) == 0 && std::memcmp(d + 8, "WEBP", 4) == 0) return "WebP";
  if (StartsWith(d, n, "GIF8", 4)) return "GIF";
  if (StartsWith(d, n, "\x76\x2f\x31\x01", 4)) return "OpenEXR";
  if (StartsWith(d, n, "#?RADIANCE", 10) || StartsWith(d, n, "#?RGBE", 6)) return "Radiance HDR";
  if (StartsWith(d, n, "\x59\xa6\x6a\x95", 4)) return "Sun raster";
  if (StartsWith(d, n, "\xff\x4f\xff\x51", 4) || StartsWith(d, n, "\0\0\0\x0cjP  ", 8)) return "JPEG 2000";
  if (n >= 12 && std::memcmp(d + 4, "ftyp", 4) == 0) return "HEIF/AVIF";
  if (n >= 2 && d[0] == 'P' && ((d[1] >= '1' && d[1] <= '7') || d[1] == 'F' || d[1] == 'f'))
    return "PNM (PPM/PGM/PBM/PFM)";
  return "";
}

EncodedImageInfo ProbePng(const unsigned char* d, std::size_t n) {
  // Signature (8), then IHDR first: length 13, "IHDR", width, height, ...
  if (n < 8 + 8 + 13 + 4 || BigEndian32(d + 8) != 13 || std::memcmp(d + 12, "IHDR", 4) != 0)
    throw InputError("PNG without a complete IHDR header");
  EncodedImageInfo info;
  info.format = ImageFormat::kPng;
  const uint32_t width = BigEndian32(d + 16), height = BigEndian32(d + 20);
  if (width == 0 || height == 0 || width > 0x7fffffffu || height > 0x7fffffffu)
    throw InputError(fmt::format("PNG declares an invalid size {}x{}", width, height));
  info.width = static_cast<int>(width);
  info.height = static_cast<int>(height);
  // Walk the chunks (length, type, data, CRC) to IEND.
  std::size_t pos = 8;
  while (n - pos >= 12) {
    const uint32_t length = BigEndian32(d + pos);
    if (length > n - pos - 12) break;  // truncated inside this chunk
    if (std::memcmp(d + pos + 4, "IEND", 4) == 0) {
      info.complete = true;
      break;
    }
    pos += 12 + static_cast<std::size_t>(length);
  }
  return info;
}

// Markers without a length field: TEM, RSTn, SOI, EOI.
bool StandaloneMarker(unsigned char m) { return m == 0x01 || (m >= 0xd0 && m <= 0xd9); }
// Start-of-frame markers (all coding processes), which carry the dimensions.
bool StartOfFrame(unsigned char m) { return m >= 0xc0 && m <= 0xcf && m != 0xc4 && m != 0xc8 && m != 0xcc; }

EncodedImageInfo ProbeJpeg(const unsigned char* d, std::size_t n) {
  EncodedImageInfo info;
  info.format = ImageFormat::kJpeg;
  bool have_frame = false;
  std::size_t pos = 2;  // after SOI
  while (pos < n) {
    // Stray bytes between segments: skipped, as libjpeg does (with a warning).
    while (pos < n && d[pos] != 0xff) ++pos;
    while (pos < n && d[pos] == 0xff) ++pos;  // fill bytes
    if (pos >= n) break;
    const unsigned char marker = d[pos++];
    if (marker == 0xd9) {  // EOI
      info.complete = true;
      break;
    }
    if (StandaloneMarker(marker)) continue;
    if (n - pos < 2) break;
    const std::size_t length = BigEndian16(d + pos);
    if (length < 2) throw InputError("damaged JPEG: segment length below 2");
    if (length > n - pos) break;  // truncated inside a segment
    if (StartOfFrame(marker)) {
      if (length < 8) throw InputError("damaged JPEG: short frame header");
      // libjpeg sizes the image from the first frame header, before it reaches (and
      // rejects) a second one: a later one must not pass a different size through
      // the checks (found by fuzz/, issue 23: 2.2 GB allocated for a 59-byte body).
      if (have_frame) throw InputError("damaged JPEG: more than one frame header");
      info.height = BigEndian16(d + pos + 3);
      info.width = BigEndian16(d + pos + 5);
      // A height of 0 defers it to a DNL marker, which OpenCV's decoder rejects anyway.
      if (info.width == 0 || info.height == 0)
        throw InputError(fmt::format("JPEG declares an invalid size {}x{}", info.width, info.height));
      have_frame = true;
    }
    pos += length;
    if (marker == 0xda) {  // SOS: entropy-coded data up to the next marker
      if (!have_frame) throw InputError("damaged JPEG: scan before the frame header");
      while (pos < n) {
        if (d[pos] == 0xff && pos + 1 < n) {
          const unsigned char next = d[pos + 1];
          // Stuffed zero, restart markers and fill bytes belong to the scan.
          if (next == 0x00 || (next >= 0xd0 && next <= 0xd7) || next == 0xff) {
            pos += next == 0xff ? 1 : 2;
            continue;
          }
          break;  // a marker: back to the segment loop
        }
        ++pos;
      }
    }
  }
  if (!have_frame) throw InputError("JPEG without a frame header (truncated or damaged)");
  return info;
}

}  // namespace

std::string ImageFormatToString(ImageFormat format) { return format == ImageFormat::kPng ? "PNG" : "JPEG"; }

EncodedImageInfo ProbeEncodedImage(const unsigned char* data, std::size_t size) {
  if (size == 0) throw InputError("empty image data");
  if (StartsWith(data, size, "\x89PNG\r\n\x1a\n", 8)) return ProbePng(data, size);
  if (StartsWith(data, size, "\xff\xd8\xff", 3)) return ProbeJpeg(data, size);
  const std::string other = OtherFormatName(data, size);
  if (!other.empty()) throw InputError(other + " image: only JPEG and PNG are accepted");
  throw InputError("not a decodable JPEG or PNG image (unrecognised data)");
}

bool ImageDecodeOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (expected_width < 0 || expected_height < 0) return fail("expected image size must not be negative");
  if (max_pixels < 1) return fail("max_pixels must be positive");
  return true;
}

cv::Mat DecodeImage(const unsigned char* data, std::size_t size, const ImageDecodeOptions& options,
                    const std::string& what) {
  std::string why;
  if (!options.Check(&why)) throw InternalError("DecodeImage: " + why);
  EncodedImageInfo info;
  try {
    info = ProbeEncodedImage(data, size);
  } catch (const InputError& e) {
    throw InputError(what + ": " + e.what());
  }
  const std::string format = ImageFormatToString(info.format);
  if (options.expected_width > 0 && options.expected_height > 0 &&
      (info.width != options.expected_width || info.height != options.expected_height))
    throw InputError(fmt::format("{}: {} image is {}x{}, expected {}x{}", what, format, info.width, info.height,
                                 options.expected_width, options.expected_height));
  if (int64_t{info.width} * info.height > options.max_pixels)
    throw InputError(fmt::format("{}: {} image of {}x{} pixels is larger than the {} accepted", what, format,
                                 info.width, info.height, options.max_pixels));
  if (!info.complete && !options.allow_truncated)
    throw InputError(fmt::format("{}: truncated {} (no {}), not a decodable image", what, format,
                                 info.format == ImageFormat::kPng ? "IEND chunk" : "end-of-image marker"));
  if (size > static_cast<std::size_t>(std::numeric_limits<int>::max()))
    throw InputError(fmt::format("{}: {} data of {} bytes is too large", what, format, size));
  // 8-bit PNGs (what clients send) take the fast path; OpenCV decodes the rest and
  // gives every error.
  cv::Mat image = info.format == ImageFormat::kPng ? DecodeCommonPng(data, size, PngRead::kColor) : cv::Mat();
  if (!image.empty()) return image;
  try {
    const cv::Mat bytes(1, static_cast<int>(size), CV_8U, const_cast<unsigned char*>(data));
    image = cv::imdecode(bytes, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    throw InputError(fmt::format("{}: not a decodable {} image: {}", what, format, e.err));
  }
  if (image.empty()) throw InputError(fmt::format("{}: not a decodable {} image", what, format));
  // IMREAD_COLOR applies EXIF orientation, which may swap the sides.
  if (image.cols != info.width || image.rows != info.height)
    throw InputError(fmt::format("{}: {} decoded to {}x{} although its header says {}x{} (EXIF rotation?)", what,
                                 format, image.cols, image.rows, info.width, info.height));
  return image;
}

}  // namespace dnd
