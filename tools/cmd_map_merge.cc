// dnd map-merge: one bundle from the parts of a partitioned build (mapping/merge_bundles.h),
// with one retrieval index over all images: the merge job of `dnd map --partitions`.
#include <iostream>

#include <fmt/format.h>

#include "core/error.h"
#include "tools/commands.h"
#include "tools/number_checks.h"
#include "tools/partition_plan.h"

namespace dnd {
namespace {

struct MapMergeFlags {
  std::string plan, out, input, json;
  std::vector<std::string> parts;
  bool no_venue_segmenter = false, no_venue_network = false;
  double dense_cell = MapMergeOptions{}.dense_cell_m;
  int threads = 0;
};

void RunMapMerge(const MapMergeFlags& flags) {
  ApplyThreads(flags.threads);
  MergeJobOptions job;
  job.merge.dense_cell_m = flags.dense_cell;
  job.json = flags.json;
  std::vector<fs::path> dirs;
  fs::path out = flags.out;
  if (!flags.plan.empty()) {
    if (!flags.parts.empty()) throw InputError("dnd map-merge: give --plan or --in, not both");
    const PartitionPlan plan = ReadPartitionPlan(flags.plan);
    for (const PartitionPlan::Part& p : plan.parts) dirs.push_back(plan.PartDir(p.index));
    if (out.empty()) out = plan.out;
    job.venue = plan.venue;
    job.venue.out = out.string();
  } else {
    if (flags.parts.size() < 1 || flags.out.empty())
      throw InputError("dnd map-merge: give --plan PLAN, or --in BUNDLE (repeated) and --out MAP");
    for (const std::string& p : flags.parts) dirs.push_back(p);
    // Without the recording there is nothing to train the venue's models on.
    job.venue_training = !flags.input.empty();
    job.venue.input = flags.input;
    job.venue.out = out.string();
  }
  if (flags.no_venue_segmenter) job.venue.no_venue_segmenter = true;
  if (flags.no_venue_network) job.venue.no_venue_network = true;
  job.venue.threads = flags.threads;
  for (const fs::path& dir : dirs)
    if (fs::absolute(dir).lexically_normal() == fs::absolute(out).lexically_normal())
      throw InputError(out.string(), 0, "--out must differ from the bundles it merges");
  const MapMergeReport report = MergeIntoBundle(dirs, out, job);
  std::cout << "dnd map-merge: " << report.Summary() << "; wrote " << out.string() << "\n";
}

}  // namespace

void AddMapMergeCommand(CLI::App& app) {
  auto flags = std::make_shared<MapMergeFlags>();
  CLI::App* sub = app.add_subcommand(
      "map-merge",
      "Merge the map bundles of a partitioned build (dnd map --partitions) into one bundle: each mapping\n"
      "image once (from the part that owns it), the parts' copies of a point joined through the images they\n"
      "share, the dense cloud's overlapping cells taken from one part, the floor and ceiling refitted, one\n"
      "retrieval index over all images and one manifest (\"partitions\": the parts; \"merge\": what was\n"
      "removed). With --plan, the venue's models are trained on the merged map as dnd map does.\n"
      "Example: dnd map-merge --plan MAP.parts/plan.json    or    dnd map-merge --in A --in B --out MAP");
  sub->add_option("--plan", flags->plan, "the partition plan (MAP.parts/plan.json): merges its parts into its MAP");
  sub->add_option("--in", flags->parts, "a bundle to merge (repeat, in partition order)");
  sub->add_option("--out", flags->out, "the merged bundle (default with --plan: the plan's MAP)");
  sub->add_option("--input", flags->input,
                  "with --in: the mapping kapture, to train the venue's models on the merged map (else none)");
  sub->add_flag("--no-venue-segmenter", flags->no_venue_segmenter, "do not fine-tune the person segmenter");
  sub->add_flag("--no-venue-network", flags->no_venue_network, "do not fine-tune the completion network");
  sub->add_option("--dense-cell", flags->dense_cell,
                  "metres: each cell of the dense cloud is taken from the one part with the most points in it")
      ->check(CLI::Range(0.001, 100.0))
      ->capture_default_str();
  sub->add_option("--json", flags->json, "also write the merge report as JSON to this file");
  sub->add_option("--threads", flags->threads, "worker threads (0 = all cores)")->check(NonNegativeNumber());
  sub->callback([flags] { RunMapMerge(*flags); });
}

}  // namespace dnd
