#include "core/depth_io.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <future>
#include <unistd.h>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <zlib.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/png_decode.h"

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
// cv::imread, with PNGs of the common formats through the faster decoder (the
// same pixels; core/png_decode.h). Empty when the file cannot be read.
cv::Mat ReadImageFile(const std::string& path, int imread_flags) {
  {
    std::ifstream in(path, std::ios::binary | std::ios::ate);
    if (!in) return {};
    const std::streamsize size = in.tellg();
    char signature[8] = {};
    in.seekg(0);
    if (size > 8 && in.read(signature, 8) && std::memcmp(signature, "\x89PNG\r\n\x1a\n", 8) == 0) {
      std::vector<unsigned char> bytes(static_cast<std::size_t>(size));
      std::memcpy(bytes.data(), signature, 8);
      if (in.read(reinterpret_cast<char*>(bytes.data()) + 8, size - 8)) {
        const PngRead read = imread_flags == cv::IMREAD_COLOR ? PngRead::kColor : PngRead::kUnchanged;
        cv::Mat image = DecodeCommonPng(bytes.data(), bytes.size(), read);
        if (!image.empty()) return image;
      }
    }
  }
  return cv::imread(path, imread_flags);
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
  const cv::Mat raw = ReadImageFile(path, cv::IMREAD_UNCHANGED);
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

namespace {

void PutBigEndian32(uint32_t value, std::vector<unsigned char>* out) {
  for (int shift = 24; shift >= 0; shift -= 8) out->push_back(static_cast<unsigned char>(value >> shift));
}

void PutPngChunk(const char* type, const unsigned char* data, size_t size, std::vector<unsigned char>* out) {
  PutBigEndian32(static_cast<uint32_t>(size), out);
  const size_t start = out->size();
  out->insert(out->end(), type, type + 4);
  out->insert(out->end(), data, data + size);
  PutBigEndian32(static_cast<uint32_t>(crc32(0, out->data() + start, static_cast<uInt>(4 + size))), out);
}

struct DeflatedRows {
  std::vector<unsigned char> bytes;  // raw deflate
  uLong adler = 1;                   // of the filtered rows
  size_t filtered_size = 0;
};

// Rows [begin, end) of a 16-bit image as PNG scanlines (filter Up, None for the
// first row; big-endian samples), deflated raw at level 1 with run-length
// matching: on depth maps as small as OpenCV's default and faster. `last` ends the
// deflate stream; otherwise the part ends on a byte boundary (a full flush, no
// final block), so the next part's stream can follow it.
DeflatedRows DeflateRows(const cv::Mat& png16, int begin, int end, bool last) {
  const int width = png16.cols;
  const size_t row_bytes = 1 + 2 * static_cast<size_t>(width);
  std::vector<unsigned char> filtered(static_cast<size_t>(end - begin) * row_bytes);
  for (int y = begin; y < end; ++y) {
    unsigned char* dst = filtered.data() + static_cast<size_t>(y - begin) * row_bytes;
    const uint16_t* row = png16.ptr<uint16_t>(y);
    const uint16_t* above = y > 0 ? png16.ptr<uint16_t>(y - 1) : nullptr;
    dst[0] = above ? 2 : 0;
    for (int x = 0; x < width; ++x) {
      // Up filters bytes, not samples: each byte minus the byte above, mod 256.
      const unsigned hi = row[x] >> 8, lo = row[x] & 0xff;
      dst[1 + 2 * x] = static_cast<unsigned char>(above ? hi - (above[x] >> 8) : hi);
      dst[2 + 2 * x] = static_cast<unsigned char>(above ? lo - (above[x] & 0xff) : lo);
    }
  }
  DeflatedRows out;
  out.filtered_size = filtered.size();
  out.adler = adler32(1, filtered.data(), static_cast<uInt>(filtered.size()));
  z_stream stream{};
  if (deflateInit2(&stream, 1, Z_DEFLATED, -15, 8, Z_RLE) != Z_OK) throw InternalError("zlib: deflateInit2 failed");
  out.bytes.resize(deflateBound(&stream, filtered.size()) + 16);
  stream.next_in = filtered.data();
  stream.avail_in = static_cast<uInt>(filtered.size());
  stream.next_out = out.bytes.data();
  stream.avail_out = static_cast<uInt>(out.bytes.size());
  const int status = deflate(&stream, last ? Z_FINISH : Z_FULL_FLUSH);
  const bool ok = last ? status == Z_STREAM_END : (status == Z_OK && stream.avail_in == 0);
  out.bytes.resize(stream.total_out);
  deflateEnd(&stream);
  if (!ok) throw InternalError("zlib: deflate did not finish the depth PNG");
  return out;
}

}  // namespace

std::vector<unsigned char> EncodeDepthPng16(const cv::Mat& depth, double scale) {
  const cv::Mat png16 = ToPng16(depth, scale);
  const int height = png16.rows, width = png16.cols;
  if (height == 0 || width == 0) throw InputError("EncodeDepthPng16: empty depth map");
  // Two halves deflated at once: the service's answer waits for this encoding.
  const int split = height >= 64 ? height / 2 : height;
  std::future<DeflatedRows> bottom;
  if (split < height) bottom = std::async(std::launch::async, DeflateRows, std::cref(png16), split, height, true);
  const DeflatedRows top = DeflateRows(png16, 0, split, split == height);
  std::vector<unsigned char> idat = {0x78, 0x01};  // zlib header: deflate, 32 KiB window, fastest
  idat.insert(idat.end(), top.bytes.begin(), top.bytes.end());
  uLong adler = top.adler;
  if (bottom.valid()) {
    const DeflatedRows rest = bottom.get();
    idat.insert(idat.end(), rest.bytes.begin(), rest.bytes.end());
    adler = adler32_combine(adler, rest.adler, static_cast<z_off_t>(rest.filtered_size));
  }
  PutBigEndian32(static_cast<uint32_t>(adler), &idat);

  std::vector<unsigned char> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  std::vector<unsigned char> header;
  PutBigEndian32(static_cast<uint32_t>(width), &header);
  PutBigEndian32(static_cast<uint32_t>(height), &header);
  header.insert(header.end(), {16, 0, 0, 0, 0});  // 16-bit greyscale, deflate, adaptive filters, no interlace
  PutPngChunk("IHDR", header.data(), header.size(), &png);
  PutPngChunk("IDAT", idat.data(), idat.size(), &png);
  PutPngChunk("IEND", nullptr, 0, &png);
  return png;
}

cv::Mat ReadImage(const std::string& path) {
  const cv::Mat image = ReadImageFile(path, cv::IMREAD_COLOR);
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
  const cv::Mat raw = ReadImageFile(path, cv::IMREAD_UNCHANGED);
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
