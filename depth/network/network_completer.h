#pragma once
// Factory for the learned completion backend (libtorch lives behind it).
#include <memory>

#include "depth/completion.h"

namespace dnd {

// Loads options.model_path (or the shipped default model when empty) and checks
// its architecture JSON; throws InputError naming the file on mismatch.
std::unique_ptr<DepthCompleter> CreateNetworkCompleter(const CompletionOptions& options);

}  // namespace dnd
