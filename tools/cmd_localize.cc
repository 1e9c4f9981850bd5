// dnd localize: every query image of a kapture folder against one loaded map.
#include <algorithm>
#include <atomic>
#include <cstdio>
#include <map>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <tbb/parallel_for.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/progress.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "localize/localizer.h"
#include "mapping/map_bundle.h"
#include "tools/commands.h"
#include "tools/localizer_cli.h"

namespace dnd {
namespace {

struct LocalizeArgs {
  std::string map_dir;
  std::string input;
  std::string out;
  std::string log;
  int threads = 0;
  LocalizerFlags localizer;  // the seed, features, inlier bounds, --top-k, the verification (tools/localizer_cli.h)
};

// The camera of a query record: its sensor in the query kapture, else the map's
// camera of the same id; otherwise the input is inconsistent.
Camera QueryCamera(const Kapture& query, const MapBundle& map, const std::string& sensor_id,
                   const std::string& sensors_file) {
  auto it = query.sensors.find(sensor_id);
  if (it != query.sensors.end()) return it->second.camera;
  auto m = map.cameras.find(sensor_id);
  if (m != map.cameras.end()) return m->second;
  throw InputError(sensors_file, 0,
                   fmt::format("camera '{}' is neither in the query sensors nor in the map", sensor_id));
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

void RunLocalize(const LocalizeArgs& args) {
  ApplyThreads(args.threads);
  const fs::path map_dir(args.map_dir), input(args.input);
  if (!fs::is_directory(map_dir)) throw InputError(args.map_dir, 0, "map bundle folder does not exist");
  if (!fs::is_directory(input / "sensors")) {
    throw InputError(args.input, 0, "not a kapture folder (no sensors/ inside)");
  }
  const Kapture query = ReadKapture(input);
  const std::string sensors_file = (input / "sensors" / "sensors.txt").string();
  if (query.records_camera.empty()) {
    throw InputError((input / "sensors" / "records_camera.txt").string(), 0, "no query images listed");
  }

  Timer load_timer;
  auto map = std::make_shared<const MapBundle>(MapBundle::Load(map_dir));
  LocalizerOptions options;
  ApplyLocalizerFlags(args.localizer, &options);
  auto localizer = Localizer::Create(map, options);
  const double load_s = load_timer.ElapsedMs() / 1000.0;

  // Check everything that can be checked before the long part.
  std::vector<Camera> cameras;
  for (const KaptureRecord& record : query.records_camera) {
    Camera camera = QueryCamera(query, *map, record.sensor_id, sensors_file);
    camera.Validate(sensors_file + " (sensor " + record.sensor_id + ")");
    cameras.push_back(camera);
    const fs::path image_path = RecordPath(input, record);
    if (!fs::is_regular_file(image_path)) throw InputError(image_path.string(), 0, "query image is missing");
  }

  const size_t n = query.records_camera.size();
  std::vector<LocalizationResult> results(n);
  ProgressBar progress("localize", n);
  tbb::parallel_for(size_t(0), n, [&](size_t i) {
    const KaptureRecord& record = query.records_camera[i];
    const fs::path image_path = RecordPath(input, record);
    cv::Mat image;
    try {
      image = ReadImage(image_path.string());
    } catch (const InputError&) {
      throw InputError(image_path.string(), 0, "query image cannot be read");
    }
    try {
      results[i] = localizer->Localize(image, cameras[i]);
    } catch (const InputError& e) {
      throw InputError(image_path.string(), 0, e.what());
    }
    progress.Tick();
  }, tbb::simple_partitioner());
  progress.Finish();

  KaptureTrajectories trajectories;
  std::string log;
  std::map<std::string, std::vector<double>> stage_ms;
  int registered = 0;
  for (size_t i = 0; i < n; ++i) {
    const KaptureRecord& record = query.records_camera[i];
    const LocalizationResult& r = results[i];
    for (const auto& [stage, ms] : r.timing_ms) stage_ms[stage].push_back(ms);
    nlohmann::json entry = r.ToJson();
    entry["timestamp"] = record.timestamp;
    entry["sensor"] = record.sensor_id;
    entry["image"] = record.path;
    log += entry.dump() + "\n";
    if (!r.registered) {
      std::fprintf(stderr, "not localised: %s: %s\n", record.path.c_str(), r.reason.c_str());
      continue;
    }
    ++registered;
    trajectories.emplace(std::make_pair(record.timestamp, record.sensor_id), r.cam_from_world);
  }
  WriteKaptureTrajectories(args.out, trajectories, PoseDigits::kSignificant17);
  if (!args.log.empty()) WriteTextFile(args.log, log);

  std::string stages;
  for (const char* stage : {"features", "retrieval", "matching", "ransac", "refinement", "total"}) {
    stages += fmt::format(" {} {:.1f}", stage, Median(stage_ms[stage]));
  }
  std::printf("localised %d / %zu queries (%.1f%%); map loaded in %.1f s; median ms:%s\nwrote %s\n", registered,
              n, 100.0 * registered / n, load_s, stages.c_str(), args.out.c_str());
}

}  // namespace

void AddLocalizeCommand(CLI::App& app) {
  auto args = std::make_shared<LocalizeArgs>();
  CLI::App* sub = app.add_subcommand(
      "localize",
      "Localise query images against a map bundle.\n"
      "For each image in a kapture folder: RootSIFT features, VLAD retrieval of the top-k database\n"
      "images, FLANN matching (ratio + mutual check) lifted to 2D-3D through the map's points,\n"
      "P3P LO-RANSAC and a Ceres refinement through the (distorted) camera model.\n"
      "Writes a kapture trajectories file (cam_from_world) with one line per localised query;\n"
      "queries that cannot be localised are reported on stderr (and in --log) and skipped.\n"
      "Example: dnd localize --map out/map --input out/ds/query --out out/est.txt --log out/loc.jsonl");
  sub->add_option("--map", args->map_dir, "Map bundle folder (from dnd map)")->required();
  sub->add_option("--input", args->input, "Query kapture folder (sensors/ with records_camera.txt)")->required();
  sub->add_option("--out", args->out, "Output kapture trajectories.txt (world->camera poses)")->required();
  sub->add_option("--log", args->log, "Per-query JSON lines: retrieved images, matches, inliers, "
                                      "reprojection error, covariance, confidence and its checks, ms per stage");
  sub->add_option("--threads", args->threads, "Worker threads (0 = all cores)")->capture_default_str();
  AddLocalizerFlags(sub, &args->localizer);
  sub->callback([args] { RunLocalize(*args); });
}

}  // namespace dnd
