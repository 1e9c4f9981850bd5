#include "tools/commands.h"

namespace dnd {

void AddServeCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "serve", "HTTP per-frame query service");
}

}  // namespace dnd
