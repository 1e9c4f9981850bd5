// End-to-end latency of POST /v1/query?depth=1 at 640x480 (median, p95) and
// throughput with 2 server threads and 2 clients; the baseline, measured in the
// same run, is the same pipeline called in-process (no HTTP, no PNG coding), so
// the difference is the service's own cost. Target (DESIGN.md §8): median <= 100 ms.
// Per-stage medians: stage_median_ms (in-process baseline) and
// http_1_client_stage_median_ms (the server's timing_ms of the one-client requests).
// in_process_stages_in_series: the same pipeline with overlap_occluders off (person
// masks found after localisation instead of beside it), alternated request by
// request with the baseline, so the two see the same machine.
// in_process_without_second_opinion: the same with --second-opinion none (one
// segmenter), alternated request by request with the baseline.
// in_process_other_thread: the baseline's requests again from a second thread.
// http_latency_1_client_jpeg: the one-client requests with the frames sent as JPEG
// (quality 95, as cameras stream them) instead of the dataset's PNG files.
// reprojection: MapReprojector::Reproject alone at the baseline's registered poses, with the
// pipeline's options (dense blocks culled by view, drawn at their level of detail)
// and, alternated frame by frame, with culling and levels of detail off (every dense
// point projected: the baseline) and with the levels of detail of before issue 22
// item 0 (`lod_1_point_per_px`: lod_points_per_px 1, the default until then), their
// stages (ReprojectStats) and how far the priors differ from the baseline's (abs_rel
// over the pixels both have, and the ratio of their pixel counts).
// Usage: query_bench [--dataset DIR --map MAP] [--dnd PATH] [--requests N] [--method M]
// Without --dataset, renders the synthetic venue at 640x480 (seed 11) and maps it
// with the dnd binary (default: ../dnd beside this executable).
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <mutex>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "depth/reproject_map.h"
#include "mapping/map_bundle.h"
#include "tools/commands.h"
#include "tools/query_server.h"
#include "core/runtime_tuning.h"

#include "tests/tools/server_test_util.h"  // last: see there

using namespace dnd;

namespace {

nlohmann::json Stats(std::vector<double> ms) {
  if (ms.empty()) return nullptr;
  std::sort(ms.begin(), ms.end());
  auto q = [&](double p) { return ms[std::min(ms.size() - 1, static_cast<size_t>(p * (ms.size() - 1) + 0.5))]; };
  return {{"n", ms.size()}, {"median_ms", q(0.5)}, {"p95_ms", q(0.95)}, {"min_ms", ms.front()}};
}

using StageTimes = std::map<std::string, std::vector<double>>;

nlohmann::json StageMedians(const StageTimes& stages) {
  nlohmann::json medians = nlohmann::json::object();
  for (const auto& [stage, ms] : stages) medians[stage] = Stats(ms)["median_ms"];
  return medians;
}

// The map's MapReprojector at `poses` with `options` and with culling and levels of detail off,
// alternated pose by pose so that both see the same machine.
nlohmann::json ReprojectionBench(const MapBundle& map, const Camera& camera, const std::vector<Rigid3d>& poses,
                                 const ReprojectOptions& options) {
  ReprojectOptions all_points = options;
  all_points.cull_blocks = false;
  all_points.lod_points_per_px = 0;
  ReprojectOptions one_per_px = options;
  one_per_px.lod_points_per_px = 1;
  std::vector<double> culled_ms, all_ms, one_ms, abs_rel, pixel_ratio, one_abs_rel, one_pixel_ratio;
  StageTimes stages;
  // AbsRel of `prior` against `reference` over the pixels both have, and the ratio
  // of their pixel counts.
  auto compare = [](const SparsePrior& prior, const SparsePrior& reference, std::vector<double>* rel,
                    std::vector<double>* ratio) {
    double sum = 0;
    int both = 0;
    for (int i = 0; i < prior.depth.rows * prior.depth.cols; ++i) {
      const float a = prior.depth.at<float>(i), b = reference.depth.at<float>(i);
      if (a > 0 && b > 0) sum += std::abs(a - b) / b, ++both;
    }
    rel->push_back(both > 0 ? sum / both : 0.0);
    const int reference_pixels = cv::countNonZero(reference.depth);
    ratio->push_back(reference_pixels > 0 ? double(cv::countNonZero(prior.depth)) / reference_pixels : 1.0);
  };
  const MapReprojector reprojector(map);
  for (const Rigid3d& pose : poses) {
    Timer t;
    const SparsePrior culled = reprojector.Reproject(camera, pose, options);
    culled_ms.push_back(t.ElapsedMs());
    t.Restart();
    const SparsePrior all = reprojector.Reproject(camera, pose, all_points);
    all_ms.push_back(t.ElapsedMs());
    t.Restart();
    const SparsePrior one = reprojector.Reproject(camera, pose, one_per_px);
    one_ms.push_back(t.ElapsedMs());
    const ReprojectStats& s = culled.stats;
    for (const auto& [prefix, prior] : {std::pair<std::string, const SparsePrior*>{"", &culled},
                                        {"baseline.", &all},
                                        {"lod_1_point_per_px.", &one}}) {
      stages[prefix + "project"].push_back(prior->stats.project_ms);
      stages[prefix + "discs"].push_back(prior->stats.discs_ms);
      stages[prefix + "zbuffer"].push_back(prior->stats.zbuffer_ms);
      stages[prefix + "output"].push_back(prior->stats.output_ms);
    }
    stages["blocks_in_view_fraction"].push_back(s.blocks > 0 ? double(s.blocks_in_view) / s.blocks : 0.0);
    stages["dense_drawn_fraction"].push_back(s.dense_points > 0 ? double(s.dense_drawn) / s.dense_points : 0.0);
    stages["lod_1_point_per_px.dense_drawn_fraction"].push_back(
        one.stats.dense_points > 0 ? double(one.stats.dense_drawn) / one.stats.dense_points : 0.0);
    compare(culled, all, &abs_rel, &pixel_ratio);
    compare(one, all, &one_abs_rel, &one_pixel_ratio);
  }
  nlohmann::json out;
  out["poses"] = poses.size();
  out["culled"] = Stats(culled_ms);
  out["all_points_baseline"] = Stats(all_ms);
  out["lod_1_point_per_px"] = Stats(one_ms);
  out["stage_median_ms"] = StageMedians(stages);
  auto median_and_extreme = [](std::vector<double> v, bool low) -> nlohmann::json {
    if (v.empty()) return nullptr;
    std::sort(v.begin(), v.end());
    return {{"median", v[v.size() / 2]}, {low ? "min" : "max", low ? v.front() : v.back()}};
  };
  out["abs_rel_vs_baseline"] = median_and_extreme(abs_rel, false);
  out["pixels_vs_baseline"] = median_and_extreme(pixel_ratio, true);
  out["lod_1_point_per_px_abs_rel_vs_baseline"] = median_and_extreme(one_abs_rel, false);
  out["lod_1_point_per_px_pixels_vs_baseline"] = median_and_extreme(one_pixel_ratio, true);
  return out;
}

std::string Slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

}  // namespace

int main(int argc, char** argv) {
  dnd::TuneRuntimeForInference(argv);
  fs::path dataset, map;
  std::error_code ec;
  fs::path dnd = fs::read_symlink("/proc/self/exe", ec).parent_path().parent_path() / "dnd";
  int requests = 40;
  std::string method = "network";
  const char* usage = "usage: query_bench [--dataset DIR --map MAP] [--dnd PATH] [--requests N] [--method M]\n";
  for (int i = 1; i < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << usage;
      return 0;
    }
    if (i + 1 >= argc) {
      std::cerr << "query_bench: " << a << " needs a value\n" << usage;
      return 2;
    }
    if (a == "--dataset") dataset = argv[i + 1];
    else if (a == "--map") map = argv[i + 1];
    else if (a == "--dnd") dnd = argv[i + 1];
    else if (a == "--requests") requests = std::atoi(argv[i + 1]);
    else if (a == "--method") method = argv[i + 1];
    else {
      std::cerr << "query_bench: unknown option " << a << "\n" << usage;
      return 2;
    }
  }
  if (requests < 1) {
    std::cerr << "query_bench: --requests must be a positive integer\n";
    return 2;
  }
  ApplyThreads(2);
  nlohmann::json out;
  try {
    if (dataset.empty()) {
      const fs::path tmp = fs::temp_directory_path() / ("dnd_query_bench_" + std::to_string(::getpid()));
      dataset = tmp / "dataset";
      map = tmp / "map";
      out["dataset"] = dataset.string();
      const std::string synth = dnd.string() + " synth --preset tiny --seed 11 --width 640 --height 480 --threads 2 --out " +
                                dataset.string() + " >&2";
      const std::string mapping = dnd.string() + " map --threads 2 --input " + (dataset / "mapping").string() +
                                  " --out " + map.string() + " >&2";
      if (std::system(synth.c_str()) != 0 || std::system(mapping.c_str()) != 0) {
        std::cout << nlohmann::json{{"error", "could not make the 640x480 dataset with " + dnd.string()}}.dump(2) << "\n";
        return 1;
      }
    }
    const Kapture query = ReadKapture(dataset / "query");
    std::vector<std::pair<std::string, std::string>> bodies;  // camera id, encoded image (the dataset's PNG)
    std::vector<std::string> jpeg_bodies;                     // the same frames as JPEG, quality 95
    std::vector<cv::Mat> images;
    for (const auto& r : query.records_camera) {
      bodies.push_back({r.sensor_id, Slurp(RecordPath(dataset / "query", r))});
      images.push_back(ReadImage(RecordPath(dataset / "query", r).string()));
      std::vector<unsigned char> jpeg;
      cv::imencode(".jpg", images.back(), jpeg, {cv::IMWRITE_JPEG_QUALITY, 95});
      jpeg_bodies.emplace_back(jpeg.begin(), jpeg.end());
    }
    if (bodies.empty()) throw InputError("no query images");
    const Camera camera = query.Sensor(query.records_camera[0].sensor_id).camera;
    out["omp_wait_policy"] = OpenMpWaitPolicy();
    out["resolution"] = std::to_string(camera.width) + "x" + std::to_string(camera.height);
    out["frames"] = bodies.size();

    QueryPipelineOptions options;
    options.depth.completion.threads = 1;  // as `dnd serve` runs it (tools/query_cli.cc)
    options.depth.completion.method = CompletionMethodFromString(method);
    options.warm_up = true;  // as `dnd serve` loads it
    std::shared_ptr<const QueryPipeline> pipeline;
    Timer load;
    // One bundle for the pipelines and the reprojection bench, with the map's own
    // models as `dnd serve` uses them (QueryPipeline::Load).
    const auto bundle = std::make_shared<const MapBundle>(MapBundle::Load(map));
    options = WithVenueModels(options, *bundle, map);
    try {
      pipeline = QueryPipeline::Create(bundle, options);
    } catch (const InputError& e) {
      if (options.depth.completion.method != CompletionMethod::kNetwork) throw;
      // No shipped model yet: measure the service with a classical completion, and say so.
      out["note"] = std::string("network unavailable (") + e.what() + "); measured with ipbasic";
      options.depth.completion.method = CompletionMethod::kIpBasic;
      pipeline = QueryPipeline::Create(bundle, options);
    }
    out["load_and_warm_up_ms"] = load.ElapsedMs();
    out["pipeline"] = pipeline->Describe();

    QueryPipelineOptions series_options = options;
    series_options.overlap_occluders = false;
    const std::shared_ptr<const QueryPipeline> series = QueryPipeline::Create(bundle, series_options);
    QueryPipelineOptions single_options = options;
    single_options.depth.second_opinion.model_path = "none";
    const std::shared_ptr<const QueryPipeline> single = QueryPipeline::Create(bundle, single_options);

    // Baseline: in-process, one request at a time.
    std::vector<double> direct, in_series, one_segmenter;
    StageTimes stages;
    int registered = 0;
    std::vector<Rigid3d> registered_poses;
    for (int i = 0; i < requests; ++i) {
      const size_t k = i % images.size();
      Timer t;
      const QueryResult r = pipeline->Query(images[k], camera, true);
      direct.push_back(t.ElapsedMs());
      registered += r.registered();
      if (r.registered()) registered_poses.push_back(r.localization.cam_from_world);
      for (const auto& [s, ms] : r.timing_ms) stages[s].push_back(ms);
      Timer ts;
      series->Query(images[k], camera, true);
      in_series.push_back(ts.ElapsedMs());
      Timer t1;
      single->Query(images[k], camera, true);
      one_segmenter.push_back(t1.ElapsedMs());
    }
    // The same requests from a thread other than main, as the server's workers call
    // the pipeline: the gap between in-process and server stage times shows here.
    {
      std::vector<double> other;
      StageTimes other_stages;
      std::thread worker([&] {
        for (int i = 0; i < requests; ++i) {
          Timer t;
          const QueryResult r = pipeline->Query(images[i % images.size()], camera, true);
          other.push_back(t.ElapsedMs());
          for (const auto& [s, ms] : r.timing_ms) other_stages[s].push_back(ms);
        }
      });
      worker.join();
      out["in_process_other_thread"] = Stats(other);
      out["in_process_other_thread_stage_median_ms"] = StageMedians(other_stages);
    }
    out["baseline_in_process"] = Stats(direct);
    out["in_process_stages_in_series"] = Stats(in_series);
    out["in_process_without_second_opinion"] = Stats(one_segmenter);
    out["baseline_registered"] = registered;
    out["stage_median_ms"] = StageMedians(stages);
    out["reprojection"] = ReprojectionBench(*bundle, camera, registered_poses, options.depth.reproject);

    QueryServerOptions server_options = test::LoopbackServerOptions(&query);
    server_options.threads = 2;
    QueryServer server(pipeline, server_options);
    const int port = server.Bind();
    std::thread thread([&] { server.Run(); });

    // The server's own per-stage times of the one-client requests (response timing_ms).
    StageTimes http_stages;
    int registered_http = 0;  // of the requests whose stages were recorded
    auto post = [&](httplib::Client& c, size_t k, bool record_stages, bool jpeg = false) {
      const std::string path = "/v1/query?depth=1&camera=" + bodies[k].first;
      Timer t;
      auto res = jpeg ? c.Post(path.c_str(), jpeg_bodies[k], "image/jpeg")
                      : c.Post(path.c_str(), bodies[k].second, "image/png");
      const bool ok = res && res->status == 200;
      const double ms = t.ElapsedMs();
      if (ok && record_stages) {
        const nlohmann::json body = nlohmann::json::parse(res->body, nullptr, false);
        if (body.is_object() && body.value("registered", false)) ++registered_http;
        if (body.is_object() && body.contains("timing_ms") && body["timing_ms"].is_object())
          for (const auto& [s, v] : body["timing_ms"].items())
            if (v.is_number()) http_stages[s].push_back(v.get<double>());
      }
      return ok ? ms : -1.0;
    };
    // Latency: one client, one request at a time.
    std::vector<double> http;
    {
      httplib::Client c("127.0.0.1", port);
      c.set_read_timeout(120, 0);
      for (int i = 0; i < requests; ++i) {
        const double ms = post(c, i % bodies.size(), true);
        if (ms >= 0) http.push_back(ms);
      }
    }
    out["http_latency_1_client"] = Stats(http);
    out["http_1_client_stage_median_ms"] = StageMedians(http_stages);
    out["http_1_client_registered"] = registered_http;
    // The same with JPEG bodies, as cameras stream them (the dataset stores PNG).
    {
      http_stages.clear();
      registered_http = 0;
      std::vector<double> jpeg_ms;
      httplib::Client c("127.0.0.1", port);
      c.set_read_timeout(120, 0);
      for (int i = 0; i < requests; ++i) {
        const double ms = post(c, i % bodies.size(), true, true);
        if (ms >= 0) jpeg_ms.push_back(ms);
      }
      out["http_latency_1_client_jpeg"] = Stats(jpeg_ms);
      out["http_1_client_jpeg_stage_median_ms"] = StageMedians(http_stages);
      out["http_1_client_jpeg_registered"] = registered_http;
      size_t bytes = 0;
      for (const auto& b : jpeg_bodies) bytes += b.size();
      out["jpeg_mean_body_bytes"] = bytes / jpeg_bodies.size();
    }
    // Throughput: two clients back to back.
    std::atomic<int> next{0}, done{0};
    std::vector<double> concurrent;
    std::mutex m;
    Timer wall;
    std::vector<std::thread> clients;
    for (int t = 0; t < 2; ++t) {
      clients.emplace_back([&] {
        httplib::Client c("127.0.0.1", port);
        c.set_read_timeout(120, 0);
        for (int i; (i = next++) < requests;) {
          const double ms = post(c, i % bodies.size(), false);
          if (ms < 0) continue;
          ++done;
          std::lock_guard<std::mutex> lock(m);
          concurrent.push_back(ms);
        }
      });
    }
    for (auto& t : clients) t.join();
    const double seconds = wall.ElapsedMs() / 1000;
    out["http_2_clients"] = Stats(concurrent);
    out["throughput_qps_2_threads"] = done / seconds;
    out["target_median_ms"] = 100;
    server.Stop();
    thread.join();
  } catch (const std::exception& e) {
    out["error"] = e.what();
    std::cout << out.dump(2) << "\n";
    return 1;
  }
  std::cout << out.dump(2) << "\n";
  return 0;
}
