// dnd map: a metric venue map bundle from a mapping recording (mapping/build_map.h),
// plus the retrieval index the localiser needs (localize/retrieval.h).
#include <iostream>

#include <fmt/format.h>

#include "core/error.h"
#include "core/fs.h"
#include "core/timer.h"
#include "localize/retrieval.h"
#include "mapping/build_map.h"
#include "tools/commands.h"

namespace dnd {
namespace {

struct MapFlags {
  std::string input, out, source = "auto", poses = "auto", workspace, json;
  bool mvs = false, dense = false;
  int threads = 0;
  int max_features = FeatureOptions{}.max_features;
  int first_octave = MapBuildOptions{}.features.first_octave;
  int sequential_overlap = PairSelectionOptions{}.sequential_overlap;
  int pose_neighbors = PairSelectionOptions{}.pose_neighbors;
  int retrieval_pairs = PairSelectionOptions{}.retrieval_neighbors;
  std::string colmap = "colmap";
};

void RunMap(const MapFlags& flags) {
  ApplyThreads(flags.threads);
  MapBuildOptions options;
  options.source = MapSourceFromString(flags.source);
  options.poses = MapPosesFromString(flags.poses);
  options.mvs = flags.mvs;
  options.dense = flags.dense;
  options.threads = flags.threads;
  options.features.max_features = flags.max_features;
  options.features.first_octave = flags.first_octave;
  options.pairs.sequential_overlap = flags.sequential_overlap;
  options.pairs.pose_neighbors = flags.pose_neighbors;
  options.pairs.retrieval_neighbors = flags.retrieval_pairs;
  options.colmap.binary = flags.colmap;
  options.workspace = flags.workspace;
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
  timer.Restart();
  map.Save(flags.out);  // staged and renamed: a failure leaves no bundle
  report.stage_seconds.push_back({"save", timer.ElapsedMs() / 1000.0});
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
      "and aligns it (similarity, RANSAC) to the known camera positions. Either way the bundle has\n"
      "database images (poses, keypoints, descriptors, keypoint->point ids), the points, a\n"
      "retrieval index, and optionally a dense cloud (--dense: fused sensor depth; --mvs: CPU\n"
      "PatchMatch). Written atomically: a failed run leaves no bundle.\n"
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
  sub->add_option("--threads", flags->threads, "worker threads (0 = all cores)")->check(CLI::NonNegativeNumber);
  sub->add_option("--max-features", flags->max_features, "RootSIFT keypoints per image (the localiser's default)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--first-octave", flags->first_octave,
                  "SIFT first octave of the database images: -1 = doubled first (the default: ~2.3x the "
                  "keypoints at 640x480, map points for the dense prior), 0 = the image's resolution "
                  "(images under 640 px on their longer side are doubled anyway); recorded in the bundle. "
                  "Queries use octave 0 against either (dnd localize --query-first-octave)")
      ->check(CLI::IsMember({-1, 0}));
  sub->add_option("--sequential-overlap", flags->sequential_overlap, "pairs with the next N images in capture order")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--pose-neighbors", flags->pose_neighbors, "pairs with the N nearest images by pose")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--retrieval-pairs", flags->retrieval_pairs,
                  "pairs with the N most similar images by visual words (loop closures)")
      ->check(CLI::NonNegativeNumber);
  sub->add_option("--colmap", flags->colmap, "COLMAP executable (default: colmap on PATH)");
  sub->add_option("--workspace", flags->workspace,
                  "keep COLMAP's workspace (database, models, logs) in this folder instead of a temporary one");
  sub->add_option("--json", flags->json, "also write the build report as JSON to this file");
  sub->callback([flags] { RunMap(*flags); });
}

}  // namespace dnd
