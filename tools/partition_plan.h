#pragma once
// A partitioned `dnd map` (issue 22): the plan that its jobs share, and the merge
// job. `dnd map --partitions K --out MAP` writes MAP.parts/plan.json (the recording,
// the split of mapping/partition_recording.h, the map flags), builds each partition
// as a bundle of its own in MAP.parts/<i>/ (in process, one after another, or as a
// Slurm job array: tools/slurm_scheduler.h), then merges them into MAP
// (mapping/merge_bundles.h, one retrieval index over all images, the venue's models
// trained on the merged bundle). Each part is a complete bundle, with its own
// retrieval index: a replica may serve one part alone.
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "mapping/merge_bundles.h"
#include "mapping/partition_recording.h"
#include "tools/venue_training.h"

namespace dnd {

struct PartitionPlan {
  fs::path input;      // the mapping kapture (absolute)
  fs::path out;        // the merged bundle (absolute)
  fs::path parts_dir;  // "<out>.parts": plan.json, <i>/ per part, slurm/ scripts and logs
  PartitionOptions options;
  nlohmann::json map_flags;    // the `dnd map` flags every part is built with (tools/cmd_map.cc)
  VenueTrainingOptions venue;  // what the merge job trains on the merged bundle
  struct Part {
    int index = 0;
    std::vector<std::string> images;       // kapture image paths, capture order (core + overlap)
    std::vector<std::string> core_images;  // the images this part owns, capture order
    std::vector<int64_t> capture_index;    // per core image: its position in the recording's capture order
  };
  std::vector<Part> parts;

  fs::path File() const { return parts_dir / "plan.json"; }
  fs::path PartDir(int index) const { return parts_dir / std::to_string(index); }
};

// The plan for `input` (a mapping kapture with known poses): its camera records in
// capture order (timestamp, sensor), each posed one placed at its camera centre,
// split by PartitionRecording. Throws InputError for a recording without
// trajectories, and as PartitionRecording does.
PartitionPlan MakePartitionPlan(const fs::path& input, const fs::path& out, const PartitionOptions& options,
                                const nlohmann::json& map_flags, const VenueTrainingOptions& venue);
void WritePartitionPlan(const PartitionPlan& plan);  // to plan.File(), atomically
// Throws InputError naming the file when it is missing or not a plan.
PartitionPlan ReadPartitionPlan(const fs::path& file);

// What a part's manifest records ("partition"), which the merge reads.
nlohmann::json PartitionRecord(const PartitionPlan& plan, int index);

struct MergeJobOptions {
  MapMergeOptions merge;
  bool venue_training = true;  // train the venue's models on the merged bundle (needs `venue.input`)
  VenueTrainingOptions venue;
  std::string json;  // also write the merge report here
};

// Merges the bundles in `part_dirs` into `out` (atomically): MergeMapBundles, a
// retrieval index over all images, the manifest's "build" record, the venue's
// models. Returns the merge report. Throws InputError as MergeMapBundles does.
MapMergeReport MergeIntoBundle(const std::vector<fs::path>& part_dirs, const fs::path& out,
                               const MergeJobOptions& options);

}  // namespace dnd
