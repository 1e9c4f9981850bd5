// Adaptive feature extraction (core/features.h): keypoints per image and extraction
// time, in the same run, on every image under the given folders (recursively: .jpg,
// .png), for: the fixed extractor before issue 19 (baseline_fixed: no target,
// absolute thresholds), its adaptive detection for every image (target_absolute:
// target_features --target N, default 1000, absolute thresholds: `dnd map
// --target-features N` before issue 19) and the defaults (defaults: contrast-relative
// thresholds and a target for low-contrast images, --spread S, --soft-target N and
// --floor T change them). Each folder is one row per configuration: keypoints min /
// median / max, SIFT passes, images with a lowered threshold or a scaled contrast,
// median and max ms (one thread).
// Usage: feature_bench [--target N] [--soft-target N] [--floor T] [--spread S]
//                      [--first-octave O] [--limit N] DIR...
// --first-octave -1 measures the map side (MapBuildOptions::features), 0 the query
// side (LocalizerOptions::features, the default).
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/features.h"
#include "core/timer.h"

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

nlohmann::json Measure(const std::vector<cv::Mat>& images, const dnd::FeatureOptions& options) {
  std::vector<double> counts, ms, passes, octave_doubled, spreads;
  int lowered = 0, scaled = 0;
  for (const cv::Mat& image : images) {
    dnd::FeatureReport report;
    dnd::Timer timer;
    const dnd::Features f = dnd::ExtractRootSift(image, options, cv::Mat(), &report);
    ms.push_back(timer.ElapsedMs());
    counts.push_back(static_cast<double>(f.keypoints.size()));
    passes.push_back(report.passes);
    octave_doubled.push_back(report.first_octave == -1);
    spreads.push_back(report.grey_spread);
    lowered += report.passes > 1;
    scaled += report.contrast_scale < 1.0;
  }
  const auto [lo, hi] = std::minmax_element(counts.begin(), counts.end());
  double doubled = 0;
  for (double d : octave_doubled) doubled += d;
  return {{"images", images.size()},       {"keypoints_min", *lo},
          {"keypoints_median", Median(counts)}, {"keypoints_max", *hi},
          {"passes_median", Median(passes)},    {"doubled_octave_images", doubled},
          {"lowered_images", lowered},          {"contrast_scaled_images", scaled},
          {"grey_spread_min", *std::min_element(spreads.begin(), spreads.end())},
          {"ms_median", Median(ms)},            {"ms_max", *std::max_element(ms.begin(), ms.end())}};
}

}  // namespace

int main(int argc, char** argv) {
  cv::setNumThreads(1);
  dnd::FeatureOptions adaptive;
  int target = 1000, limit = 0;
  std::vector<std::string> dirs;
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    if (has_value && !std::strcmp(argv[i], "--target")) target = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--soft-target")) adaptive.soft_target_features = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--floor")) adaptive.min_contrast_threshold = std::atof(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--spread")) adaptive.full_contrast_spread = std::atof(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--first-octave")) adaptive.first_octave = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--limit")) limit = std::atoi(argv[++i]);
    else if (argv[i][0] == '-') {
      std::fprintf(stderr, "feature_bench: unknown option %s\n", argv[i]);
      return 2;
    } else dirs.push_back(argv[i]);
  }
  if (dirs.empty()) {
    std::fprintf(stderr, "usage: feature_bench [--target N] [--soft-target N] [--floor T] [--spread S] [--first-octave O] "
                 "[--limit N] DIR...\n");
    return 2;
  }
  dnd::FeatureOptions fixed = adaptive;
  fixed.target_features = 0;
  fixed.full_contrast_spread = 0;
  dnd::FeatureOptions absolute = fixed;
  absolute.target_features = target;
  nlohmann::json out;
  out["defaults"] = {{"soft_target_features", adaptive.soft_target_features},
                     {"min_contrast_threshold", adaptive.min_contrast_threshold},
                     {"full_contrast_spread", adaptive.full_contrast_spread},
                     {"first_octave", adaptive.first_octave}};
  out["target_absolute"] = {{"target_features", target}};
  for (const std::string& dir : dirs) {
    std::vector<std::string> paths;
    for (const auto& e : std::filesystem::recursive_directory_iterator(dir)) {
      const std::string ext = e.path().extension().string();
      if (e.is_regular_file() && (ext == ".jpg" || ext == ".png")) paths.push_back(e.path().string());
    }
    std::sort(paths.begin(), paths.end());
    if (limit > 0 && static_cast<int>(paths.size()) > limit) paths.resize(limit);
    std::vector<cv::Mat> images;
    for (const std::string& p : paths) images.push_back(cv::imread(p, cv::IMREAD_COLOR));
    if (images.empty()) continue;
    out["folders"][dir] = {{"baseline_fixed", Measure(images, fixed)},
                           {"target_absolute", Measure(images, absolute)},
                           {"defaults", Measure(images, adaptive)}};
  }
  std::printf("%s\n", out.dump(2).c_str());
  return 0;
}
