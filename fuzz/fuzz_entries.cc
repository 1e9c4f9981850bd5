#include "fuzz/fuzz_entries.h"

#include <unistd.h>

#include <cstring>
#include <fstream>
#include <memory>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <zlib.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/image_decode.h"
#include "core/png_decode.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"

namespace dnd::fuzz {
namespace {

bool SafePath(const std::string& p) {
  if (p.empty() || p.size() > 200 || p[0] == '/' || p.find("..") != std::string::npos) return false;
  for (char c : p)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '.' || c == '/' || c == '-')) return false;
  return p.back() != '/';
}

}  // namespace

fs::path Materialize(const uint8_t* data, std::size_t size) {
  static const fs::path root = fs::temp_directory_path() / ("dnd_fuzz_" + std::to_string(::getpid()));
  std::error_code ec;
  fs::remove_all(root, ec);
  fs::create_directories(root);
  int n = 0;
  for (const auto& [path, bytes] : Unpack(data, size)) {
    if (++n > 32) break;
    const fs::path file = root / path;
    fs::create_directories(file.parent_path(), ec);
    if (ec) continue;  // e.g. a file where a folder is wanted
    std::ofstream out(file, std::ios::binary);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  }
  return root;
}

std::map<std::string, std::string> Unpack(const uint8_t* data, std::size_t size) {
  const std::string in(reinterpret_cast<const char*>(data), size);
  std::map<std::string, std::string> files;
  std::size_t at = in.rfind("--- ", 0) == 0 ? 0 : in.find("\n--- ");
  if (at != 0 && at != std::string::npos) ++at;
  while (at != std::string::npos && at < in.size()) {
    const std::size_t name_end = in.find('\n', at);
    if (name_end == std::string::npos) break;
    const std::string name = in.substr(at + 4, name_end - at - 4);
    std::size_t next = in.find("\n--- ", name_end);
    std::string bytes = in.substr(name_end + 1, next == std::string::npos ? std::string::npos : next - name_end - 1);
    if (next == std::string::npos && !bytes.empty() && bytes.back() == '\n') bytes.pop_back();  // Pack's last newline
    if (SafePath(name)) files[name] = bytes;
    at = next == std::string::npos ? next : next + 1;
  }
  return files;
}

std::string Pack(const std::map<std::string, std::string>& files) {
  std::string out;
  for (const auto& [path, bytes] : files) out += "--- " + path + "\n" + bytes + "\n";
  return out;
}

void KaptureReaders(const uint8_t* data, std::size_t size) {
  const fs::path root = Materialize(data, size);
  (void)ReadKapture(root);
}

void ColmapModel(const uint8_t* data, std::size_t size) {
  const fs::path root = Materialize(data, size);
  (void)ReadColmapModel(root);
}

void ImageHeader(const uint8_t* data, std::size_t size) {
  (void)ProbeEncodedImage(data, size);
  ImageDecodeOptions options;
  options.max_pixels = int64_t{1} << 22;  // 4 Mpx: decoding stays fast under the fuzzer
  options.allow_truncated = size % 2 == 0;
  const cv::Mat image = DecodeImage(data, size, options, "fuzz input");
  if (image.empty()) throw InternalError("DecodeImage returned an empty image");
}

void PngFastPath(const uint8_t* data, std::size_t size) {
  static const unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (size < 8 + 25 || std::memcmp(data, kSignature, 8) != 0) return;
  std::vector<unsigned char> png(data, data + size);
  auto be32 = [&](std::size_t at) {
    return (uint32_t{png[at]} << 24) | (uint32_t{png[at + 1]} << 16) | (uint32_t{png[at + 2]} << 8) | png[at + 3];
  };
  // Under the fuzzer decoding stays fast: at most 1 Mpx.
  if (uint64_t{be32(16)} * be32(20) > (uint64_t{1} << 20)) return;
  for (std::size_t pos = 8; size - pos >= 12;) {
    const uint32_t length = be32(pos);
    if (length > size - pos - 12) break;
    const uint32_t crc = static_cast<uint32_t>(crc32(0, png.data() + pos + 4, length + 4));
    for (int k = 0; k < 4; ++k) png[pos + 8 + length + k] = static_cast<unsigned char>(crc >> (24 - 8 * k));
    pos += 12 + std::size_t{length};
  }
  const cv::Mat bytes(1, static_cast<int>(png.size()), CV_8U, png.data());
  for (const bool colour : {true, false}) {
    const cv::Mat fast = DecodeCommonPng(png.data(), png.size(), colour ? PngRead::kColor : PngRead::kUnchanged);
    if (fast.empty()) continue;
    cv::Mat reference;
    try {
      reference = cv::imdecode(bytes, colour ? cv::IMREAD_COLOR : cv::IMREAD_UNCHANGED);
    } catch (const cv::Exception&) {
    }
    if (reference.empty()) throw InternalError("the PNG fast path decoded an image OpenCV refuses");
    if (reference.size() != fast.size() || reference.type() != fast.type() ||
        cv::norm(reference, fast, cv::NORM_INF) != 0)
      throw InternalError("the PNG fast path and OpenCV decode different pixels");
  }
}

}  // namespace dnd::fuzz
