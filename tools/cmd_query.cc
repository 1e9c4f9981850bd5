#include "tools/commands.h"

namespace dnd {

void AddQueryCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "query", "Localise and complete depth per frame");
}

}  // namespace dnd
