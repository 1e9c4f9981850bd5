#pragma once
// Decoding images that arrive as bytes from someone else (the query service's
// request bodies): the format and the dimensions are read from the header first, so
// that a 1 MB PNG declaring 32768 x 32767 pixels, a BMP or a truncated JPEG is
// refused before the decoder allocates or guesses anything (issue 23).
#include <cstddef>
#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

namespace dnd {

enum class ImageFormat { kJpeg, kPng };
std::string ImageFormatToString(ImageFormat format);  // "JPEG" | "PNG"

// What the header of a JPEG or PNG says, without decoding it.
struct EncodedImageInfo {
  ImageFormat format = ImageFormat::kJpeg;
  int width = 0;   // pixels, from PNG's IHDR or JPEG's SOF segment; always > 0
  int height = 0;
  // Whether the data reaches the format's end: JPEG's end-of-image marker after the
  // last scan, PNG's IEND chunk. Decoders fill a truncated image with grey (JPEG)
  // and only warn, so callers decide.
  bool complete = false;
};

// Reads the format and dimensions of `size` bytes. Throws InputError when the bytes
// are not JPEG or PNG (naming the format when it is a known other one: "BMP", "TIFF",
// "WebP", "GIF", "PNM (PPM/PGM/PBM)", "OpenEXR", ...), or when the JPEG/PNG header is
// damaged or declares a zero size. Linear in `size`; reads nothing beyond it.
EncodedImageInfo ProbeEncodedImage(const unsigned char* data, std::size_t size);

struct ImageDecodeOptions {
  // When both > 0, the image must have exactly this size (a camera's), checked on the
  // header before decoding.
  int expected_width = 0;
  int expected_height = 0;
  // Larger images are refused before decoding: 3 bytes each once decoded.
  // 2^26 = 67 Mpx = 200 MB of BGR.
  int64_t max_pixels = int64_t{1} << 26;
  // Truncated data (EncodedImageInfo::complete false) is refused unless true.
  bool allow_truncated = false;
  bool Check(std::string* why) const;
};

// Decodes JPEG or PNG bytes to 8-bit BGR after ProbeEncodedImage and the checks of
// `options`. Throws InputError (message prefixed with `what`, e.g. "body") for every
// refusal and for data the decoder cannot read; never returns an empty image.
cv::Mat DecodeImage(const unsigned char* data, std::size_t size, const ImageDecodeOptions& options,
                    const std::string& what);

}  // namespace dnd
