// Milliseconds per frame for the sparse prior (MapReprojector::Reproject), the occluder filter
// and each classical completion baseline at 320x240 and 640x480, on the depth
// tests' synthetic room (floor, wall, a standing person: tests/depth/room_scene.h)
// with a map of 20k points. The nearest-valid fill is the reference every other
// baseline is compared with (ratio in the JSON).
// Usage: depth_baselines_bench [--threads N] [--reps R]
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <tbb/global_control.h>

#include "core/timer.h"
#include "depth/completion.h"
#include "depth/people/occluder_filter.h"
#include "depth/reproject_map.h"
#include "tests/depth/room_scene.h"

namespace dnd {
namespace {

template <typename F>
double MedianMs(int reps, F&& f) {
  std::vector<double> ms;
  f();  // warm-up
  for (int i = 0; i < reps; ++i) {
    Timer timer;
    f();
    ms.push_back(timer.ElapsedMs());
  }
  std::nth_element(ms.begin(), ms.begin() + ms.size() / 2, ms.end());
  return ms[ms.size() / 2];
}

}  // namespace
}  // namespace dnd

int main(int argc, char** argv) {
  using namespace dnd;
  int threads = 2, reps = 15;
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    if (has_value && !std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--reps")) reps = std::atoi(argv[++i]);
    else {
      const char* usage = "usage: depth_baselines_bench [--threads N] [--reps R]  (prints JSON)\n";
      if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
        std::cout << usage;
        return 0;
      }
      std::cerr << "depth_baselines_bench: bad argument " << argv[i] << "\n" << usage;
      return 2;
    }
  }
  if (threads < 1 || reps < 1) {
    std::cerr << "depth_baselines_bench: --threads and --reps must be positive integers\n";
    return 2;
  }
  tbb::global_control control(tbb::global_control::max_allowed_parallelism, threads);
  cv::setNumThreads(threads);
  nlohmann::json out = {{"bench", "depth_baselines"}, {"threads", threads}, {"reps", reps},
                        {"map_points", 20000}, {"unit", "ms per frame (median)"}, {"baseline", "nearest"}};
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{320, 240}, {640, 480}}) {
    const double f = 0.8 * w;
    const test::Room s = test::MakeRoom(Camera::Pinhole(w, h, f, f, (w - 1) / 2.0, (h - 1) / 2.0), 20000);
    nlohmann::json row;
    SparsePrior prior;
    const MapReprojector reprojector(s.map);
    row["reproject"] = MedianMs(reps, [&] { prior = reprojector.Reproject(s.camera, s.cam_from_world); });
    OccluderFilterResult filtered;
    row["occluders_appearance"] = MedianMs(reps, [&] { filtered = FilterOccluders(prior, s.image, cv::Mat(), {}); });
    OccluderFilterOptions gt;
    gt.source = OccluderMaskSource::kGt;
    row["occluders_gt"] = MedianMs(reps, [&] { FilterOccluders(prior, s.image, s.person, gt); });
    // A learned mask that found part of the person, grown through the map
    // (MaskGrowthOptions) against the same mask without growth.
    OccluderFilterOptions learned;
    learned.source = OccluderMaskSource::kLearned;
    cv::Mat probability;
    cv::Mat(s.person > 0).convertTo(probability, CV_32F, 0.5 / 255);
    cv::Mat partial = s.person.clone();
    const cv::Rect box = cv::boundingRect(s.person > 0);
    partial(cv::Rect(box.x, box.y + box.height / 2, box.width, box.height - box.height / 2)).setTo(0);
    row["occluders_learned_grown"] =
        MedianMs(reps, [&] { FilterOccluders(prior, s.image, partial, learned, probability); });
    PeopleOptions no_growth;
    no_growth.growth.pixels = 0;
    row["occluders_learned"] =
        MedianMs(reps, [&] { FilterOccluders(prior, s.image, partial, learned, probability, no_growth); });
    row["prior_points"] = prior.num_points;
    row["prior_pixel_fraction"] = static_cast<double>(cv::countNonZero(prior.depth)) / (w * h);
    CompletionInput input;
    input.image = s.image;
    input.sparse_depth = filtered.depth;
    input.person_mask = s.person;
    input.camera = s.camera;
    input.cam_from_world = s.cam_from_world;
    input.floor_plane_in_world = Plane3d(Eigen::Vector3d::UnitZ(), 0.0);  // the room's floor z = 0
    double nearest_ms = 0;
    for (const std::string name : {"nearest", "ipbasic", "bilateral", "ground-contact"}) {
      CompletionOptions options;
      options.method = CompletionMethodFromString(name);
      const auto completer = DepthCompleter::Create(options);
      const double ms = MedianMs(reps, [&] { completer->Complete(input); });
      if (name == "nearest") nearest_ms = ms;
      row[name] = ms;
      row[name + "_vs_nearest"] = ms / nearest_ms;
    }
    out[std::to_string(w) + "x" + std::to_string(h)] = row;
  }
  std::printf("%s\n", out.dump(2).c_str());
  return 0;
}
