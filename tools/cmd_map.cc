#include "tools/commands.h"

namespace dnd {

void AddMapCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "map", "Build a metric venue map bundle (SfM or depth sensors, optional CPU MVS)");
}

}  // namespace dnd
