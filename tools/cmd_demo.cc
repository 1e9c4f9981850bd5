#include "tools/commands.h"

namespace dnd {

void AddDemoCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "demo", "The main job: synthetic venue end to end with an HTML report");
}

}  // namespace dnd
