#pragma once
// A fast path for the PNGs that nearly all of ours are: 8-bit grey, RGB or RGBA and
// 16-bit grey, not interlaced, without palette or transparency chunks. libpng
// inflates row by row through zlib and unfilters bytewise; inflating the whole image
// at once with libdeflate and unfiltering each row in one pass takes a third of the
// time (a 640x480 RGB frame of the query service: 2.9 against 8.8 ms).
//
// The result is what OpenCV's imdecode gives for the same bytes, pixel for pixel.
// Anything else (another pixel format, an unknown chunk, a damaged stream, a CRC
// that does not match) returns an empty Mat, and the caller decodes with OpenCV,
// which then also gives the error: the fast path decides no refusal of its own.
#include <cstddef>

#include <opencv2/core.hpp>

namespace dnd {

// What the caller asks for, as OpenCV's imread flags: kColor is IMREAD_COLOR (8-bit
// BGR, alpha dropped, grey replicated), kUnchanged is IMREAD_UNCHANGED (grey as
// CV_8UC1 or CV_16UC1, RGB as BGR, RGBA as BGRA).
enum class PngRead { kColor, kUnchanged };

// Empty when the fast path does not apply or fails (see above); never throws for
// bad data.
cv::Mat DecodeCommonPng(const unsigned char* data, std::size_t size, PngRead read);

}  // namespace dnd
