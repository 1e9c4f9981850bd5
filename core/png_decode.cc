// PNG: ISO/IEC 15948 (W3C PNG 2nd edition): §5 chunks, §9 filters, §10 zlib.
#include "core/png_decode.h"

#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

#include <libdeflate.h>
#include <opencv2/imgproc.hpp>

namespace dnd {
namespace {

uint32_t BigEndian32(const unsigned char* p) {
  return (uint32_t{p[0]} << 24) | (uint32_t{p[1]} << 16) | (uint32_t{p[2]} << 8) | uint32_t{p[3]};
}

bool ChunkIs(const unsigned char* type, const char* name) { return std::memcmp(type, name, 4) == 0; }

// Ancillary chunks that change none of the pixels OpenCV decodes. Colour space,
// gamma, background, significant bits and transparency chunks are not among them:
// whether OpenCV's libpng settings apply them is not ours to guess, so such PNGs go
// to OpenCV.
bool IgnoredChunk(const unsigned char* type) {
  for (const char* name : {"tEXt", "zTXt", "iTXt", "tIME", "pHYs"})
    if (ChunkIs(type, name)) return true;
  return false;
}

// libpng's default limits (PNG_USER_WIDTH_MAX, PNG_USER_HEIGHT_MAX) and OpenCV's
// (CV_IO_MAX_IMAGE_PIXELS): larger images are refused there, so not decoded here.
constexpr uint32_t kLibpngMaxSide = 1000000;
constexpr uint64_t kOpenCvMaxPixels = uint64_t{1} << 30;

struct Header {
  uint32_t width = 0, height = 0;
  int channels = 0;         // 1 grey, 3 RGB, 4 RGBA
  int bytes_per_sample = 0;  // 1 or 2
};

bool ReadHeader(const unsigned char* d, std::size_t n, Header* header) {
  if (n < 8 + 8 + 13 + 4 || std::memcmp(d, "\x89PNG\r\n\x1a\n", 8) != 0 || BigEndian32(d + 8) != 13 ||
      !ChunkIs(d + 12, "IHDR"))
    return false;
  const unsigned char* ihdr = d + 16;
  header->width = BigEndian32(ihdr);
  header->height = BigEndian32(ihdr + 4);
  const int bit_depth = ihdr[8], colour_type = ihdr[9];
  const bool compression_filter_interlace_plain = ihdr[10] == 0 && ihdr[11] == 0 && ihdr[12] == 0;
  if (!compression_filter_interlace_plain || header->width == 0 || header->height == 0 ||
      header->width > kLibpngMaxSide || header->height > kLibpngMaxSide ||
      uint64_t{header->width} * header->height > kOpenCvMaxPixels)
    return false;
  if (bit_depth == 8 && (colour_type == 0 || colour_type == 2 || colour_type == 6)) {
    header->channels = colour_type == 0 ? 1 : colour_type == 2 ? 3 : 4;
    header->bytes_per_sample = 1;
    return true;
  }
  if (bit_depth == 16 && colour_type == 0) {
    header->channels = 1;
    header->bytes_per_sample = 2;
    return true;
  }
  return false;
}

// Where the zlib stream is: one IDAT chunk's data in place, or several joined into
// `joined`. False when a chunk is damaged (length beyond the data, CRC mismatch),
// unknown, out of order, or IEND is missing.
struct ImageData {
  const unsigned char* bytes = nullptr;
  std::size_t size = 0;
  std::vector<unsigned char> joined;
};

bool FindImageData(const unsigned char* d, std::size_t n, ImageData* image_data) {
  std::size_t pos = 8, first_idat = 0, idat_chunks = 0, idat_bytes = 0;
  bool idat_ended = false;
  while (n - pos >= 12) {
    const uint32_t length = BigEndian32(d + pos);
    if (length > n - pos - 12) return false;
    const unsigned char* type = d + pos + 4;
    if (libdeflate_crc32(0, type, std::size_t{length} + 4) != BigEndian32(type + 4 + length)) return false;
    if (ChunkIs(type, "IEND")) break;
    if (ChunkIs(type, "IDAT")) {
      if (idat_ended) return false;  // IDAT chunks must be consecutive
      if (idat_chunks++ == 0) first_idat = pos;
      idat_bytes += length;
    } else if (pos == 8 ? !ChunkIs(type, "IHDR") : !IgnoredChunk(type)) {
      return false;
    } else if (idat_chunks > 0) {
      idat_ended = true;
    }
    pos += 12 + std::size_t{length};
  }
  if (n - pos < 12 || idat_chunks == 0) return false;  // no IEND, or no image data
  if (idat_chunks == 1) {
    image_data->bytes = d + first_idat + 8;
    image_data->size = idat_bytes;
    return true;
  }
  image_data->joined.reserve(idat_bytes);
  for (std::size_t at = first_idat, chunk = 0; chunk < idat_chunks; ++chunk) {
    const uint32_t length = BigEndian32(d + at);
    image_data->joined.insert(image_data->joined.end(), d + at + 8, d + at + 8 + length);
    at += 12 + std::size_t{length};
  }
  image_data->bytes = image_data->joined.data();
  image_data->size = image_data->joined.size();
  return true;
}

// Paeth's predictor (§9.4) without branches: the compiler turns the selects into
// conditional moves.
inline unsigned char Paeth(int a, int b, int c) {
  const int pa = std::abs(b - c), pb = std::abs(a - c), pc = std::abs(a + b - 2 * c);
  const int ab = pa <= pb ? a : b;
  const int pab = pa <= pb ? pa : pb;
  return static_cast<unsigned char>(pab <= pc ? ab : c);
}

// How a row's pixels are written once unfiltered: copied, or with the channels (and
// bytes) in OpenCV's order.
enum class Layout { kCopy, kRgbToBgr, kRgbaToBgra, kBigEndian16 };

// Writes one unfiltered row (`stride` bytes at `in`) to `out` (at or before `in`,
// possibly overlapping: every pixel is read before its bytes are written).
void WriteRow(const unsigned char* in, std::size_t stride, Layout layout, unsigned char* out) {
  switch (layout) {
    case Layout::kCopy:
      std::memmove(out, in, stride);
      break;
    case Layout::kRgbToBgr:
      for (std::size_t i = 0; i < stride; i += 3) {
        const unsigned char r = in[i], g = in[i + 1], b = in[i + 2];
        out[i] = b, out[i + 1] = g, out[i + 2] = r;
      }
      break;
    case Layout::kRgbaToBgra:
      for (std::size_t i = 0; i < stride; i += 4) {
        const unsigned char r = in[i], g = in[i + 1], b = in[i + 2], a = in[i + 3];
        out[i] = b, out[i + 1] = g, out[i + 2] = r, out[i + 3] = a;
      }
      break;
    case Layout::kBigEndian16:
      for (std::size_t i = 0; i < stride; i += 2) {
        const unsigned char high = in[i], low = in[i + 1];
        uint16_t sample = static_cast<uint16_t>((high << 8) | low);
        std::memcpy(out + i, &sample, 2);
      }
      break;
  }
}

// Undoes the filters of `height` rows of 1 filter byte then `stride` bytes (`bpp`
// bytes per pixel) at `rows`, and writes the pixels without the filter bytes from
// `rows` on, one row behind the unfiltering (which still reads the row before).
// False on an unknown filter type.
bool UnfilterAndPack(unsigned char* rows, std::size_t height, std::size_t stride, int bpp, Layout layout) {
  std::vector<unsigned char> zeros(stride, 0);
  const unsigned char* prior = zeros.data();
  for (std::size_t y = 0; y < height; ++y) {
    unsigned char* row = rows + y * (stride + 1);
    const int filter = row[0];
    unsigned char* x = row + 1;
    switch (filter) {
      case 0:
        break;
      case 1:
        for (std::size_t i = bpp; i < stride; ++i) x[i] = static_cast<unsigned char>(x[i] + x[i - bpp]);
        break;
      case 2:
        for (std::size_t i = 0; i < stride; ++i) x[i] = static_cast<unsigned char>(x[i] + prior[i]);
        break;
      case 3:
        for (int i = 0; i < bpp; ++i) x[i] = static_cast<unsigned char>(x[i] + (prior[i] >> 1));
        for (std::size_t i = bpp; i < stride; ++i)
          x[i] = static_cast<unsigned char>(x[i] + ((x[i - bpp] + prior[i]) >> 1));
        break;
      case 4:
        for (int i = 0; i < bpp; ++i) x[i] = static_cast<unsigned char>(x[i] + prior[i]);  // Paeth(0, b, 0) = b
        for (std::size_t i = bpp; i < stride; ++i)
          x[i] = static_cast<unsigned char>(x[i] + Paeth(x[i - bpp], prior[i], prior[i - bpp]));
        break;
      default:
        return false;
    }
    if (y > 0) WriteRow(prior, stride, layout, rows + (y - 1) * stride);
    prior = x;
  }
  WriteRow(prior, stride, layout, rows + (height - 1) * stride);
  return true;
}

struct DecompressorDeleter {
  void operator()(libdeflate_decompressor* d) const { libdeflate_free_decompressor(d); }
};

}  // namespace

cv::Mat DecodeCommonPng(const unsigned char* data, std::size_t size, PngRead read) {
  Header header;
  if (data == nullptr || !ReadHeader(data, size, &header)) return {};
  if (read == PngRead::kColor && header.bytes_per_sample != 1) return {};
  ImageData image_data;
  if (!FindImageData(data, size, &image_data)) return {};
  const int h = static_cast<int>(header.height), w = static_cast<int>(header.width);
  const int bpp = header.channels * header.bytes_per_sample;
  const std::size_t stride = std::size_t{header.width} * bpp, height = header.height;
  // The stream inflates into the pixels' own buffer, which has rows enough beyond
  // the image for the filter bytes; each row then moves down into place. One
  // allocation and no copy: on a 640x480 frame a second buffer's first writes cost
  // as much as the unfiltering.
  const std::size_t filtered_bytes = height * (stride + 1);
  const int slack_rows = static_cast<int>((height + stride - 1) / stride);
  const bool to_bgr = read == PngRead::kColor && header.channels != 3;  // grey or RGBA: converted after
  const Layout layout = to_bgr || header.channels == 1
                            ? (header.bytes_per_sample == 2 ? Layout::kBigEndian16 : Layout::kCopy)
                            : header.channels == 3 ? Layout::kRgbToBgr
                                                   : Layout::kRgbaToBgra;
  const int type = header.bytes_per_sample == 2 ? CV_16UC1 : CV_8UC(header.channels);
  cv::Mat storage;
  try {
    storage.create(h + slack_rows, w, type);
  } catch (const cv::Exception&) {  // out of memory: OpenCV's decoder decides
    return {};
  }
  const std::unique_ptr<libdeflate_decompressor, DecompressorDeleter> decompressor(libdeflate_alloc_decompressor());
  if (!decompressor) return {};
  std::size_t inflated = 0;
  // The stream must fill the image exactly; libpng treats too little or too much as
  // an error or a warning, which OpenCV then decides.
  if (libdeflate_zlib_decompress(decompressor.get(), image_data.bytes, image_data.size, storage.data, filtered_bytes,
                                 &inflated) != LIBDEFLATE_SUCCESS ||
      inflated != filtered_bytes)
    return {};
  if (!UnfilterAndPack(storage.data, height, stride, bpp, layout)) return {};
  const cv::Mat pixels = storage.rowRange(0, h);
  if (!to_bgr) return pixels;
  cv::Mat out;
  cv::cvtColor(pixels, out, header.channels == 1 ? cv::COLOR_GRAY2BGR : cv::COLOR_RGBA2BGR);
  return out;
}

}  // namespace dnd
