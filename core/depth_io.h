#pragma once
// Depth maps are cv::Mat CV_32FC1, metres, z-depth, 0 = invalid (DESIGN.md §3).
#include <opencv2/core.hpp>
#include <string>

namespace dnd {

// kapture .depth: raw float32 little-endian, row-major, width*height values.
// Throws InputError naming the file when it is missing or its size is not
// width*height*4 bytes.
cv::Mat ReadKaptureDepth(const std::string& path, int width, int height);
// Writes atomically (temporary file + rename); creates parent folders.
void WriteKaptureDepth(const std::string& path, const cv::Mat& depth);

// 16-bit PNG depth: metres = value / scale (TUM: 5000; service: 1000 = millimetres).
// 0 stays 0 (invalid). Values beyond 65535/scale are clamped when writing.
cv::Mat ReadDepthPng16(const std::string& path, double scale);
void WriteDepthPng16(const std::string& path, const cv::Mat& depth, double scale);
// Encodes to PNG bytes in memory (for the HTTP service): written with zlib here,
// the two halves of the rows deflated on two threads (640x480: about half the time
// of OpenCV's encoder at a similar size).
std::vector<unsigned char> EncodeDepthPng16(const cv::Mat& depth, double scale);

// Reads an 8-bit BGR image; throws InputError naming the file on failure.
cv::Mat ReadImage(const std::string& path);
// Writes an image (format from extension); creates parent folders; throws on failure.
void WriteImage(const std::string& path, const cv::Mat& image);

// 16-bit instance mask (0 = background, k = instance k). Missing file -> throws.
cv::Mat ReadMask16(const std::string& path);
void WriteMask16(const std::string& path, const cv::Mat& mask);

}  // namespace dnd
