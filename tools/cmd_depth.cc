#include "tools/commands.h"

namespace dnd {

void AddDepthCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "depth", "Metric dense depth for posed query images (network or baselines)");
}

}  // namespace dnd
