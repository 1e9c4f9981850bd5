#include "core/runtime_tuning.h"

#include <malloc.h>
#include <unistd.h>

#include <cstdlib>

namespace dnd {

void TuneRuntimeForInference(char** argv) {
  if (std::getenv("OMP_WAIT_POLICY") == nullptr && setenv("OMP_WAIT_POLICY", "PASSIVE", 0) == 0) {
    execv("/proc/self/exe", argv);
    // Still here: no /proc (or no permission). The defaults work, only slower on a
    // shared machine; the variable stays set for child processes.
  }
  mallopt(M_MMAP_THRESHOLD, 32 << 20);  // glibc's largest allowed value on 64-bit
  mallopt(M_TRIM_THRESHOLD, 256 << 20);
}

const char* OpenMpWaitPolicy() {
  const char* policy = std::getenv("OMP_WAIT_POLICY");
  return policy ? policy : "default";
}

}  // namespace dnd
