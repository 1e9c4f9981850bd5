// One libFuzzer binary per target (fuzz/CMakeLists.txt defines DND_FUZZ_TARGET).
#include <cstddef>
#include <cstdint>

#include "core/error.h"
#include "fuzz/fuzz_entries.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  try {
    dnd::fuzz::DND_FUZZ_TARGET(data, size);
  } catch (const dnd::InputError&) {
    // Refused with a message: the expected outcome for bad input.
  }
  return 0;  // any other exception escapes: libFuzzer reports it as a crash
}
