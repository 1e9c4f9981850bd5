// dnd robustness: the orientation-noise and point-budget studies (paper Table 3, Fig. 6a).
#include <iostream>
#include <sstream>

#include "core/error.h"
#include "query/robustness.h"
#include "tools/commands.h"
#include "tools/query_cli.h"

namespace dnd {
namespace {

struct RobustnessFlags {
  std::string map, input, gt, json;
  std::vector<double> noise = {2, 5, 10};
  std::vector<int> points;
  uint64_t seed = 0;
  int threads = 0;
  double eval_max_depth = 10.0;
  bool no_gt_masks = false;
  PipelineFlags pipeline = [] {
    PipelineFlags f;
    f.occluders = "gt";  // the study's default: GT masks stand in for the paper's detector
    return f;
  }();
};

void RunStudy(const RobustnessFlags& flags) {
  ApplyThreads(flags.threads);
  if (!fs::is_directory(flags.map)) throw InputError(flags.map, 0, "map bundle folder not found");
  RobustnessOptions options;
  options.noise_deg = flags.noise;
  options.points = flags.points;
  options.seed = flags.seed;
  options.eval.max_depth = flags.eval_max_depth;
  options.use_gt_masks = !flags.no_gt_masks;
  std::string why;
  if (!options.Check(&why)) throw InputError("robustness: " + why);
  auto pipeline = QueryPipeline::Load(flags.map, PipelineOptionsFromFlags(flags.pipeline));
  const RobustnessResult result = RunRobustness(*pipeline, flags.input, flags.gt, options);
  if (!flags.json.empty()) WriteTextFile(flags.json, result.ToJson().dump(2) + "\n");
  std::cout << result.ToMarkdown();
  if (!flags.json.empty()) std::cout << "\nJSON: " << flags.json << "\n";
}

}  // namespace

void AddRobustnessCommand(CLI::App& app) {
  auto flags = std::make_shared<RobustnessFlags>();
  CLI::App* cmd = app.add_subcommand(
      "robustness",
      "The paper's robustness studies at GT poses: rotate each GT pose by alpha degrees about\n"
      "a random axis (seeded, through the camera centre), project the map, complete, evaluate\n"
      "(one entry per level, 0 deg included); with --points, also subsample the prior to N map\n"
      "points. Prints Markdown tables (cells F+B / F) and writes the JSON.\n"
      "Example: dnd robustness --map MAP --input DATA/query --gt DATA/query_gt --noise-deg 2,5,10 --json rob.json");
  cmd->add_option("--map", flags->map, "Map bundle folder")->required();
  cmd->add_option("--input", flags->input, "Query kapture folder (images)")->required();
  cmd->add_option("--gt", flags->gt, "GT kapture folder (poses, depth, masks), e.g. DATA/query_gt")->required();
  cmd->add_option("--noise-deg", flags->noise, "Rotation noise levels, degrees (comma-separated)")
      ->delimiter(',')->capture_default_str();
  cmd->add_option("--points", flags->points, "Point budgets for the sparse-point study (comma-separated)")
      ->delimiter(',');
  cmd->add_option("--seed", flags->seed, "Seed of the random axes and subsets")->capture_default_str();
  cmd->add_option("--json", flags->json, "Output JSON");
  cmd->add_option("--eval-max-depth", flags->eval_max_depth, "Evaluation depth cap, metres")->capture_default_str();
  cmd->add_flag("--no-gt-masks", flags->no_gt_masks,
                "Do not pass the GT person masks to the occluder filter (with the default "
                "--masks gt, prior points inside them are removed, as the paper removed "
                "points inside its detector's masks)");
  cmd->add_option("--threads", flags->threads, "Threads (0 = all cores)")->capture_default_str();
  AddPipelineFlags(cmd, &flags->pipeline, false);
  cmd->callback([flags] { RunStudy(*flags); });
}

}  // namespace dnd
