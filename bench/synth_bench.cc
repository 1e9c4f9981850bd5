// Synthetic venue rendering speed: ms per 640x480 crowded frame on 2 threads
// (target <= 100 ms), against the brute-force baseline (no screen-space binning:
// every primitive tested at every pixel), measured in the same run. Prints JSON.
#include <tbb/global_control.h>

#include <algorithm>
#include <ctime>
#include <iostream>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "core/colorize.h"
#include "core/timer.h"
#include "datasets/synth/noise.h"
#include "datasets/synth/renderer.h"
#include "datasets/synth/synth_scene.h"

namespace {

struct Timing {
  double median_ms = 0, mean_ms = 0;
  double cpu_ms_per_frame = 0;  // process CPU time (all threads): shows contention
  double mean_people_in_view = 0;
};

Timing TimeFrames(const dnd::synth::SynthScene& scene, bool binning, int frames) {
  const dnd::synth::Renderer renderer(&scene.venue, scene.camera, binning);
  std::vector<double> ms;
  double people = 0;
  const std::clock_t cpu0 = std::clock();
  for (int i = 0; i < frames; ++i) {
    const auto& f = scene.query[i % scene.query.size()];
    const dnd::Timer timer;
    const auto persons =
        dnd::synth::PeopleAt(scene, f.time_s, scene.options.people, dnd::CameraCenterInWorld(f.cam_from_world));
    const auto view = renderer.Render(f.cam_from_world, persons);
    const cv::Mat bgr = dnd::synth::ToBgr8(view.radiance, 1.0, scene.options.noise_sigma, 1, i);
    ms.push_back(timer.ElapsedMs());
    std::vector<int> ids;
    for (int y = 0; y < view.mask.rows; ++y)
      for (int x = 0; x < view.mask.cols; ++x)
        if (int id = view.mask.at<uint16_t>(y, x)) ids.push_back(id);
    std::sort(ids.begin(), ids.end());
    people += std::unique(ids.begin(), ids.end()) - ids.begin();
  }
  Timing t;
  t.cpu_ms_per_frame = 1000.0 * (std::clock() - cpu0) / CLOCKS_PER_SEC / frames;
  for (double m : ms) t.mean_ms += m / ms.size();
  std::nth_element(ms.begin(), ms.begin() + ms.size() / 2, ms.end());
  t.median_ms = ms[ms.size() / 2];
  t.mean_people_in_view = people / frames;
  return t;
}

// docs/synth_query_frame.png: a crowded query frame | its GT depth | its person mask.
void WritePicture(const dnd::synth::SynthScene& scene, int index, const std::string& path) {
  const dnd::synth::Renderer renderer(&scene.venue, scene.camera);
  const auto& f = scene.query[index % scene.query.size()];
  const auto persons =
      dnd::synth::PeopleAt(scene, f.time_s, scene.options.people, dnd::CameraCenterInWorld(f.cam_from_world));
  const auto view = renderer.Render(f.cam_from_world, persons);
  const cv::Mat bgr = dnd::synth::ToBgr8(view.radiance, 1.0, scene.options.noise_sigma, 1, index);
  dnd::ColorizeOptions co;
  co.min_value = 0.0;
  co.max_value = 20.0;
  const cv::Mat depth = dnd::ColorizeDepth(view.depth, co);
  cv::Mat mask(view.mask.size(), CV_8UC3, cv::Scalar(0, 0, 0));
  for (int y = 0; y < mask.rows; ++y)
    for (int x = 0; x < mask.cols; ++x)
      if (const int id = view.mask.at<uint16_t>(y, x)) {
        const uint32_t h = dnd::synth::Hash32(static_cast<uint32_t>(id) * 2654435761U);
        mask.at<cv::Vec3b>(y, x) = cv::Vec3b(64 + (h & 191), 64 + ((h >> 8) & 191), 64 + ((h >> 16) & 191));
      }
  auto pad = [&](const cv::Mat& m) {
    cv::Mat out(depth.rows, m.cols, CV_8UC3, cv::Scalar(255, 255, 255));
    m.copyTo(out(cv::Rect(0, 0, m.cols, m.rows)));
    return out;
  };
  cv::Mat row;
  cv::hconcat(std::vector<cv::Mat>{pad(bgr), depth, pad(mask)}, row);
  cv::imwrite(path, row);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc > 1 && (std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h")) {
    std::cout << "usage: synth_bench [FRAMES=12] [--no-baseline]  (prints JSON)\n"
                 "       synth_bench --picture PATH [INDEX]        (writes the README picture)\n";
    return 0;
  }
  // "synth_bench --picture PATH [INDEX]" writes the README picture instead of timing.
  if (argc > 2 && std::string(argv[1]) == "--picture") {
    dnd::SynthOptions options;
    options.preset = dnd::SynthPreset::kVenue;
    options.seed = 1;
    const auto scene = dnd::synth::BuildSynthScene(options.Resolved());
    WritePicture(scene, argc > 3 ? std::atoi(argv[3]) : 0, argv[2]);
    return 0;
  }
  const int threads = 2;
  const int frames = argc > 1 ? std::max(1, std::atoi(argv[1])) : 12;
  tbb::global_control control(tbb::global_control::max_allowed_parallelism, threads);
  dnd::SynthOptions options;
  options.preset = dnd::SynthPreset::kVenue;
  options.seed = 1;
  options.query_frames = frames;
  const dnd::SynthOptions resolved = options.Resolved();
  const auto scene = dnd::synth::BuildSynthScene(resolved);
  const Timing binned = TimeFrames(scene, true, frames);
  // Pass "--no-baseline" as the second argument to time only the binned renderer (profiling).
  const bool baseline = !(argc > 2 && std::string(argv[2]) == "--no-baseline");
  const Timing brute = baseline ? TimeFrames(scene, false, std::max(2, frames / 4)) : Timing();
  nlohmann::json j;
  j["benchmark"] = "synth_render";
  j["preset"] = "venue";
  j["width"] = resolved.width;
  j["height"] = resolved.height;
  j["threads"] = threads;
  j["frames"] = frames;
  j["people_in_venue"] = resolved.people;
  j["mean_people_in_view"] = binned.mean_people_in_view;
  j["static_primitives"] = scene.venue.rects.size() + scene.venue.boxes.size();
  j["ms_per_frame_median"] = binned.median_ms;
  j["ms_per_frame_mean"] = binned.mean_ms;
  j["cpu_ms_per_frame"] = binned.cpu_ms_per_frame;
  j["target_ms"] = 100.0;
  j["baseline_no_binning_ms_median"] = brute.median_ms;
  j["baseline_no_binning_cpu_ms_per_frame"] = brute.cpu_ms_per_frame;
  if (baseline) j["speedup_vs_baseline"] = brute.median_ms / binned.median_ms;
  std::cout << j.dump(2) << std::endl;
  return 0;
}
