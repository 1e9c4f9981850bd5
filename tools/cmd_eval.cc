// dnd eval depth | pose: the evaluation protocol of DESIGN.md §7 over folders, with
// the JSON of §5, a per-frame CSV beside it and a Markdown table on stdout.
// dnd eval map: map points' distance to the true surfaces of a synthetic scene.
#include <iostream>
#include <memory>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "datasets/kapture.h"
#include "mapping/camera_error.h"
#include "mapping/map_bundle.h"
#include "mapping/surface_completeness.h"
#include "mapping/surface_distance.h"
#include "query/eval_depth.h"
#include "query/eval_pose.h"
#include "tools/commands.h"

namespace dnd {
namespace {

struct DepthFlags {
  std::string gt, pred, json, csv;
  DepthEvalOptions options;
  int threads = 0;
};

struct PoseFlags {
  std::string gt, est, json, csv;
  int threads = 0;
};

struct MapFlags {
  std::string map, scene, json;
  SurfaceCompletenessOptions completeness;
  int threads = 0;
};

fs::path CsvBeside(const std::string& json, const std::string& csv) {
  if (!csv.empty()) return csv;
  return fs::path(json).replace_extension(".csv");
}

void RequireDir(const std::string& path, const std::string& what) {
  if (!fs::is_directory(path)) throw InputError(path, 0, what + " folder not found");
}

void RunEvalDepth(const DepthFlags& flags) {
  ApplyThreads(flags.threads);
  RequireDir(flags.gt, "GT");
  RequireDir(flags.pred, "prediction");
  const DepthEvalResult result = EvaluateDepth(flags.gt, flags.pred, flags.options);
  // Both files are computed before either is written, each written atomically.
  const std::string json = result.ToJson().dump(2) + "\n";
  const std::string csv = result.ToCsv();
  WriteTextFile(flags.json, json);
  WriteTextFile(CsvBeside(flags.json, flags.csv), csv);
  std::cout << result.ToMarkdown() << "\nJSON: " << flags.json
            << "  per-frame CSV: " << CsvBeside(flags.json, flags.csv).string() << "\n";
}

struct CamerasFlags {
  std::string map, gt, json;
};

void RunEvalCameras(const CamerasFlags& flags) {
  RequireDir(flags.map, "map");
  RequireDir(flags.gt, "reference kapture");
  const MapBundle map = MapBundle::Load(flags.map);
  const Kapture reference = ReadKapture(flags.gt);
  int stride = 0;
  const nlohmann::json& opt = map.info.contains("options") ? map.info["options"] : nlohmann::json::object();
  if (opt.contains("prior_ba") && opt["prior_ba"].contains("prior_stride"))
    stride = opt["prior_ba"]["prior_stride"].get<int>();
  const MapCameraEvaluation ev = EvaluateMapCameras(map, reference, stride);
  if (!flags.json.empty()) {
    nlohmann::json j = ev.ToJson();
    j["map"] = flags.map;
    j["reference"] = flags.gt;
    WriteTextFile(flags.json, j.dump(2) + "\n");
  }
  std::cout << "Map cameras against " << flags.gt << ": " << ev.Summary();
}

void RunEvalPose(const PoseFlags& flags) {
  ApplyThreads(flags.threads);
  RequireDir(flags.gt, "GT");
  const Kapture gt = ReadKapture(flags.gt);
  if (!gt.HasTrajectories()) {
    throw InputError((fs::path(flags.gt) / "sensors" / "trajectories.txt").string(), 0,
                     "no GT poses (is this a query_gt folder?)");
  }
  // A prediction folder is accepted too: its sensors/trajectories.txt is the estimate.
  fs::path est = flags.est;
  if (fs::is_directory(est)) est = est / "sensors" / "trajectories.txt";
  const Trajectories estimate = ReadKaptureTrajectories(est);
  const PoseEvalResult result = EvaluatePoses(gt, estimate);
  if (result.queries == 0) {
    throw InputError(flags.gt, 0, "no camera record of the GT has a pose: nothing to evaluate");
  }
  const std::string json = result.ToJson().dump(2) + "\n";
  const std::string csv = result.ToCsv();
  WriteTextFile(flags.json, json);
  WriteTextFile(CsvBeside(flags.json, flags.csv), csv);
  std::cout << result.ToMarkdown() << "\nJSON: " << flags.json
            << "  per-query CSV: " << CsvBeside(flags.json, flags.csv).string() << "\n";
}

void RunEvalMap(const MapFlags& flags) {
  ApplyThreads(flags.threads);
  RequireDir(flags.map, "map");
  const AnalyticScene scene = AnalyticScene::Load(flags.scene);
  const MapBundle map = MapBundle::Load(flags.map);
  const MapSurfaceDistance result = MeasureSurfaceDistance(map, scene);
  // ETH3D's table for the cloud that gives the map its density: the dense one when
  // there is one. Completeness counts the surfaces the map's own images see.
  std::vector<Eigen::Vector3d> cloud;
  if (result.has_dense)
    for (const DensePoint& p : map.dense) cloud.push_back(p.point_in_world.cast<double>());
  else
    for (const MapPoint& p : map.points) cloud.push_back(p.point_in_world.cast<double>());
  const SurfaceCompletenessReport eth3d =
      MeasureAccuracyCompleteness(cloud, scene, MapSurfaceViews(map), flags.completeness);
  nlohmann::json out = result.ToJson();
  out["accuracy_completeness"] = eth3d.ToJson();
  out["accuracy_completeness"]["cloud"] = result.has_dense ? "dense" : "sparse";
  out["map"] = flags.map;
  out["scene"] = flags.scene;
  if (!flags.json.empty()) WriteTextFile(flags.json, out.dump(2) + "\n");
  std::cout << "Map points' distance to the nearest surface of " << flags.scene << " ("
            << scene.planes.size() << " rectangles, " << scene.boxes.size() << " boxes):\n\n"
            << result.ToMarkdown() << "\nAccuracy / completeness of the " << (result.has_dense ? "dense" : "sparse")
            << " cloud (" << map.images.size() << " map images' view of the surfaces, "
            << flags.completeness.sample_spacing_m * 100 << " cm samples):\n\n"
            << eth3d.ToMarkdown();
  if (!flags.json.empty()) std::cout << "\nJSON: " << flags.json << "\n";
}

}  // namespace

void AddEvalCommand(CLI::App& app) {
  CLI::App* eval = app.add_subcommand(
      "eval",
      "Evaluate predicted depth or estimated poses against the ground truth of a dataset\n"
      "(DIR/query_gt from dnd synth or dnd import), or a map against a synthetic scene's surfaces,\n"
      "or a map's cameras against a reference trajectory (eval cameras).\n"
      "See 'dnd eval depth --help', 'dnd eval pose --help', 'dnd eval map --help',\n"
      "'dnd eval cameras --help'.");
  eval->require_subcommand(1);

  auto d = std::make_shared<DepthFlags>();
  CLI::App* depth = eval->add_subcommand(
      "depth",
      "Eigen depth metrics (F+B and F) of predictions vs query_gt");
  depth->footer(
      "Eigen et al. depth metrics (AbsRel, SqRel, RMSE, RMSElog, d<1.25^i) of predictions vs GT.\n"
      "Pixels count where GT is in [--min-depth, --max-depth] and the prediction is > 0 and\n"
      "finite, pooled over all frames (each pixel weighs the same). F+B = all such pixels;\n"
      "F = those inside the person masks GT/masks/<image>.png (value > 0); F has pixels 0\n"
      "when there are no masks. coverage = evaluated pixels / valid GT pixels (a dense method\n"
      "reaches 1.0; a frame without prediction lowers it). Predictions are matched by image\n"
      "name (PRED/sensors/records_depth.txt: the image path with .depth, or the same stem), so\n"
      "any order works; their size comes from PRED/sensors/sensors.txt or else from GT.\n"
      "Metric: no scaling unless --median-scale (for scale-free baselines; flagged in the output).\n"
      "Writes --json {\"frames\",\"F+B\":{abs_rel,sq_rel,rmse,rmse_log,d1,d2,d3,pixels,coverage},\"F\":{...}},\n"
      "a per-frame CSV beside it (same name, .csv) and a Markdown table on stdout.\n"
      "Example: dnd eval depth --gt DATA/query_gt --pred PRED --json depth.json");
  depth->add_option("--gt", d->gt, "GT kapture folder with records_depth (e.g. DATA/query_gt)")->required();
  depth->add_option("--pred", d->pred, "Prediction folder written by dnd depth / dnd query")->required();
  depth->add_option("--json", d->json, "Output JSON file (the CSV goes beside it)")->required();
  depth->add_option("--csv", d->csv, "Per-frame CSV path (default: the JSON path with .csv)");
  depth->add_option("--max-depth", d->options.max_depth, "Largest GT depth evaluated, metres")->capture_default_str();
  depth->add_option("--min-depth", d->options.min_depth, "Smallest GT depth evaluated, metres")->capture_default_str();
  depth->add_flag("--median-scale", d->options.median_scale,
                  "Scale each predicted frame by median(GT)/median(pred) first (scale-free methods only)");
  depth->add_option("--threads", d->threads, "Threads (0 = all cores)")->capture_default_str();
  depth->callback([d] {
    std::string why;
    if (!d->options.Check(&why)) throw InputError(why);
    RunEvalDepth(*d);
  });

  auto p = std::make_shared<PoseFlags>();
  CLI::App* pose = eval->add_subcommand(
      "pose",
      "Pose errors, medians and recalls of estimated query poses vs query_gt");
  pose->footer(
      "Pose errors of estimated query poses vs GT: camera-centre distance (m) and rotation\n"
      "angle (deg) per query, medians over registered queries, recall at (0.1 m, 1 deg),\n"
      "(0.25 m, 2 deg), (1 m, 5 deg) over ALL GT queries (a query missing from the estimate\n"
      "counts as not registered). The estimate is a kapture trajectories file\n"
      "('timestamp, sensor_id, qw, qx, qy, qz, tx, ty, tz', world->camera) matched to the GT\n"
      "camera records by (timestamp, sensor id); a prediction folder may be given instead\n"
      "(its sensors/trajectories.txt is used).\n"
      "Writes --json {\"queries\",\"registered\",\"median_t_m\",\"median_r_deg\",\n"
      "\"recall\":{\"0.1m_1deg\",\"0.25m_2deg\",\"1m_5deg\"}}, a per-query CSV beside it and a table.\n"
      "Example: dnd eval pose --gt DATA/query_gt --est EST.txt --json pose.json");
  pose->add_option("--gt", p->gt, "GT kapture folder with trajectories (e.g. DATA/query_gt)")->required();
  pose->add_option("--est", p->est, "Estimated trajectories.txt (from dnd localize) or a prediction folder")->required();
  pose->add_option("--json", p->json, "Output JSON file (the CSV goes beside it)")->required();
  pose->add_option("--csv", p->csv, "Per-query CSV path (default: the JSON path with .csv)");
  pose->add_option("--threads", p->threads, "Threads (0 = all cores)")->capture_default_str();
  pose->callback([p] { RunEvalPose(*p); });

  auto m = std::make_shared<MapFlags>();
  CLI::App* map = eval->add_subcommand(
      "map",
      "Map points' distance to the true surfaces of a synthetic scene (scene.json)");
  map->footer(
      "Distance of every map point (points.bin) and, separately, every dense point (dense.bin)\n"
      "to the nearest analytic surface of a dnd synth scene.json: its rectangles ('planes') and\n"
      "the faces of its solid boxes (a point inside a box counts its distance to the nearest face).\n"
      "People are not in scene.json: points on people who walked through the mapping recording\n"
      "count as far from every surface. Prints median, 90th percentile, mean and the fractions\n"
      "within 1 cm and 5 cm; --json writes {\"sparse\": {points, median_m, p90_m, mean_m,\n"
      "within_1cm, within_5cm}, \"dense\": {...} (when the map has a dense cloud), \"map\", \"scene\"}.\n"
      "Then ETH3D's accuracy / completeness of the dense cloud (else the sparse one), overall and per\n"
      "surface: accuracy = each point's distance to its nearest surface (mean, 95th percentile, share\n"
      "within 2 / 5 / 10 cm); completeness = share of the surface samples (a grid of --sample-spacing)\n"
      "that a map image sees unoccluded with a point within 2 / 5 / 10 cm. JSON key\n"
      "\"accuracy_completeness\": {thresholds_m, cloud, all: {surface, points, accuracy_mean_m,\n"
      "accuracy_p95_m, accuracy: {\"2cm\": ...}, samples, completeness: {...}}, surfaces: [...]}.\n"
      "Example: dnd eval map --map MAP --scene DATA/scene.json --json map_eval.json");
  map->add_option("--map", m->map, "Map bundle folder (dnd map --out)")->required();
  map->add_option("--scene", m->scene, "scene.json of the synthetic dataset the map was built from")->required();
  map->add_option("--json", m->json, "Output JSON file (optional)");
  map->add_option("--sample-spacing", m->completeness.sample_spacing_m,
                  "Grid step of the surface samples for completeness, metres")
      ->capture_default_str();
  map->add_option("--max-view-distance", m->completeness.max_view_distance_m,
                  "Samples farther than this from every map image that sees them do not count (metres, 0 = any)")
      ->capture_default_str();
  map->add_option("--threads", m->threads, "Threads (0 = all cores)")->capture_default_str();
  map->callback([m] { RunEvalMap(*m); });

  auto c = std::make_shared<CamerasFlags>();
  CLI::App* cams = eval->add_subcommand(
      "cameras", "Map database cameras against a reference trajectory (e.g. a --poses unknown map vs GT)");
  cams->footer(
      "Per database image of the map that the reference kapture has a pose for: camera centre error\n"
      "(metres, as stored: the map is metric) and rotation error (degrees). Prints the count, max and\n"
      "rms; for a --poses unknown map built with --prior-stride K > 1 also separately for the cameras\n"
      "with a position prior and those without (held out), and the rms after a further similarity.\n"
      "--json adds the per-camera errors.\n"
      "Example: dnd eval cameras --map MAP --gt DATA/mapping --json cameras.json");
  cams->add_option("--map", c->map, "Map bundle folder (dnd map --out)")->required();
  cams->add_option("--gt", c->gt, "reference kapture folder with trajectories (e.g. DATA/mapping)")->required();
  cams->add_option("--json", c->json, "Output JSON file (optional)");
  cams->callback([c] { RunEvalCameras(*c); });
}

}  // namespace dnd
