// dnd map: a metric venue map bundle from a mapping recording (mapping/build_map.h),
// plus the retrieval index the localiser needs (localize/retrieval.h).
#include <unistd.h>

#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/timer.h"
#include "datasets/synth_venue.h"
#include "depth/completion.h"
#include "depth/network/train_network.h"
#include "depth/network/train_segmenter.h"
#include "depth/person_segmenter.h"
#include "localize/retrieval.h"
#include "mapping/build_map.h"
#include "tools/commands.h"

namespace dnd {
namespace {

struct MapFlags {
  std::string input, out, source = "auto", poses = "auto", workspace, json;
  bool mvs = false, dense = false, keep_people = false, keep_transients = false, no_venue_segmenter = false;
  bool no_venue_network = false;
  int venue_segmenter_steps = 300;
  double venue_segmenter_threshold = 0.3;
  int venue_network_steps = 200;
  int threads = 0;
  int max_features = FeatureOptions{}.max_features;
  int first_octave = MapBuildOptions{}.features.first_octave;
  int target_features = MapBuildOptions{}.features.target_features;
  int sequential_overlap = PairSelectionOptions{}.sequential_overlap;
  int pose_neighbors = PairSelectionOptions{}.pose_neighbors;
  int retrieval_pairs = PairSelectionOptions{}.retrieval_neighbors;
  std::string colmap = "colmap";
  bool no_prior_ba = false;
  double prior_sigma = PriorBundleAdjustmentOptions{}.position_sigma_m;
  int prior_stride = 1;
  int exhaustive_up_to = MapBuildOptions{}.pairs.exhaustive_up_to;
  int abs_pose_min_inliers = MapBuildOptions{}.mapper.abs_pose_min_num_inliers;
  double abs_pose_min_inlier_ratio = MapBuildOptions{}.mapper.abs_pose_min_inlier_ratio;
  double init_min_tri_angle = MapBuildOptions{}.mapper.init_min_tri_angle_deg;
};

void TrainVenueSegmenter(const MapFlags& flags, const fs::path& bundle, MapBuildReport* report) {
  // The venue's own people teach the segmenter (issue: the synthetic-only one finds
  // people in real rooms where there are none): fine-tuned from the shipped model
  // on the recording's frames with the transient test's mover masks as labels and
  // the sensor depth as head-width labels. Crowded synthetic frames are rehearsed
  // beside them, so that a recording with few people does not teach it that people
  // are rare (tiny seed 1, 2 people in its mapping run: F 0.234 -> 0.395 without).
  // Recordings with masks of their own use those with dnd train-segmenter instead.
  const bool own_masks = fs::is_directory(fs::path(flags.input) / "masks");
  if (!report->transients.ran || own_masks || flags.no_venue_segmenter) return;
  Timer segmenter_timer;
  TrainSegmenterOptions seg;
  // Removed however training ends.
  struct TempDir {
    fs::path path = fs::temp_directory_path() / fmt::format("dnd_map_rehearsal_{}", static_cast<long>(::getpid()));
    TempDir() { fs::create_directories(path); }
    ~TempDir() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  } rehearsal_dir;
  const fs::path& rehearsal = rehearsal_dir.path;
  for (uint64_t seed : {100, 101}) {  // the shipped segmenter's own training seeds
    SynthOptions synth;
    synth.preset = SynthPreset::kTiny;
    synth.seed = seed;
    synth.train_depth = true;
    const fs::path dir = rehearsal / ("s" + std::to_string(seed));
    GenerateSyntheticVenue(synth, dir);
    seg.inputs.push_back(dir / "train");
    seg.scale_depth.push_back(dir / "train_gt");
  }
  seg.maps = {bundle};
  seg.init = DefaultSegmenterPath();
  seg.architecture_from_init = true;
  seg.scale = true;
  seg.scale_weight = 2.0;
  seg.steps = flags.venue_segmenter_steps;
  seg.batch = 4;
  seg.crop_width = 320;
  seg.crop_height = 240;
  seg.learning_rate = 3e-4;
  // A person pixel the segmenter misses takes the background's depth (AbsRel ~1 on
  // it); a false one is painted near the surface it shows. The venue model, taught
  // by one recording's cameras, is less sure of people seen otherwise at query time,
  // so it decides at a lower probability (docs/training.md, "Venue segmenter").
  seg.person_threshold = flags.venue_segmenter_threshold;
  seg.out = bundle / kVenueSegmenterFile;
  seg.threads = flags.threads;
  const TrainSegmenterReport seg_report = TrainSegmenter(seg);
  report->stage_seconds.push_back({"venue_segmenter", segmenter_timer.ElapsedMs() / 1000.0});
  report->notes.push_back("venue " + seg_report.Summary() + " -> " + (fs::path(flags.out) / kVenueSegmenterFile).string());
}

void TrainVenueNetwork(const MapFlags& flags, const fs::path& bundle, MapBuildReport* report) {
  // The completion network learns the venue too. A recording with depth supervises
  // it directly: the shipped model fine-tuned with L1 to the recording's own sensor
  // depth, people included, from priors reprojected from this map with the movers
  // (the recording's masks, else the transient test's) taken out, as at query time.
  // Self-supervision (photometric + FSC + NSC) on the same frames was worse than the
  // shipped model on the Bonn crowd (the camera turns on the spot, so neighbouring
  // frames hardly constrain depth); the sensor depth is what such a recording has.
  if (report->source != "depth" || flags.no_venue_network) return;
  Timer network_timer;
  TrainNetworkOptions net;
  net.maps = {bundle};
  net.inputs = {flags.input};
  net.supervised = {flags.input};
  net.init = DefaultModelPath();
  net.architecture_from_init = true;
  net.steps = flags.venue_network_steps;
  net.batch = 4;
  net.num_scales = 2;
  net.learning_rate = 1e-4;
  net.prior_masks = "gt";
  net.threads = flags.threads;
  net.checkpoint_every = flags.venue_network_steps + 1;  // no checkpoint inside the bundle
  net.out = bundle / kVenueModelFile;
  net.log = bundle / "completion_net.loss.csv";
  try {
    const TrainNetworkReport net_report = TrainNetwork(net);
    report->notes.push_back("venue network: " + net_report.Summary() + " -> " + (fs::path(flags.out) / kVenueModelFile).string());
  } catch (const InputError& e) {
    // The bundle is complete without it (queries use the shipped model); say why.
    std::cerr << "WARNING: dnd map: no venue network (" << e.what() << "); queries use the shipped model\n";
    report->notes.push_back(std::string("venue network skipped: ") + e.what());
  }
  report->stage_seconds.push_back({"venue_network", network_timer.ElapsedMs() / 1000.0});
}

void RunMap(const MapFlags& flags) {
  ApplyThreads(flags.threads);
  MapBuildOptions options;
  options.source = MapSourceFromString(flags.source);
  options.poses = MapPosesFromString(flags.poses);
  options.mvs = flags.mvs;
  options.dense = flags.dense;
  options.person_masks = !flags.keep_people;
  options.remove_transients = !flags.keep_transients;
  options.threads = flags.threads;
  options.features.max_features = flags.max_features;
  options.features.first_octave = flags.first_octave;
  options.features.target_features = flags.target_features;
  options.pairs.sequential_overlap = flags.sequential_overlap;
  options.pairs.pose_neighbors = flags.pose_neighbors;
  options.pairs.retrieval_neighbors = flags.retrieval_pairs;
  options.colmap.binary = flags.colmap;
  options.workspace = flags.workspace;
  options.position_prior_ba = !flags.no_prior_ba;
  options.prior_ba.adjustment.position_sigma_m = flags.prior_sigma;
  options.prior_ba.prior_stride = flags.prior_stride;
  options.pairs.exhaustive_up_to = flags.exhaustive_up_to;
  options.mapper.abs_pose_min_num_inliers = flags.abs_pose_min_inliers;
  options.mapper.abs_pose_min_inlier_ratio = flags.abs_pose_min_inlier_ratio;
  options.mapper.init_min_tri_angle_deg = flags.init_min_tri_angle;
  std::string why;
  if (!options.Check(&why)) throw InputError("dnd map: " + why);
  if (fs::absolute(flags.out).lexically_normal() == fs::absolute(flags.input).lexically_normal())
    throw InputError(flags.out, 0, "--out must differ from --input");

  MapBuildReport report;
  MapBundle map = BuildMap(flags.input, options, &report);
  Timer timer;
  BuildRetrievalIndex(&map);
  const double retrieval_s = timer.ElapsedMs() / 1000.0;
  report.stage_seconds.push_back({"retrieval_index", retrieval_s});
  map.info["timings_s"]["retrieval_index"] = retrieval_s;
  map.info["build"] = report.ToJson();
  // The bundle is finished in a staging folder: the venue's models train on the saved
  // bundle, and a failure or a kill at any point leaves no (or the old) bundle at --out.
  StagingDir staging(flags.out);
  const fs::path bundle = staging.path();
  timer.Restart();
  map.Save(bundle);
  report.stage_seconds.push_back({"save", timer.ElapsedMs() / 1000.0});
  TrainVenueSegmenter(flags, bundle, &report);
  TrainVenueNetwork(flags, bundle, &report);
  // The manifest records what the venue training did too.
  nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(bundle / "manifest.json"));
  manifest["build"] = report.ToJson();
  WriteTextFile(bundle / "manifest.json", manifest.dump(2) + "\n");
  staging.Commit();
  if (!flags.json.empty()) WriteTextFile(flags.json, report.ToJson().dump(2) + "\n");
  std::cout << "dnd map: " << report.Summary() << "wrote " << flags.out << "\n";
}

}  // namespace

void AddMapCommand(CLI::App& app) {
  auto flags = std::make_shared<MapFlags>();
  CLI::App* sub = app.add_subcommand(
      "map",
      "Build a metric venue map bundle from a mapping recording.\n"
      "Sources of metric 3D: 'depth' lifts each image's RootSIFT keypoints with the registered\n"
      "depth sensor and the known poses, and merges them into tracks across views; 'sfm' imports\n"
      "the same keypoints into COLMAP (CPU), matches selected pairs, and triangulates with the\n"
      "known poses (point_triangulator), or with --poses unknown reconstructs with COLMAP's mapper\n"
      "and aligns it (similarity, RANSAC) to the known camera positions, then bundle-adjusts it with\n"
      "those positions as priors (cameras still off their known pose are left out). Either way the bundle has\n"
      "database images (poses, keypoints, descriptors, keypoint->point ids), the points, a\n"
      "retrieval index, and optionally a dense cloud (--dense: fused sensor depth; --mvs: CPU\n"
      "PatchMatch), and the floor and ceiling planes where the points show them (people are painted\n"
      "standing on the floor; no depth reaches past the ceiling). Written atomically: a failed run\n"
      "leaves no bundle.\n"
      "Example: dnd map --input DATASET/mapping --out MAP --source depth");
  sub->add_option("--input", flags->input, "mapping kapture folder (DATASET/mapping, contains sensors/)")
      ->required();
  sub->add_option("--out", flags->out, "map bundle folder to write (replaced if it exists)")->required();
  sub->add_option("--source", flags->source,
                  "sfm | depth | auto (default: depth when the recording has depth records, else sfm)")
      ->check(CLI::IsMember({"auto", "sfm", "depth"}));
  sub->add_option("--poses", flags->poses,
                  "known | unknown | auto (default: known when the recording has trajectories). 'unknown'\n"
                  "runs COLMAP's mapper and still needs the trajectories' positions as a metric reference")
      ->check(CLI::IsMember({"auto", "known", "unknown"}));
  sub->add_flag("--mvs", flags->mvs, "also run CPU multi-view stereo and store its fused cloud");
  sub->add_flag("--dense", flags->dense, "also fuse the sensor depth maps into a dense cloud (--source depth)");
  sub->add_flag("--keep-people", flags->keep_people,
                "--dense: keep the sensor depth inside the recording's person masks (DATA/masks/<image>.png).\n"
                "By default it is left out (grown by 2 px), so that people who walked through the mapping run\n"
                "leave no points in front of the background; frames without a mask are used whole");
  sub->add_flag("--keep-transients", flags->keep_transients,
                "skip the transient test. By default the recording votes on itself, no masks needed: with\n"
                "--source depth its depth maps vote out what moved (a view that looks through a point and sees\n"
                "a farther surface saw that space empty): those pixels are not lifted or fused, map points seen\n"
                "through are removed, and the pixels become the bundle's mover masks (MAP/masks/<image>.png);\n"
                "with --source sfm the points each image observed do (mapping/track_transients.h): points seen\n"
                "through, or floating in front of (lying behind) all their observers saw around them, are removed");
  sub->add_flag("--no-venue-segmenter", flags->no_venue_segmenter,
                "--source depth without person masks: skip fine-tuning the person segmenter on the recording's\n"
                "movers. By default the shipped segmenter learns the venue's people from the mover masks (labels)\n"
                "and the sensor depth (head widths), and MAP/person_segmenter.pt is what dnd query, depth and serve\n"
                "use with this map (about a minute on 2 cores)");
  sub->add_flag("--no-venue-network", flags->no_venue_network,
                "--source depth: skip fine-tuning the completion network on the recording. By default the shipped\n"
                "model learns the venue from the recording's own sensor depth (L1, people included) with priors\n"
                "reprojected from the new map, and MAP/completion_net.pt is what dnd query, depth and serve use\n"
                "with this map (about a minute on 2 cores)");
  sub->add_option("--venue-network-steps", flags->venue_network_steps,
                  "optimisation steps of that fine-tuning (batch 4 frames at the network's resolution)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_option("--venue-segmenter-steps", flags->venue_segmenter_steps,
                  "optimisation steps of that fine-tuning (batch 4, whole 320x240 frames)")
      ->check(CLI::Range(1, 100000))
      ->capture_default_str();
  sub->add_option("--venue-segmenter-threshold", flags->venue_segmenter_threshold,
                  "person probability above which the venue segmenter marks a pixel (written into the model)")
      ->check(CLI::Range(0.01, 0.99))
      ->capture_default_str();
  sub->add_option("--threads", flags->threads, "worker threads (0 = all cores)")->check(CLI::NonNegativeNumber);
  sub->add_option("--max-features", flags->max_features, "RootSIFT keypoints per image (the localiser's default)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--first-octave", flags->first_octave,
                  "SIFT first octave of the database images: -1 = doubled first (the default: ~2.3x the "
                  "keypoints at 640x480, map points for the dense prior), 0 = the image's resolution "
                  "(images under 640 px on their longer side are doubled anyway); recorded in the bundle. "
                  "Queries use octave 0 against either (dnd localize --query-first-octave)")
      ->check(CLI::IsMember({-1, 0}));
  sub->add_option("--target-features", flags->target_features,
                  "adaptive detection: an image with fewer keypoints at 640x480 (scaled by pixel count) is detected\n"
                  "again with a lowered contrast threshold until it has them (soft or low-contrast recordings:\n"
                  "e.g. 500); 0 = off. Recorded in the bundle: the map's queries use the same")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  sub->add_option("--sequential-overlap", flags->sequential_overlap, "pairs with the next N images in capture order")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--pose-neighbors", flags->pose_neighbors, "pairs with the N nearest images by pose")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--retrieval-pairs", flags->retrieval_pairs,
                  "pairs with the N most similar images by visual words (loop closures)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--exhaustive-up-to", flags->exhaustive_up_to,
                  "--poses unknown: match all pairs when the recording has at most N images (0 = never;\n"
                  "default 60); otherwise the sequential, pose and retrieval pairs")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--abs-pose-min-inliers", flags->abs_pose_min_inliers,
                  "--poses unknown: COLMAP Mapper.abs_pose_min_num_inliers (2D-3D inliers to register an image)")
      ->check(CLI::Range(3, 1000));
  sub->add_option("--abs-pose-min-inlier-ratio", flags->abs_pose_min_inlier_ratio,
                  "--poses unknown: COLMAP Mapper.abs_pose_min_inlier_ratio")
      ->check(CLI::Range(0.01, 1.0));
  sub->add_option("--init-min-tri-angle", flags->init_min_tri_angle,
                  "--poses unknown: COLMAP Mapper.init_min_tri_angle (degrees, initial pair)")
      ->check(CLI::PositiveNumber);
  sub->add_flag("--no-prior-ba", flags->no_prior_ba,
                "--poses unknown: keep COLMAP's model as the similarity leaves it, without the bundle\n"
                "adjustment that uses the known camera positions as priors (mapping/prior_bundle_adjustment.h)");
  sub->add_option("--prior-sigma", flags->prior_sigma,
                  "--poses unknown: standard deviation of a known camera position in that adjustment (m)")
      ->check(CLI::PositiveNumber);
  sub->add_option("--prior-stride", flags->prior_stride,
                  "--poses unknown: priors only on every K-th image in capture order (1 = all); the others are\n"
                  "held out, so `dnd eval cameras` measures what the priors do not give")
      ->check(CLI::PositiveNumber);
  sub->add_option("--colmap", flags->colmap, "COLMAP executable (default: colmap on PATH)");
  sub->add_option("--workspace", flags->workspace,
                  "keep COLMAP's workspace (database, models, logs) in this folder instead of a temporary one");
  sub->add_option("--json", flags->json, "also write the build report as JSON to this file");
  sub->callback([flags] { RunMap(*flags); });
}

}  // namespace dnd
