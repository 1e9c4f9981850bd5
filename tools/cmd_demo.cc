// dnd demo: the main job end to end, with an HTML report (tools/demo.h).
#include <iostream>

#include "core/error.h"
#include "tools/commands.h"
#include "tools/demo.h"

namespace dnd {

void AddDemoCommand(CLI::App& app) {
  auto options = std::make_shared<DemoOptions>();
  CLI::App* cmd = app.add_subcommand(
      "demo",
      "The main job end to end: render the built-in synthetic crowded venue (fixed seed),\n"
      "build its map, localise the query frames, complete their depth with the shipped\n"
      "network and with the classical baselines, evaluate (F+B whole image, F people only;\n"
      "pose errors) and write a self-contained HTML report (DIR/report.html).\n"
      "With --input it runs on any dataset folder (mapping/, query/, query_gt/), e.g. one\n"
      "made by 'dnd import tum'. Exits non-zero when a part did not run (the report says which).");
  cmd->add_option("--out", options->out, "Output folder")->capture_default_str();
  cmd->add_option("--input", options->input, "Dataset folder instead of the synthetic venue");
  cmd->add_option("--map", options->map, "Existing map bundle instead of building one");
  cmd->add_option("--seed", options->seed, "Synthetic venue seed")->capture_default_str();
  cmd->add_option("--preset", options->preset, "Synthetic venue preset (tiny | small | venue)")->capture_default_str();
  cmd->add_option("--model", options->model, "Network model (default: the shipped models/dnd_small.pt)");
  cmd->add_option("--frames", options->report_frames, "Query frames shown in the report")->capture_default_str();
  cmd->add_option("--max-depth", options->max_depth, "Evaluation depth cap, metres")->capture_default_str();
  cmd->add_option("--threads", options->threads, "Threads (0 = all cores)")->capture_default_str();
  cmd->callback([options] {
    ApplyThreads(options->threads);
    const DemoResult result = RunDemo(*options);
    std::cout << "report: " << fs::absolute(result.report).string() << std::endl;
    if (!result.problems.empty()) {
      std::cerr << "dnd demo: " << result.problems.size() << " part(s) did not run or failed:\n";
      for (const auto& p : result.problems) std::cerr << "  - " << p << "\n";
      throw std::runtime_error("demo incomplete (the report lists what did not run)");
    }
  });
}

}  // namespace dnd
