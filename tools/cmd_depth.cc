// `dnd depth`: dense metric depth for query images at given poses (DESIGN.md §5).
#include <algorithm>
#include <mutex>
#include <optional>

#include <fmt/format.h>
#include <tbb/parallel_for.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/plane3d.h"
#include "core/progress.h"
#include "datasets/kapture.h"
#include "depth/depth_pipeline.h"
#include "depth/people/person_segmenter.h"
#include "mapping/map_bundle.h"
#include "query/query_output.h"
#include "query/query_pipeline.h"
#include "tools/commands.h"
#include "tools/query_cli.h"

namespace dnd {
namespace {

struct DepthFlags {
  std::string map, input, poses, out;
  std::string method = "network";
  std::string model;
  std::string masks = "learned";
  std::string gt;
  std::string detector;
  std::string people = "contact";
  PersonSegmenterOptions segmenter;
  double max_depth = 20.0;
  double preview_max_depth = 10.0;
  int splat_radius = 1;
  double occlusion_footprint = 0.1;
  bool free_space_test = false;
  std::optional<double> verify_masks;  // unset: as dnd query (QueryPipelineOptions::image_only_verify_masks)
  int mask_growth = MaskGrowthOptions().pixels;
  std::string second_opinion = SecondOpinionOptions().model_path;
  bool no_ceiling_bound = false;
  bool no_floor_bound = false;
  int threads = 0;
};

void RequireDirectory(const std::string& path, const std::string& flag) {
  if (path.empty()) throw InputError(flag + " is required");
  if (!fs::is_directory(path)) throw InputError(path, 0, flag + ": no such folder");
}

void RunDepth(const DepthFlags& flags) {
  ApplyThreads(flags.threads);
  RequireDirectory(flags.map, "--map");
  RequireDirectory(flags.input, "--input");
  if (!fs::is_regular_file(flags.poses)) throw InputError(flags.poses, 0, "--poses: no such file");
  if (flags.out.empty()) throw InputError("--out is required");

  DepthPipelineOptions options;
  options.completion.method = CompletionMethodFromString(flags.method);
  options.completion.model_path = flags.model;
  options.completion.max_depth = flags.max_depth;
  options.completion.people.painting.depth = PeopleDepthFromString(flags.people);
  options.completion.threads = flags.threads;
  options.reproject.splat_radius = flags.splat_radius;
  options.reproject.occlusion_footprint = flags.occlusion_footprint;
  options.reproject.test_free_space = flags.free_space_test;
  options.occluders.source = OccluderMaskSourceFromString(flags.masks);
  options.completion.people.verification.min_inconsistent = flags.verify_masks.value_or(0.0);
  options.completion.people.growth.pixels = flags.mask_growth;
  options.second_opinion.model_path = flags.second_opinion;
  options.ceiling_bound = !flags.no_ceiling_bound;
  options.floor_bound = !flags.no_floor_bound;
  options.detector.model_dir = flags.detector;
  options.segmenter = flags.segmenter;
  if (options.occluders.source == OccluderMaskSource::kGt) RequireDirectory(flags.gt, "--gt (for --masks gt)");
  if (options.occluders.source == OccluderMaskSource::kDetector) RequireDirectory(flags.detector, "--detector");
  std::string why;
  if (!options.Check(&why)) throw InputError("bad option: " + why);
  const MapBundle map = MapBundle::Load(flags.map);
  // The venue's models, and dnd query's verification of people on maps from images alone.
  options = WithVenueModels(options, map, flags.map,
                            flags.verify_masks ? -1.0 : QueryPipelineOptions{}.image_only_verify_masks);

  Kapture query = ReadKapture(flags.input);
  // The kapture reader's checks (finite values, non-zero quaternions, bounded
  // translations, file:line on failure): a NaN pose used to give all-zero depth, exit 0.
  query.trajectories = ReadKaptureTrajectories(flags.poses);
  struct Frame {
    KaptureRecord record;
    Rigid3d cam_from_world;
  };
  std::vector<Frame> frames;
  for (const KaptureRecord& record : query.records_camera)
    if (auto pose = query.CamFromWorld(record)) frames.push_back({record, *pose});
  if (frames.empty())
    throw InputError(flags.poses, 0, "no image of " + flags.input + " has a pose in this file");
  const int without_pose = static_cast<int>(query.records_camera.size() - frames.size());

  const DepthPipeline pipeline(map, options);

  StagingDir staging(flags.out);
  PredictionWriter writer(staging.path(), query);
  std::vector<nlohmann::json> logs(frames.size());
  std::atomic<int> missing_masks{0};
  {
    ProgressBar bar("depth", frames.size());
    tbb::parallel_for(size_t(0), frames.size(), [&](size_t i) {
      const Frame& frame = frames[i];
      const cv::Mat image = ReadImage(RecordPath(flags.input, frame.record).string());
      const Camera& camera = query.Sensor(frame.record.sensor_id).camera;
      cv::Mat mask;
      if (options.occluders.source == OccluderMaskSource::kGt) {
        mask = ReadMaskIfPresent(flags.gt, frame.record.path);
        if (mask.empty()) ++missing_masks;  // no mask file: nobody in the frame
      }
      const DepthFrame result = pipeline.Run(image, camera, frame.cam_from_world, mask);
      writer.Add(frame.record, result.depth, frame.cam_from_world, flags.preview_max_depth);
      if (!result.filtered.person_mask.empty()) {
        // The occluder instances, in the masks/ format, to look at or to score.
        const fs::path mask_out = MaskPath(staging.path() / "occluders", frame.record.path);
        fs::create_directories(mask_out.parent_path());
        WriteMask16(mask_out.string(), result.filtered.person_mask);
      }
      nlohmann::json log = result.Summary();
      log["image"] = frame.record.path;
      logs[i] = std::move(log);
      bar.Tick();
    });
  }
  writer.Finish();

  double prior_points = 0, removed = 0, prior_pixels = 0, ms_reproject = 0, ms_filter = 0, ms_complete = 0;
  for (const auto& log : logs) {
    prior_points += log["prior_points"].get<double>();
    prior_pixels += log["prior_pixels"].get<double>();
    removed += log["removed_pixels"].get<double>();
    ms_reproject += log["timing_ms"]["reproject"].get<double>();
    ms_filter += log["timing_ms"]["filter"].get<double>();
    ms_complete += log["timing_ms"]["complete"].get<double>();
  }
  const double n = static_cast<double>(frames.size());
  const nlohmann::json summary = {
      {"frames", frames.size()},
      {"frames_without_pose", without_pose},
      {"method", flags.method},
      {"masks", flags.masks},
      {"people", flags.people},
      {"floor_plane",
       pipeline.floor_plane_in_world() ? PlaneToJson(*pipeline.floor_plane_in_world()) : nlohmann::json(nullptr)},
      {"floor_source", pipeline.floor_source()},
      {"frames_without_mask", missing_masks.load()},
      {"mean_prior_points", prior_points / n},
      {"removed_pixel_fraction", prior_pixels > 0 ? removed / prior_pixels : 0.0},
      {"mean_ms", {{"reproject", ms_reproject / n}, {"filter", ms_filter / n}, {"complete", ms_complete / n}}},
      {"per_frame", logs}};
  WriteTextFile(staging.path() / "depth_log.json", summary.dump(2) + "\n");
  staging.Commit();

  fmt::print("depth: {} frames ({} without a pose skipped), method {}, masks {}\n", frames.size(), without_pose,
             flags.method, flags.masks);
  fmt::print("  prior: {:.0f} map points per frame, {:.1f} % of prior pixels removed as occluded\n",
             prior_points / n, prior_pixels > 0 ? 100.0 * removed / prior_pixels : 0.0);
  fmt::print("  ms per frame: reproject {:.1f}, occluders {:.1f}, complete {:.1f}\n", ms_reproject / n,
             ms_filter / n, ms_complete / n);
  fmt::print("  wrote {}\n", flags.out);
}

}  // namespace

void AddDepthCommand(CLI::App& app) {
  auto flags = std::make_shared<DepthFlags>();
  CLI::App* sub = app.add_subcommand(
      "depth",
      "Metric dense depth for posed query images: project the map at each pose (sparse prior), "
      "remove prior points that land on people, complete to dense depth");
  sub->footer(
      "Every image of --input with a pose in --poses gets a prediction. PRED is a kapture folder:\n"
      "  sensors/sensors.txt (depth sensors <camera>_depth), sensors/records_depth.txt,\n"
      "  sensors/records_data/<image path with .depth> (float32 metres, 0 = none),\n"
      "  sensors/trajectories.txt (the poses used), preview/<image path>.png (colour previews),\n"
      "  depth_log.json (prior points, removed pixels and time per frame),\n"
      "  occluders/masks/<image>.png (the person instances the occluder source found, 16-bit ids).\n"
      "Masks (removal of occluded prior points): learned runs the person segmenter on the image\n"
      "(--segmenter, default the shipped models/person_segmenter.pt); appearance compares each map\n"
      "point's colour with the query pixel; gt uses --gt DIR/query_gt/masks; detector runs the person detector\n"
      "in --detector (a folder with one .cfg and one .weights, e.g. Yolo-Fastest body); none keeps all.\n"
      "Example: dnd depth --map MAP --input DS/query --poses EST.txt --out PRED --method ipbasic\n"
      "Then:    dnd eval depth --gt DS/query_gt --pred PRED --json eval.json");
  sub->add_option("--map", flags->map, "Map bundle folder (from dnd map)")->required();
  sub->add_option("--input", flags->input, "Query kapture folder (DATASET/query)")->required();
  sub->add_option("--poses", flags->poses,
                  "Poses: a kapture trajectories file (timestamp, device, qw..tz, world->camera), "
                  "e.g. from dnd localize or DATASET/query_gt/sensors/trajectories.txt")
      ->required();
  sub->add_option("--out", flags->out, "Output prediction folder (written atomically)")->required();
  sub->add_option("--method", flags->method,
                  "network (learned), prior (the sparse prior as it is), nearest, ipbasic "
                  "(Ku et al. 2018), bilateral (RGB-guided), ground-contact (people at floor contact depth)")
      ->capture_default_str();
  sub->add_option("--model", flags->model, "Network model .pt (default: the map's own MAP/completion_net.pt when dnd map trained one, else the "
                  "shipped model)");
  sub->add_option("--people", flags->people,
                  "With --method network, people's depth: contact (each person of the masks painted at its "
                  "ground contact over the prediction) or network (the network's own)")
      ->check(CLI::IsMember({"contact", "network"}))
      ->capture_default_str();
  sub->add_option("--masks", flags->masks, "Occluder removal: learned, appearance, gt, detector, none")->capture_default_str();
  sub->add_option("--gt", flags->gt, "DATASET/query_gt, whose masks/ --masks gt uses");
  sub->add_option("--detector", flags->detector, "Person detector folder for --masks detector");
  sub->add_option("--segmenter", flags->segmenter.model_path,
                  "Person segmenter .pt for --masks learned (default: MAP/person_segmenter.pt, the venue's own from dnd map, "
                  "else the shipped models/person_segmenter.pt)");
  sub->add_option("--segmenter-threshold", flags->segmenter.threshold,
                  "Person probability above which --masks learned marks a pixel (0 = the model's own: 0.5 for the "
                  "shipped segmenter, lower for a venue's, see docs/training.md)")->capture_default_str();
  sub->add_option("--segmenter-seed-threshold", flags->segmenter.seed_threshold,
                  "A marked person needs a pixel above this probability; weaker pixels join only where they touch one")
      ->capture_default_str();
  sub->add_option("--boundary-threshold", flags->segmenter.boundary_threshold,
                  "Between-people boundary probability above which --masks learned splits two people")
      ->capture_default_str();
  AddVerifyMasksFlag(sub, &flags->verify_masks, "--masks learned");
  AddMaskGrowthFlag(sub, &flags->mask_growth);
  AddSecondOpinionFlag(sub, &flags->second_opinion);
  AddNoCeilingBoundFlag(sub, &flags->no_ceiling_bound);
  AddNoFloorBoundFlag(sub, &flags->no_floor_bound);
  sub->add_option("--max-depth", flags->max_depth, "Largest output depth, metres")->capture_default_str();
  sub->add_option("--preview-max-depth", flags->preview_max_depth, "Depth at the end of the preview colour map, metres")
      ->capture_default_str();
  sub->add_option("--splat-radius", flags->splat_radius, "Pixels each projected map point covers around it")
      ->capture_default_str();
  sub->add_option("--occlusion-footprint", flags->occlusion_footprint,
                  "Metres each map point hides around it (drops points seen through sparsely mapped "
                  "surfaces; about the map's point spacing; 0 = off)")
      ->capture_default_str();
  sub->add_flag("--free-space-test", flags->free_space_test,
                "On maps with an MVS cloud (--mvs), withhold map points whose line from the camera crosses space "
                "no mapping view saw, between space they did (an unmapped untextured pillar): the prior's AbsRel "
                "falls 3-4x there, the completed depth does not gain, a reprojection costs ~2x (docs/mapping.md)");
  sub->add_option("--threads", flags->threads, "Worker threads (0 = all cores)")->capture_default_str();
  sub->callback([flags] { RunDepth(*flags); });
}

}  // namespace dnd
