#include "fuzz/fuzz_entries.h"

namespace dnd::fuzz {

const std::map<std::string, Entry>& Targets() {
  static const std::map<std::string, Entry> targets = {{"kapture", &KaptureReaders},
                                                       {"colmap", &ColmapModel},
                                                       {"map_bundle", &MapBundleLoad},
                                                       {"image", &ImageHeader},
                                                       {"png", &PngFastPath},
                                                       {"http_request", &QueryRequest}};
  return targets;
}

}  // namespace dnd::fuzz
