#pragma once
// `dnd demo`: the main job end to end on the built-in synthetic venue (or any
// dataset folder): synth -> map -> localise + complete per query frame (the shipped
// network and the classical baselines, measured in the same run) -> evaluate
// (F+B and F, pose errors) -> a self-contained HTML report. Every stage runs in
// process: synth and map as `dnd synth` and `dnd map` would (tools/map_cli.h), the
// per-frame stages through QueryPipeline / DepthPipeline over one prepared map. A stage that fails
// or is missing is listed in the result and the report; nothing is pretended.
#include <string>
#include <vector>

#include "core/fs.h"

namespace dnd {

struct DemoOptions {
  fs::path out = "dnd_demo";  // output folder: dataset/, map/, pred_network/, report.html, ...
  fs::path input;             // dataset folder (mapping/, query/, query_gt/); empty: synthesize
  fs::path map;               // existing map bundle; empty: build from <input>/mapping
  std::string preset = "tiny";  // synthetic venue preset
  uint64_t seed = 7;          // synthetic venue seed (the shipped model trains on seeds >= 100)
  int threads = 0;            // 0 = all cores
  std::string model;          // network model; empty: the shipped default
  std::vector<std::string> baselines = {"prior", "nearest", "ipbasic", "bilateral", "ground-contact"};
  int report_frames = 6;      // query frames shown as picture strips
  double max_depth = 10.0;    // evaluation cap, metres
};

struct DemoResult {
  fs::path report;                    // report.html (always written)
  std::vector<std::string> problems;  // stages that failed or did not run; empty = complete
};

// Throws InputError for a bad --input (missing folders); stage failures are problems.
DemoResult RunDemo(const DemoOptions& options);

}  // namespace dnd
