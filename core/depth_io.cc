#include "core/depth_io.h"

#include <cmath>
#include <fstream>
#include <unistd.h>

#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"

namespace dnd {
namespace {
void EnsureParent(const std::string& path) {
  const fs::path p(path);
  if (p.has_parent_path()) fs::create_directories(p.parent_path());
}

std::string TempName(const std::string& path) {
  // Keep the extension last: OpenCV picks the encoder from it.
  const fs::path p(path);
  return (p.parent_path() / (".tmp." + std::to_string(::getpid()) + "." + p.filename().string())).string();
}
}  // namespace

cv::Mat ReadKaptureDepth(const std::string& path, int width, int height) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) throw InputError(path, 0, "cannot read depth file");
  const std::streamsize size = in.tellg();
  const std::streamsize expected = static_cast<std::streamsize>(width) * height * 4;
  if (size != expected)
    throw InputError(path, 0, "depth file has " + std::to_string(size) + " bytes, expected " +
                                  std::to_string(expected) + " for " + std::to_string(width) + "x" +
                                  std::to_string(height) + " float32");
  in.seekg(0);
  cv::Mat depth(height, width, CV_32FC1);
  in.read(reinterpret_cast<char*>(depth.data), expected);
  if (!in) throw InputError(path, 0, "short read");
  // kapture stores little-endian; x86/ARM Linux hosts are little-endian too.
  return depth;
}

void WriteKaptureDepth(const std::string& path, const cv::Mat& depth) {
  if (depth.type() != CV_32FC1) throw InternalError("WriteKaptureDepth expects CV_32FC1: " + path);
  EnsureParent(path);
  const std::string tmp = TempName(path);
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(path, 0, "cannot write depth file");
    const cv::Mat contiguous = depth.isContinuous() ? depth : depth.clone();
    out.write(reinterpret_cast<const char*>(contiguous.data), contiguous.total() * sizeof(float));
    if (!out) throw InputError(path, 0, "write failed");
  }
  fs::rename(tmp, path);
}

cv::Mat ReadDepthPng16(const std::string& path, double scale) {
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw InputError(path, 0, "cannot read 16-bit depth PNG");
  if (raw.type() != CV_16UC1) throw InputError(path, 0, "depth PNG is not single-channel 16-bit");
  cv::Mat depth;
  raw.convertTo(depth, CV_32F, 1.0 / scale);
  return depth;
}

namespace {
cv::Mat ToPng16(const cv::Mat& depth, double scale) {
  cv::Mat out(depth.size(), CV_16UC1);
  for (int y = 0; y < depth.rows; ++y) {
    const float* src = depth.ptr<float>(y);
    uint16_t* dst = out.ptr<uint16_t>(y);
    for (int x = 0; x < depth.cols; ++x) {
      const float d = src[x];
      if (!(d > 0.f) || !std::isfinite(d)) {
        dst[x] = 0;
        continue;
      }
      const double v = std::round(d * scale);
      dst[x] = static_cast<uint16_t>(std::min(65535.0, std::max(1.0, v)));
    }
  }
  return out;
}
}  // namespace

void WriteDepthPng16(const std::string& path, const cv::Mat& depth, double scale) {
  WriteImage(path, ToPng16(depth, scale));
}

std::vector<unsigned char> EncodeDepthPng16(const cv::Mat& depth, double scale) {
  std::vector<unsigned char> bytes;
  cv::imencode(".png", ToPng16(depth, scale), bytes);
  return bytes;
}

cv::Mat ReadImage(const std::string& path) {
  const cv::Mat image = cv::imread(path, cv::IMREAD_COLOR);
  if (image.empty()) throw InputError(path, 0, "cannot read image");
  return image;
}

void WriteImage(const std::string& path, const cv::Mat& image) {
  EnsureParent(path);
  const std::string tmp = TempName(path);
  if (!cv::imwrite(tmp, image)) throw InputError(path, 0, "cannot write image");
  fs::rename(tmp, path);
}

cv::Mat ReadMask16(const std::string& path) {
  const cv::Mat raw = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (raw.empty()) throw InputError(path, 0, "cannot read mask");
  if (raw.channels() != 1) throw InputError(path, 0, "mask must be single-channel");
  cv::Mat mask;
  raw.convertTo(mask, CV_16U);
  return mask;
}

void WriteMask16(const std::string& path, const cv::Mat& mask) {
  cv::Mat m16;
  mask.convertTo(m16, CV_16U);
  WriteImage(path, m16);
}

}  // namespace dnd
