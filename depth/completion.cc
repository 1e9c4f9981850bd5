#include "depth/completion.h"

#include "core/error.h"
#include "depth/baselines/baseline_completers.h"
#include "depth/network/network_completer.h"

namespace dnd {

std::string CompletionMethodToString(CompletionMethod method) {
  switch (method) {
    case CompletionMethod::kNetwork: return "network";
    case CompletionMethod::kPrior: return "prior";
    case CompletionMethod::kNearest: return "nearest";
    case CompletionMethod::kIpBasic: return "ipbasic";
    case CompletionMethod::kBilateral: return "bilateral";
    case CompletionMethod::kGroundContact: return "ground-contact";
  }
  return "unknown";
}

CompletionMethod CompletionMethodFromString(const std::string& name) {
  for (CompletionMethod method :
       {CompletionMethod::kNetwork, CompletionMethod::kPrior, CompletionMethod::kNearest,
        CompletionMethod::kIpBasic, CompletionMethod::kBilateral, CompletionMethod::kGroundContact})
    if (name == CompletionMethodToString(method)) return method;
  throw InputError("unknown completion method '" + name +
                   "' (expected network, prior, nearest, ipbasic, bilateral or ground-contact)");
}

bool CompletionOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& message) {
    if (why) *why = message;
    return false;
  };
  if (!(min_depth > 0)) return fail("min_depth must be > 0 m");
  if (!(max_depth > min_depth)) return fail("max_depth must be > min_depth");
  if (threads < 0) return fail("threads must be >= 0");
  if (!(fuse_max_disagreement >= 0)) return fail("fuse_max_disagreement must be >= 0 (0 = no fusion)");
  if (!people.Check(why)) return false;
  return true;
}

std::string VenueModelPath(const fs::path& map_dir) {
  const fs::path path = map_dir / kVenueModelFile;
  return fs::is_regular_file(path) ? path.string() : std::string();
}

std::unique_ptr<DepthCompleter> DepthCompleter::Create(const CompletionOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("completion options: " + why);
  if (options.method != CompletionMethod::kNetwork) return CreateBaselineCompleter(options);
  return CreateNetworkCompleter(options);
}

}  // namespace dnd
