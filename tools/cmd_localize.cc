#include "tools/commands.h"

namespace dnd {

void AddLocalizeCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "localize", "Localise query images against a map (retrieval, PnP LO-RANSAC, refinement)");
}

}  // namespace dnd
