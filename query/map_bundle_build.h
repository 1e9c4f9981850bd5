#pragma once
// `dnd map`'s sequence in one place, for the CLI, the benches and the tests: the map
// (mapping/build_map.h), the localiser's retrieval index (localize/retrieval.h) that
// every query path needs, the build's report and timings in the manifest's info, and
// the save through a staging folder, so that a failure or a kill leaves no half map.
#include <functional>

#include "core/fs.h"
#include "mapping/build_map.h"
#include "mapping/map_bundle.h"

namespace dnd {

// BuildMap(mapping_dir, options, report), then the retrieval index with its default
// options; the index's time joins `report` (stage "retrieval_index") and the info's
// "timings_s", and info "build" records the report. `report` may be null. Throws
// what BuildMap and BuildRetrievalIndex throw (InputError for a bad recording).
MapBundle BuildMapBundle(const fs::path& mapping_dir, const MapBuildOptions& options,
                         MapBuildReport* report = nullptr);

// What runs on the saved bundle inside its staging folder before it is published
// (the venue's models train on it); it may add stages and notes to `report`.
using StagedBundleStep = std::function<void(const fs::path& staged_bundle, MapBuildReport* report)>;

// Saves `map` to a staging folder next to `out` (stage "save" joins `report`), runs
// `finish` there when given, rewrites the manifest's "build" from `report` as it then
// stands, and publishes the folder as `out` (core/fs.h StagingDir: an old bundle
// there is replaced in one step). `report` must not be null. On any exception the
// staging folder is removed and `out` is left as it was.
void SaveMapBundle(const MapBundle& map, const fs::path& out, MapBuildReport* report,
                   const StagedBundleStep& finish = {});

}  // namespace dnd
