// MapReprojector::Reproject alone at a dataset's ground-truth query poses, with the default
// options (the baseline) and, alternated pose by pose so that all see the same
// machine, with every dense point projected (no culling by view, no levels of
// detail), without the free-space test and with it on every point, and at each
// --lod points per pixel. Per variant: time per call and its
// stages (ReprojectStats), the share of the dense cloud drawn, how its prior differs
// from the baseline's (frames whose depth, colour and point ids are the same bytes;
// abs_rel over the pixels both have; the ratio of their pixel counts) and from the
// ground truth where the dataset has depth (abs_rel and coverage over GT pixels in
// [0.1, 10] m, mean over frames; people included, no masks).
// Times: wall (median_ms) and the process's CPU time (median_cpu_ms, all threads:
// the work done, whatever share of a shared machine it got).
// Usage: reproject_bench --dataset DIR --map MAP [--frames N] [--rounds R] [--lod P]...
//   DIR/query_gt/sensors/trajectories.txt gives the poses, DIR/query the camera.
//   RB_SAVE=DIR writes DIR/<frame>.bin, the default prior's depth, colour and point
//   ids, to compare builds byte for byte.
#include <time.h>

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "depth/reproject_map.h"
#include "mapping/map_bundle.h"
#include "core/runtime_tuning.h"

using namespace dnd;

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// CPU time of the whole process (every thread), ms: on a shared machine the work a
// call did, whatever share of the cores it got.
double ProcessCpuMs() {
  timespec t{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec * 1e3 + t.tv_nsec * 1e-6;
}

bool SameBytes(const cv::Mat& a, const cv::Mat& b) {
  if (a.size() != b.size() || a.type() != b.type()) return false;
  const size_t bytes = a.total() * a.elemSize();
  return a.isContinuous() && b.isContinuous() && std::equal(a.data, a.data + bytes, b.data);
}

struct Variant {
  std::string name;
  ReprojectOptions options;
  std::vector<double> ms, cpu_ms, gt_abs_rel, gt_coverage, abs_rel, pixel_ratio, drawn_fraction;
  std::map<std::string, std::vector<double>> stages;
  int identical = 0;
};

}  // namespace

int main(int argc, char** argv) {
  TuneRuntimeForInference(argv);
  fs::path dataset, map_dir;
  int frames = 0, rounds = 1;
  std::vector<double> lods;  // extra variants: levels of detail at these points per pixel
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << "usage: reproject_bench --dataset DIR --map MAP [--frames N] [--rounds R] [--lod P]...\n";
      return 0;
    }
    if (i + 1 >= argc) {
      std::cerr << "reproject_bench: " << a << " needs a value\n";
      return 2;
    }
    if (a == "--dataset")
      dataset = argv[++i];
    else if (a == "--map")
      map_dir = argv[++i];
    else if (a == "--frames")
      frames = std::atoi(argv[++i]);
    else if (a == "--rounds")
      rounds = std::max(1, std::atoi(argv[++i]));
    else if (a == "--lod")
      lods.push_back(std::atof(argv[++i]));
    else {
      std::cerr << "reproject_bench: unknown argument " << a << "\n";
      return 2;
    }
  }
  if (dataset.empty() || map_dir.empty()) {
    std::cerr << "reproject_bench: --dataset and --map are required\n";
    return 2;
  }
  nlohmann::json out;
  try {
    const MapBundle map = MapBundle::Load(map_dir);
    const Kapture query = ReadKapture(dataset / "query");
    const Kapture gt = ReadKapture(dataset / "query_gt");
    std::vector<std::pair<Camera, Rigid3d>> views;
    std::vector<cv::Mat> gt_depth;  // empty where the dataset has none
    for (const KaptureRecord& record : query.records_camera) {
      const auto pose = gt.CamFromWorld(record);
      if (!pose) continue;
      const Camera& camera = query.Sensor(record.sensor_id).camera;
      views.emplace_back(camera, *pose);
      const KaptureRecord* depth = gt.DepthRecordForImagePath(record.path);
      gt_depth.push_back(
          depth ? ReadKaptureDepth(RecordPath(dataset / "query_gt", *depth).string(), camera.width, camera.height)
                : cv::Mat());
      if (frames > 0 && static_cast<int>(views.size()) >= frames) break;
    }
    if (views.empty()) throw InputError(dataset.string() + ": no query with a ground-truth pose");

    std::vector<Variant> variants(2);
    variants[0].name = "default";
    variants[1].name = "every_point";
    variants[1].options.cull_blocks = false;
    variants[1].options.lod_points_per_px = 0;
    // The free-space test (ReprojectOptions::test_free_space, off by default) on for
    // the dense points with observing views, and on for every drawn point.
    variants.emplace_back();
    variants.back().name = "free_space";
    variants.back().options.test_free_space = true;
    variants.emplace_back();
    variants.back().name = "free_space_all_points";
    variants.back().options.test_free_space = true;
    variants.back().options.free_space_all_points = true;
    for (double lod : lods) {
      Variant v;
      v.name = "lod_" + std::to_string(lod);
      v.options.lod_points_per_px = lod;
      variants.push_back(v);
    }
    const Variant& baseline = variants.front();
    // What the map's projection needs beyond the map (block index, visibility
    // model): built once, timed apart. The first call, which builds the camera's
    // fold-free cells when it has distortion, is not timed.
    Timer prepare_timer;
    const MapReprojector reprojector(map);
    out["prepare_ms"] = prepare_timer.ElapsedMs();
    reprojector.Reproject(views.front().first, views.front().second);
    for (int round = 0; round < rounds; ++round)
      for (size_t f = 0; f < views.size(); ++f) {
        const auto& [camera, cam_from_world] = views[f];
        std::vector<SparsePrior> priors(variants.size());
        // Rotate the order per frame, so that no variant always runs first.
        for (size_t j = 0; j < variants.size(); ++j) {
          const size_t v = (j + f + round) % variants.size();
          Timer timer;
          const double cpu = ProcessCpuMs();
          priors[v] = reprojector.Reproject(camera, cam_from_world, variants[v].options);
          variants[v].ms.push_back(timer.ElapsedMs());
          variants[v].cpu_ms.push_back(ProcessCpuMs() - cpu);
        }
        const SparsePrior& base = priors.front();
        if (const char* save = std::getenv("RB_SAVE"); save != nullptr && round == 0) {
          std::ofstream file(std::string(save) + "/" + std::to_string(f) + ".bin", std::ios::binary);
          for (const cv::Mat* m : {&priors[0].depth, &priors[0].color, &priors[0].point_id})
            file.write(reinterpret_cast<const char*>(m->data), m->total() * m->elemSize());
        }
        for (size_t v = 0; v < variants.size(); ++v) {
          Variant& variant = variants[v];
          const SparsePrior& prior = priors[v];
          const ReprojectStats& s = prior.stats;
          variant.stages["project"].push_back(s.project_ms);
          variant.stages["discs"].push_back(s.discs_ms);
          variant.stages["zbuffer"].push_back(s.zbuffer_ms);
          variant.stages["free_space"].push_back(s.free_space_ms);
          variant.stages["output"].push_back(s.output_ms);
          variant.drawn_fraction.push_back(s.dense_points > 0 ? double(s.dense_drawn) / s.dense_points : 0.0);
          if (round == 0)
            variant.identical += SameBytes(prior.depth, base.depth) && SameBytes(prior.color, base.color) &&
                                 SameBytes(prior.point_id, base.point_id);
          double sum = 0;
          int both = 0;
          for (int i = 0; i < prior.depth.rows * prior.depth.cols; ++i) {
            const float a = prior.depth.at<float>(i), b = base.depth.at<float>(i);
            if (a > 0 && b > 0) sum += std::abs(a - b) / b, ++both;
          }
          variant.abs_rel.push_back(both > 0 ? sum / both : 0.0);
          // Against the ground truth as `dnd eval depth` measures it (GT in [0.1, 10] m).
          if (round == 0 && !gt_depth[f].empty()) {
            double gt_sum = 0;
            int valid = 0, covered = 0;
            for (int i = 0; i < prior.depth.rows * prior.depth.cols; ++i) {
              const float g = gt_depth[f].at<float>(i), d = prior.depth.at<float>(i);
              if (!(g >= 0.1f && g <= 10.f)) continue;
              ++valid;
              if (d > 0) gt_sum += std::abs(d - g) / g, ++covered;
            }
            variant.gt_abs_rel.push_back(covered > 0 ? gt_sum / covered : 0.0);
            variant.gt_coverage.push_back(valid > 0 ? double(covered) / valid : 0.0);
          }
          const int base_pixels = cv::countNonZero(base.depth);
          variant.pixel_ratio.push_back(base_pixels > 0 ? double(cv::countNonZero(prior.depth)) / base_pixels : 1.0);
        }
      }
    out["map"] = map_dir.string();
    out["dense_points"] = map.dense.size();
    out["frames"] = views.size();
    out["rounds"] = rounds;
    out["baseline"] = baseline.name;
    auto mean = [](const std::vector<double>& x) {
      double sum = 0;
      for (double value : x) sum += value;
      return x.empty() ? 0.0 : sum / x.size();
    };
    for (const Variant& v : variants) {
      nlohmann::json stages;
      for (const auto& [stage, ms] : v.stages) stages[stage] = Median(ms);
      out["variants"][v.name] = {
          {"median_ms", Median(v.ms)},
          {"median_cpu_ms", Median(v.cpu_ms)},
          {"gt_abs_rel_mean", mean(v.gt_abs_rel)},
          {"gt_coverage_mean", mean(v.gt_coverage)},
          {"stage_median_ms", stages},
          {"dense_drawn_fraction", Median(v.drawn_fraction)},
          {"identical_to_baseline_frames", v.identical},
          {"abs_rel_vs_baseline_max", *std::max_element(v.abs_rel.begin(), v.abs_rel.end())},
          {"pixels_vs_baseline_min", *std::min_element(v.pixel_ratio.begin(), v.pixel_ratio.end())}};
    }
  } catch (const std::exception& e) {
    std::cerr << "reproject_bench: " << e.what() << "\n";
    return 1;
  }
  std::cout << out.dump(2) << "\n";
  return 0;
}
