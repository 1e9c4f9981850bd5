#include "tools/commands.h"

namespace dnd {

void AddImportCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "import", "Convert TUM RGB-D or COLMAP data into the kapture dataset layout");
}

}  // namespace dnd
