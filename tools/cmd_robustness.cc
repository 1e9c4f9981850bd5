#include "tools/commands.h"

namespace dnd {

void AddRobustnessCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "robustness", "Orientation-noise and point-budget studies");
}

}  // namespace dnd
