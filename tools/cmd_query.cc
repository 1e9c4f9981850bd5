// dnd query: localise every query image against the map, then complete its depth
// (the per-frame product path, run over a folder).
#include <algorithm>
#include <iostream>
#include <map>
#include <vector>

#include <fmt/format.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "query/query_output.h"
#include "query/query_pipeline.h"
#include "tools/commands.h"
#include "tools/query_cli.h"

namespace dnd {
namespace {

struct QueryFlags {
  std::string map, input, out, masks;
  int threads = 0;
  PipelineFlags pipeline;
};

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

void RunQuery(const QueryFlags& flags) {
  ApplyThreads(flags.threads);
  if (!fs::is_directory(flags.map)) throw InputError(flags.map, 0, "map bundle folder not found");
  const Kapture query = ReadKapture(flags.input);
  if (query.records_camera.empty()) throw InputError(flags.input, 0, "no camera records to query");
  QueryPipelineOptions options = PipelineOptionsFromFlags(flags.pipeline);
  // Given GT masks are what the query uses (whatever --masks says).
  if (!flags.masks.empty()) options.depth.occluders.source = OccluderMaskSource::kGt;
  std::cerr << "dnd query: loading map " << flags.map << "\n";
  auto pipeline = QueryPipeline::Load(flags.map, options);
  // The settings in effect (completion, masks, localiser), as dnd serve's first line gives them.
  const nlohmann::json described = pipeline->Describe();
  std::cerr << "dnd query: pipeline " << described.dump() << "\n";

  StagingDir staging(flags.out);
  PredictionWriter writer(staging.path(), query);
  nlohmann::json log = nlohmann::json::array();
  std::map<std::string, std::vector<double>> times;
  int registered = 0;
  ProgressBar progress("query", query.records_camera.size());
  for (const auto& record : query.records_camera) {
    const Camera& camera = query.Sensor(record.sensor_id).camera;
    const cv::Mat image = ReadImage(RecordPath(flags.input, record).string());
    QueryResult result;
    if (flags.masks.empty()) {
      result = pipeline->Query(image, camera, true);
    } else {
      // Masks given: localise first, then complete at that pose with the mask.
      result = pipeline->Query(image, camera, false);
      if (result.registered()) {
        const cv::Mat mask = ReadMaskIfPresent(flags.masks, record.path);
        QueryResult depth = pipeline->DepthAtPose(image, camera, result.localization.cam_from_world, mask);
        result.depth = depth.depth;
        result.prior_points = depth.prior_points;
        result.removed_pixels = depth.removed_pixels;
        result.people = depth.people;
        result.ceiling_lowered_pixels = depth.ceiling_lowered_pixels;
        result.floor_lowered_pixels = depth.floor_lowered_pixels;
        for (const auto& [k, v] : depth.timing_ms) result.timing_ms[k == "total" ? "depth_total" : k] = v;
      }
    }
    if (result.registered()) ++registered;
    writer.Add(record, result.depth,
               result.registered() ? std::optional<Rigid3d>(result.localization.cam_from_world) : std::nullopt,
               options.depth.completion.max_depth);
    nlohmann::json entry = result.ToJson();
    entry["image"] = record.path;
    entry["timestamp"] = record.timestamp;
    entry["sensor"] = record.sensor_id;
    entry["retrieved"] = result.localization.retrieved;
    log.push_back(entry);
    for (const auto& [k, v] : result.timing_ms) times[k].push_back(v);
    progress.Tick();
  }
  progress.Finish();
  writer.Finish();
  WriteTextFile(staging.path() / "query_log.json", log.dump(2) + "\n");
  staging.Commit();

  const std::string method = described.value("method", "");
  std::cout << fmt::format("registered {} / {} queries; depth written to {} ({}{}, segmenter {})\n", registered,
                           query.records_camera.size(), flags.out, method,
                           method == "network" ? " " + described.value("model", "") : std::string(),
                           described.value("segmenter", ""));
  std::cout << "median ms per stage:";
  for (const auto& [k, v] : times)
    if (k.rfind("localize.", 0) != 0) std::cout << fmt::format(" {} {:.1f}", k, Median(v));
  std::cout << "\nposes: " << (fs::path(flags.out) / "sensors" / "trajectories.txt").string()
            << "  per-frame log: " << (fs::path(flags.out) / "query_log.json").string() << "\n";
}

}  // namespace

void AddQueryCommand(CLI::App& app) {
  auto flags = std::make_shared<QueryFlags>();
  CLI::App* cmd = app.add_subcommand(
      "query",
      "Localise each query image in the map and complete its metric dense depth.\n"
      "Writes PRED as kapture depth records (sensors/records_depth.txt + .depth, metres),\n"
      "the estimated poses (sensors/trajectories.txt, world->camera), colour previews\n"
      "(preview/) and a per-frame log (query_log.json: inliers, prior points, ms per stage).\n"
      "Example: dnd query --map MAP --input DATA/query --out PRED\n"
      "         dnd eval depth --gt DATA/query_gt --pred PRED --json depth.json");
  cmd->add_option("--map", flags->map, "Map bundle folder (from dnd map)")->required();
  cmd->add_option("--input", flags->input, "Query kapture folder (images + sensors), e.g. DATA/query")->required();
  cmd->add_option("--out", flags->out, "Output folder (written atomically)")->required();
  cmd->add_option("--gt", flags->masks,
                  "DATASET/query_gt, whose masks/<image>.png person masks the query uses (implies --masks gt): "
                  "an ablation with GT masks");
  cmd->add_option("--threads", flags->threads, "Threads (0 = all cores)")->capture_default_str();
  AddPipelineFlags(cmd, &flags->pipeline);
  cmd->callback([flags] { RunQuery(*flags); });
}

}  // namespace dnd
