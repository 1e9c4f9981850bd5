#include "tools/commands.h"

namespace dnd {

void AddEvalCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "eval", "Evaluate depth or poses against ground truth");
}

}  // namespace dnd
