// PNG decoding of request bodies and recordings: OpenCV's imdecode (libpng, the
// baseline) against the fast path of core/png_decode.h, on the same bytes in the
// same run, one thread. Per folder (every .png under it, recursively, up to
// --limit): files, the fast path's share of them, median and best ms per image of
// each decoder over --repeats passes, and whether every pixel agreed.
// Usage: png_decode_bench [--limit N] [--repeats R] [--unchanged] DIR...
// --unchanged reads as IMREAD_UNCHANGED (depth and mask PNGs), else IMREAD_COLOR
// (what the query service asks for).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/png_decode.h"
#include "core/timer.h"

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

std::vector<std::vector<unsigned char>> ReadPngs(const std::string& dir, int limit) {
  std::vector<std::string> paths;
  for (const auto& entry : std::filesystem::recursive_directory_iterator(dir))
    if (entry.is_regular_file() && entry.path().extension() == ".png") paths.push_back(entry.path().string());
  std::sort(paths.begin(), paths.end());
  if (static_cast<int>(paths.size()) > limit) paths.resize(limit);
  std::vector<std::vector<unsigned char>> files;
  for (const std::string& path : paths) {
    std::ifstream in(path, std::ios::binary);
    files.emplace_back(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  return files;
}

}  // namespace

int main(int argc, char** argv) {
  int limit = 50, repeats = 5;
  bool unchanged = false;
  std::vector<std::string> dirs;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--limit" && i + 1 < argc) {
      limit = std::atoi(argv[++i]);
    } else if (arg == "--repeats" && i + 1 < argc) {
      repeats = std::atoi(argv[++i]);
    } else if (arg == "--unchanged") {
      unchanged = true;
    } else if (arg.rfind("--", 0) == 0) {
      std::fprintf(stderr, "usage: png_decode_bench [--limit N] [--repeats R] [--unchanged] DIR...\n");
      return 2;
    } else {
      dirs.push_back(arg);
    }
  }
  if (dirs.empty() || limit < 1 || repeats < 1) {
    std::fprintf(stderr, "usage: png_decode_bench [--limit N] [--repeats R] [--unchanged] DIR...\n");
    return 2;
  }
  cv::setNumThreads(1);
  const int flags = unchanged ? cv::IMREAD_UNCHANGED : cv::IMREAD_COLOR;
  const dnd::PngRead read = unchanged ? dnd::PngRead::kUnchanged : dnd::PngRead::kColor;
  nlohmann::json rows = nlohmann::json::array();
  for (const std::string& dir : dirs) {
    const auto files = ReadPngs(dir, limit);
    if (files.empty()) {
      std::fprintf(stderr, "png_decode_bench: no .png under %s\n", dir.c_str());
      return 1;
    }
    std::vector<double> opencv_ms, fast_ms;
    int fast_path = 0, mismatches = 0;
    double megapixels = 0;
    for (const auto& bytes : files) {
      const cv::Mat wrapped(1, static_cast<int>(bytes.size()), CV_8U, const_cast<unsigned char*>(bytes.data()));
      double best_opencv = 1e30, best_fast = 1e30;
      cv::Mat reference, fast;
      // Alternated, so that both see the same machine.
      for (int r = 0; r < repeats; ++r) {
        dnd::Timer t0;
        reference = cv::imdecode(wrapped, flags);
        best_opencv = std::min(best_opencv, t0.ElapsedMs());
        dnd::Timer t1;
        fast = dnd::DecodeCommonPng(bytes.data(), bytes.size(), read);
        best_fast = std::min(best_fast, t1.ElapsedMs());
      }
      opencv_ms.push_back(best_opencv);
      if (fast.empty()) continue;
      ++fast_path;
      fast_ms.push_back(best_fast);
      megapixels += reference.total() / 1e6;
      if (fast.size() != reference.size() || fast.type() != reference.type() ||
          cv::norm(fast, reference, cv::NORM_INF) != 0)
        ++mismatches;
    }
    rows.push_back({{"dir", dir},
                    {"files", files.size()},
                    {"fast_path_files", fast_path},
                    {"mismatching_files", mismatches},
                    {"megapixels_per_image", fast_path ? megapixels / fast_path : 0.0},
                    {"opencv_best_of_repeats_ms_median", Median(opencv_ms)},
                    {"fast_best_of_repeats_ms_median", Median(fast_ms)}});
  }
  std::printf("%s\n", nlohmann::json({{"read", unchanged ? "unchanged" : "color"}, {"repeats", repeats}, {"rows", rows}})
                          .dump(1)
                          .c_str());
  return 0;
}
