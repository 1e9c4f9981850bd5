#include "tools/openmp_wait_policy.h"

#include <unistd.h>

#include <cstdlib>

namespace dnd {

void RestartWithPassiveOpenMpWait(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") != nullptr) return;
  if (setenv("OMP_WAIT_POLICY", "PASSIVE", 0) != 0) return;
  execv("/proc/self/exe", argv);
  // Still here: no /proc (or no permission). Say nothing: the defaults work, only
  // slower on a shared machine; the variable stays set for child processes.
}

}  // namespace dnd
