#pragma once
// The venue's own models, trained on a finished map bundle in its staging folder
// (`dnd map`, and `dnd map-merge` on a merged partitioned map): the person segmenter
// fine-tuned on the transient test's mover masks, and the completion network
// fine-tuned on the recording's sensor depth or its MVS depth (DESIGN.md §6, "Transient removal").
#include <string>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "mapping/build_map.h"

namespace dnd {

struct VenueTrainingOptions {
  std::string input;  // the mapping kapture the bundle was built from
  std::string out;    // the bundle's final path, for the notes
  bool no_venue_segmenter = false;
  int venue_segmenter_steps = 300;         // batch 4, whole 320x240 frames
  double venue_segmenter_threshold = 0.3;  // person probability, written into the model
  // The shipped segmenter stays the venue's when its people agree with the mover
  // masks at this IoU or more (no venue segmenter is trained); > 1: always train.
  double keep_shipped_segmenter_iou = 0.5;
  int agreement_frames = 100;  // mapping frames scored for that, evenly spaced
  bool no_venue_network = false;
  int venue_network_steps = 200;  // batch 4 at the network's resolution
  int threads = 0;
};
// The options as a partition plan stores them for the merge job (tools/partition_plan.h).
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(VenueTrainingOptions, input, out, no_venue_segmenter,
                                                venue_segmenter_steps, venue_segmenter_threshold,
                                                keep_shipped_segmenter_iou, agreement_frames, no_venue_network,
                                                venue_network_steps, threads)

// Writes bundle/person_segmenter.pt when the transient test ran (report->transients.ran)
// and the recording has no masks of its own; appends its time and a note to `report`.
void TrainVenueSegmenter(const VenueTrainingOptions& options, const fs::path& bundle, MapBuildReport* report);
// Writes bundle/completion_net.pt for a --source depth map (report->source), or for a
// --source sfm map given `mvs_depth` (the build's MVS depth maps as a kapture,
// MapBuildOptions::mvs_depth_out); a recording it cannot train on leaves a warning
// and a note, not a failure.
void TrainVenueNetwork(const VenueTrainingOptions& options, const fs::path& bundle, MapBuildReport* report,
                       const fs::path& mvs_depth = {});

}  // namespace dnd
