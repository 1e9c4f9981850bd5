#pragma once
// The classical completion methods behind the DepthCompleter interface, so that
// `--method` selects them exactly like the network (depth/completion.h).
#include <memory>

#include "depth/completion.h"

namespace dnd {

// For kPrior, kNearest, kIpBasic, kBilateral and kGroundContact; each uses its
// default options with options.max_depth as the depth ceiling. Throws InputError
// for kNetwork (not a baseline) or invalid options.
std::unique_ptr<DepthCompleter> CreateBaselineCompleter(const CompletionOptions& options);

}  // namespace dnd
