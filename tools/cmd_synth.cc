#include "tools/commands.h"

namespace dnd {

void AddSynthCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "synth", "Render the built-in synthetic crowded venue (mapping/query/query_gt/train)");
}

}  // namespace dnd
