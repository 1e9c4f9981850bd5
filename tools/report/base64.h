#pragma once
// Base64 (RFC 4648, standard alphabet, '=' padding) for embedding PNGs in the HTML
// report and depth maps in the query service's JSON answers.
#include <cstddef>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

namespace dnd {

std::string Base64Encode(const unsigned char* data, std::size_t size);
std::string Base64Encode(const std::vector<unsigned char>& data);
// Decodes; returns false on a character outside the alphabet or a bad length.
bool Base64Decode(const std::string& text, std::vector<unsigned char>* data);

// "data:image/png;base64,..." of an 8-bit image (grey, BGR or BGRA) encoded as PNG.
// Throws InternalError when OpenCV cannot encode it.
std::string PngDataUri(const cv::Mat& image);

}  // namespace dnd
