// dnd map: a metric venue map bundle from a mapping recording with the retrieval
// index the localiser needs (query/map_bundle_build.h); with
// --partitions, built in overlapping parts and merged (tools/partition_plan.h), in
// process or on Slurm (tools/slurm_scheduler.h).
#include <algorithm>
#include <iostream>

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "core/timer.h"
#include "mapping/build_map.h"
#include "tools/commands.h"
#include "tools/map_cli.h"
#include "tools/number_checks.h"
#include "tools/partition_plan.h"
#include "tools/slurm_scheduler.h"
#include "tools/venue_training.h"

namespace dnd {
namespace {

// A partitioned build (tools/partition_plan.h); not part of the plan's map flags.
struct PartitionFlags {
  int partitions = 0, images_per_partition = 0;
  double overlap_m = PartitionOptions{}.overlap_m;
  std::string scheduler = "inprocess";
  bool no_wait = false;
  SlurmOptions slurm;
  std::string plan;  // a job of the partitioned build: the plan ...
  int index = -1;    // ... and the part it builds
};

void CheckPaths(const MapFlags& flags) {
  if (flags.input.empty() || flags.out.empty()) throw InputError("dnd map: --input and --out are required");
  if (fs::absolute(flags.out).lexically_normal() == fs::absolute(flags.input).lexically_normal())
    throw InputError(flags.out, 0, "--out must differ from --input");
}

// One job of a partitioned build: part `index` of the plan, into its folder. The
// venue's models are left to the merge job, which trains them on the whole map.
void RunPartitionJob(const PartitionPlan& plan, int index, int threads) {
  if (index < 0 || index >= static_cast<int>(plan.parts.size()))
    throw InputError(
        plan.File().string(), 0,
        fmt::format("--partition-index {} is not a part of this plan (0..{})", index, plan.parts.size() - 1));
  MapFlags flags = plan.map_flags.get<MapFlags>();
  flags.threads = threads;
  ApplyThreads(flags.threads);
  MapBuildOptions options = MapBuildOptionsFrom(flags);
  options.only_images = plan.parts[index].images;
  if (!flags.workspace.empty()) options.workspace = fs::path(flags.workspace) / ("part_" + std::to_string(index));
  const MapBuildReport report =
      BuildAndSaveMap(flags, options, plan.PartDir(index), nullptr, PartitionRecord(plan, index));
  std::cout << fmt::format("dnd map: part {} of {}: ", index, plan.parts.size()) << report.Summary() << "wrote "
            << plan.PartDir(index).string() << "\n";
}

void RunPartitionedMap(const MapFlags& flags, const PartitionFlags& part_flags) {
  const MapBuildOptions options = MapBuildOptionsFrom(flags);
  // The split needs the camera positions. With --poses unknown they are the recorded
  // positions the build aligns its SfM to anyway, so every part lands in the one world
  // frame; a recording without any would be clustered on its retrieval graph, which
  // is not built (MakePartitionPlan refuses it).
  PartitionOptions split;
  split.partitions = part_flags.partitions;
  split.images_per_partition = part_flags.images_per_partition;
  split.overlap_m = part_flags.overlap_m;
  split.min_images = std::max(2, MapBuildOptions{}.min_registered_images);
  Timer timer;
  const PartitionPlan plan =
      MakePartitionPlan(flags.input, flags.out, split, nlohmann::json(flags), VenueTrainingOptionsFrom(flags));
  fs::create_directories(plan.parts_dir);
  WritePartitionPlan(plan);
  std::cout << fmt::format("dnd map: {} partitions (overlap {:.2f} m):", plan.parts.size(), split.overlap_m);
  for (const PartitionPlan::Part& p : plan.parts)
    std::cout << fmt::format(" {}: {} images ({} own)", p.index, p.images.size(), p.core_images.size());
  std::cout << "; plan " << plan.File().string() << "\n";
  if (part_flags.scheduler == "slurm") {
    SlurmOptions slurm = part_flags.slurm;
    const SlurmSubmission sub = SubmitPartitionedMap(plan, fs::read_symlink("/proc/self/exe"), slurm);
    std::cout << fmt::format(
        "dnd map: submitted to Slurm: parts job array {} ({} tasks), merge job {} (afterok); "
        "logs in {}\n",
        sub.array_job_id, plan.parts.size(), sub.merge_job_id, sub.log_dir.string());
    if (part_flags.no_wait) {
      std::cout << sub.array_job_id << " " << sub.merge_job_id << "\n";
      return;
    }
    WaitForSlurmJobs(sub, slurm);
  } else {
    for (const PartitionPlan::Part& p : plan.parts) RunPartitionJob(plan, p.index, flags.threads);
    MergeJobOptions merge;
    merge.venue = plan.venue;
    merge.json = flags.json;
    std::vector<fs::path> dirs;
    for (const PartitionPlan::Part& p : plan.parts) dirs.push_back(plan.PartDir(p.index));
    const MapMergeReport report = MergeIntoBundle(dirs, plan.out, merge);
    std::cout << "dnd map: " << report.Summary() << "\n";
  }
  std::cout << fmt::format("dnd map: partitioned build in {:.1f} s; wrote {} (parts in {})\n",
                           timer.ElapsedMs() / 1000.0, flags.out, plan.parts_dir.string());
}

void RunMap(const MapFlags& flags, const PartitionFlags& part_flags) {
  if (!part_flags.plan.empty()) {
    if (part_flags.index < 0) throw InputError("dnd map: --partition-plan needs --partition-index");
    RunPartitionJob(ReadPartitionPlan(part_flags.plan), part_flags.index, flags.threads);
    return;
  }
  if (part_flags.index >= 0) throw InputError("dnd map: --partition-index needs --partition-plan");
  ApplyThreads(flags.threads);
  CheckPaths(flags);
  if (part_flags.partitions > 0 || part_flags.images_per_partition > 0) {
    RunPartitionedMap(flags, part_flags);
    return;
  }
  if (part_flags.scheduler != "inprocess" || part_flags.no_wait)
    throw InputError("dnd map: --scheduler and --no-wait are for partitioned builds (--partitions K)");
  const MapBuildOptions options = MapBuildOptionsFrom(flags);
  const VenueTrainingOptions venue = VenueTrainingOptionsFrom(flags);
  const MapBuildReport report = BuildAndSaveMap(flags, options, flags.out, &venue, nlohmann::json());
  if (!flags.json.empty()) WriteTextFile(flags.json, report.ToJson().dump(2) + "\n");
  std::cout << "dnd map: " << report.Summary() << "wrote " << flags.out << "\n";
}

void AddPartitionOptions(CLI::App* sub, PartitionFlags* f) {
  const char* group = "Partitioned build";
  sub->add_option("--partitions", f->partitions,
                  "build the map in K overlapping spatial parts (known poses: recursive cuts of the camera\n"
                  "centres into K cells of equal image counts), each an independent job into MAP.parts/<i>/ (a\n"
                  "complete bundle), then merge them into MAP (dnd map-merge: each image once, points in the\n"
                  "overlaps fused, one retrieval index, one manifest). Any --source, --dense and --mvs; with --poses\n"
                  "unknown the parts are cut by the recorded positions their SfM is aligned to")
      ->check(CLI::Range(1, 100000))
      ->group(group);
  sub->add_option("--partition-images", f->images_per_partition,
                  "instead of --partitions: a target number of images per part (K = ceil(images / N))")
      ->check(CLI::Range(1, 10000000))
      ->group(group);
  sub->add_option("--partition-overlap", f->overlap_m,
                  "metres: cameras this close to a part's cell are built in that part too (the overlap the merge\n"
                  "joins tracks and surfaces through)")
      ->check(CLI::Range(0.0, 1e6))
      ->capture_default_str()
      ->group(group);
  sub->add_option("--scheduler", f->scheduler,
                  "inprocess: the parts one after another, then the merge, in this process; slurm: the parts as\n"
                  "a Slurm job array and the merge as a job depending on it (afterok); dnd map waits for them")
      ->check(CLI::IsMember({"inprocess", "slurm"}))
      ->capture_default_str()
      ->group(group);
  sub->add_flag("--no-wait", f->no_wait,
                "--scheduler slurm: return after submitting, printing the job ids (array, merge) on the last line")
      ->group(group);
  sub->add_option("--slurm-partition", f->slurm.partition, "sbatch --partition (default: the cluster's)")->group(group);
  sub->add_option("--slurm-cpus", f->slurm.cpus_per_task, "sbatch --cpus-per-task, and each job's --threads")
      ->check(CLI::Range(1, 1024))
      ->capture_default_str()
      ->group(group);
  sub->add_option("--slurm-mem", f->slurm.memory, "sbatch --mem per job (e.g. 16G; default: the cluster's)")
      ->group(group);
  sub->add_option("--slurm-time", f->slurm.time_limit, "sbatch --time per job (e.g. 4:00:00)")->group(group);
  sub->add_option("--slurm-timeout", f->slurm.timeout_seconds,
                  "seconds to wait for the jobs before giving up (they keep running); 0 = no limit")
      ->check(CLI::Range(0.0, 1e9))
      ->group(group);
  sub->add_option("--partition-plan", f->plan,
                  "one job of a partitioned build (what the Slurm array runs): the plan, MAP.parts/plan.json;\n"
                  "builds its part --partition-index into MAP.parts/<i>/ with the plan's flags")
      ->group(group);
  sub->add_option("--partition-index", f->index, "with --partition-plan: the part to build")
      ->check(NonNegativeNumber())
      ->group(group);
}

// The database images' RootSIFT, recorded in the bundle for the map's queries.
void AddFeatureOptions(CLI::App* sub, MapFlags* f) {
  sub->add_option("--max-features", f->max_features, "RootSIFT keypoints per image (the localiser's default)")
      ->check(NonNegativeNumber());
  sub->add_option("--first-octave", f->first_octave,
                  "SIFT first octave of the database images: -1 = doubled first (the default: ~2.3x the "
                  "keypoints at 640x480, map points for the dense prior), 0 = the image's resolution "
                  "(images under 640 px on their longer side are doubled anyway); recorded in the bundle. "
                  "Queries use octave 0 against either (dnd localize --query-first-octave)")
      ->check(CLI::IsMember({-1, 0}));
  sub->add_option("--target-features", f->target_features,
                  "adaptive detection for every image: one with fewer keypoints at 640x480 (scaled by pixel count)\n"
                  "is detected again with a lowered contrast threshold until it has them (e.g. 500); 0 = off.\n"
                  "Recorded in the bundle: the map's queries use the same")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
  sub->add_option("--soft-target-features", f->soft_target_features,
                  "the same for low-contrast images only (grey levels spread < 0.4 of the range: soft or\n"
                  "blurred recordings), whose thresholds are also relative to their contrast; 0 = off.\n"
                  "Recorded in the bundle")
      ->check(CLI::Range(0, 100000))
      ->capture_default_str();
}

// --source sfm at known poses: what COLMAP's point_triangulator keeps.
void AddTriangulationOptions(CLI::App* sub, MapFlags* f) {
  const std::string group = "SfM triangulation (--source sfm, known poses)";
  sub->add_option("--sfm-two-view-tracks", f->sfm_two_view_tracks,
                  "keypoints matched in one other image only: keep (triangulated, then held to\n"
                  "--sfm-min-two-view-angle) or ignore (COLMAP's default, Mapper.tri_ignore_two_view_tracks)")
      ->check(CLI::IsMember({"keep", "ignore"}))
      ->capture_default_str()
      ->group(group);
  sub->add_option("--sfm-min-angle", f->sfm_min_angle,
                  "COLMAP Mapper.tri_min_angle and Mapper.filter_min_tri_angle (degrees, every track)")
      ->check(CLI::Range(0.0, 89.0))
      ->capture_default_str()
      ->group(group);
  sub->add_option("--sfm-min-two-view-angle", f->sfm_min_two_view_angle,
                  "points seen by two images only whose rays meet at a smaller angle are dropped (degrees)")
      ->check(CLI::Range(0.0, 89.0))
      ->capture_default_str()
      ->group(group);
  sub->add_option("--sfm-complete-max-error", f->sfm_complete_max_error,
                  "COLMAP Mapper.tri_complete_max_reproj_error (px)")
      ->check(PositiveNumber())
      ->capture_default_str()
      ->group(group);
  sub->add_option("--sfm-merge-max-error", f->sfm_merge_max_error, "COLMAP Mapper.tri_merge_max_reproj_error (px)")
      ->check(PositiveNumber())
      ->capture_default_str()
      ->group(group);
  sub->add_option("--sfm-guided-matching", f->sfm_guided_matching,
                  "1 | 0: COLMAP SiftMatching.guided_matching, match again along the verified two-view geometry")
      ->capture_default_str()
      ->group(group);
  sub->add_option("--sfm-matching-max-error", f->sfm_matching_max_error,
                  "COLMAP SiftMatching.max_error (px): the epipolar bound of the two-view geometry and of the\n"
                  "guided matches")
      ->check(PositiveNumber())
      ->capture_default_str()
      ->group(group);
}

}  // namespace

void AddMapCommand(CLI::App& app) {
  auto flags = std::make_shared<MapFlags>();
  auto part_flags = std::make_shared<PartitionFlags>();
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
  sub->add_option("--input", flags->input, "mapping kapture folder (DATASET/mapping, contains sensors/); required");
  sub->add_option("--out", flags->out, "map bundle folder to write (replaced if it exists); required");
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
                "--source depth, or --source sfm --mvs: skip fine-tuning the completion network on the recording.\n"
                "By default the shipped model learns the venue from the recording's own sensor depth (L1, people\n"
                "included; with --source sfm --mvs, the MVS depth maps where they are consistent) with priors\n"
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
  sub->add_option("--keep-shipped-segmenter-iou", flags->keep_shipped_segmenter_iou,
                  "no venue segmenter is trained when the shipped one's people already agree with the mover masks "
                  "at this IoU (on up to 100 mapping frames; the manifest's build.venue_segmenter); > 1: always train")
      ->check(NonNegativeNumber())
      ->capture_default_str();
  sub->add_option("--threads", flags->threads, "worker threads (0 = all cores)")->check(NonNegativeNumber());
  AddFeatureOptions(sub, flags.get());
  AddTriangulationOptions(sub, flags.get());
  sub->add_option("--sequential-overlap", flags->sequential_overlap, "pairs with the next N images in capture order")
      ->check(NonNegativeNumber());
  sub->add_option("--pose-neighbors", flags->pose_neighbors, "pairs with the N nearest images by pose")
      ->check(NonNegativeNumber());
  sub->add_option("--retrieval-pairs", flags->retrieval_pairs,
                  "pairs with the N most similar images by visual words (loop closures)")
      ->check(NonNegativeNumber());
  sub->add_option("--exhaustive-up-to", flags->exhaustive_up_to,
                  "--poses unknown: match all pairs when the recording has at most N images (0 = never;\n"
                  "default 60); otherwise the sequential, pose and retrieval pairs")
      ->check(NonNegativeNumber());
  sub->add_option("--abs-pose-min-inliers", flags->abs_pose_min_inliers,
                  "--poses unknown: COLMAP Mapper.abs_pose_min_num_inliers (2D-3D inliers to register an image)")
      ->check(CLI::Range(3, 1000));
  sub->add_option("--abs-pose-min-inlier-ratio", flags->abs_pose_min_inlier_ratio,
                  "--poses unknown: COLMAP Mapper.abs_pose_min_inlier_ratio")
      ->check(CLI::Range(0.01, 1.0));
  sub->add_option("--init-min-tri-angle", flags->init_min_tri_angle,
                  "--poses unknown: COLMAP Mapper.init_min_tri_angle (degrees, initial pair)")
      ->check(PositiveNumber());
  sub->add_flag("--no-prior-ba", flags->no_prior_ba,
                "--poses unknown: keep COLMAP's model as the similarity leaves it, without the bundle\n"
                "adjustment that uses the known camera positions as priors (mapping/prior_bundle_adjustment.h)");
  sub->add_flag("--refine-known-poses,!--no-refine-known-poses", flags->refine_known_poses,
                "--source sfm at known poses: after the triangulation, adjust the poses with the points,\n"
                "each held to its recorded pose by a prior (--refine-position-sigma, --refine-orientation-sigma).\n"
                "For poses a few mm off at small baselines (a marker-to-camera transform estimated from data):\n"
                "the Bonn crowd's image-only map 0.307 -> 0.228 AbsRel; TUM fr1 loses two weak queries");
  sub->add_option("--refine-position-sigma", flags->refine_position_sigma,
                  "--refine-known-poses: standard deviation of a recorded camera position (m)")
      ->check(PositiveNumber());
  sub->add_option("--refine-orientation-sigma", flags->refine_orientation_sigma,
                  "--refine-known-poses: standard deviation of a recorded orientation (degrees)")
      ->check(PositiveNumber());
  sub->add_option("--prior-sigma", flags->prior_sigma,
                  "--poses unknown: standard deviation of a known camera position in that adjustment (m)")
      ->check(PositiveNumber());
  sub->add_option("--prior-stride", flags->prior_stride,
                  "--poses unknown: priors only on every K-th image in capture order (1 = all); the others are\n"
                  "held out, so `dnd eval cameras` measures what the priors do not give")
      ->check(PositiveNumber());
  sub->add_option("--colmap", flags->colmap, "COLMAP executable (default: colmap on PATH)");
  sub->add_option("--workspace", flags->workspace,
                  "keep COLMAP's workspace (database, models, logs) in this folder instead of a temporary one");
  sub->add_option("--json", flags->json, "also write the build report as JSON to this file");
  AddPartitionOptions(sub, part_flags.get());
  sub->callback([flags, part_flags] { RunMap(*flags, *part_flags); });
}

}  // namespace dnd
