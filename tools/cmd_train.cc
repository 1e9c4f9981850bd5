#include "tools/commands.h"

namespace dnd {

void AddTrainCommand(CLI::App& app) {
  AddNotImplementedCommand(app, "train", "Train the completion network self-supervised on venue recordings");
}

}  // namespace dnd
