#include "tools/report/base64.h"

#include <opencv2/imgcodecs.hpp>

#include "core/error.h"

namespace dnd {
namespace {
constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

int DecodeChar(char c) {
  if (c >= 'A' && c <= 'Z') return c - 'A';
  if (c >= 'a' && c <= 'z') return c - 'a' + 26;
  if (c >= '0' && c <= '9') return c - '0' + 52;
  if (c == '+') return 62;
  if (c == '/') return 63;
  return -1;
}
}  // namespace

std::string Base64Encode(const unsigned char* data, std::size_t size) {
  std::string out;
  out.reserve((size + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < size; i += 3) {
    const unsigned v = (data[i] << 16) | (data[i + 1] << 8) | data[i + 2];
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += kAlphabet[v & 63];
  }
  if (i + 1 == size) {
    const unsigned v = data[i] << 16;
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == size) {
    const unsigned v = (data[i] << 16) | (data[i + 1] << 8);
    out += kAlphabet[(v >> 18) & 63];
    out += kAlphabet[(v >> 12) & 63];
    out += kAlphabet[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

std::string Base64Encode(const std::vector<unsigned char>& data) {
  return Base64Encode(data.data(), data.size());
}

bool Base64Decode(const std::string& text, std::vector<unsigned char>* data) {
  data->clear();
  if (text.size() % 4 != 0) return false;
  data->reserve(text.size() / 4 * 3);
  for (std::size_t i = 0; i < text.size(); i += 4) {
    int v[4];
    int pad = 0;
    for (int k = 0; k < 4; ++k) {
      const char c = text[i + k];
      if (c == '=' && i + 4 == text.size() && k >= 2) {
        v[k] = 0;
        ++pad;
        continue;
      }
      if (pad > 0) return false;  // data after padding
      v[k] = DecodeChar(c);
      if (v[k] < 0) return false;
    }
    const unsigned bits = (v[0] << 18) | (v[1] << 12) | (v[2] << 6) | v[3];
    data->push_back(static_cast<unsigned char>((bits >> 16) & 255));
    if (pad < 2) data->push_back(static_cast<unsigned char>((bits >> 8) & 255));
    if (pad < 1) data->push_back(static_cast<unsigned char>(bits & 255));
  }
  return true;
}

std::string PngDataUri(const cv::Mat& image) {
  std::vector<unsigned char> png;
  Check(!image.empty() && cv::imencode(".png", image, png), "PNG encoding failed");
  return "data:image/png;base64," + Base64Encode(png);
}

}  // namespace dnd
