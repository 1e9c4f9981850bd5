// The map bundle loader's entry (its own library: it needs the mapping stage).
#include "core/fs.h"
#include "fuzz/fuzz_entries.h"
#include "mapping/map_bundle.h"

namespace dnd::fuzz {

void MapBundleLoad(const uint8_t* data, std::size_t size) {
  const fs::path root = Materialize(data, size);
  (void)MapBundle::Load(root);
}

}  // namespace dnd::fuzz
