#include "core/ransac.h"

namespace dnd {

bool RansacOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(max_error > 0)) return fail("ransac max_error must be > 0 (pixels for PnP)");
  if (!(confidence > 0 && confidence < 1)) return fail("ransac confidence must be in (0, 1)");
  if (min_iterations < 0) return fail("ransac min_iterations must be >= 0");
  if (max_iterations < 1 || max_iterations < min_iterations)
    return fail("ransac max_iterations must be >= max(1, min_iterations)");
  if (local_optimization_steps < 0) return fail("ransac local_optimization_steps must be >= 0");
  if (!(local_optimization_threshold_factor >= 1))
    return fail("ransac local_optimization_threshold_factor must be >= 1");
  return true;
}

}  // namespace dnd
