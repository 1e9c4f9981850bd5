#include "query/map_bundle_build.h"

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/timer.h"
#include "localize/retrieval.h"

namespace dnd {

MapBundle BuildMapBundle(const fs::path& mapping_dir, const MapBuildOptions& options, MapBuildReport* report) {
  MapBuildReport local;
  MapBuildReport& r = report ? *report : local;
  MapBundle map = BuildMap(mapping_dir, options, &r);
  Timer timer;
  BuildRetrievalIndex(&map);
  const double retrieval_s = timer.ElapsedMs() / 1000.0;
  r.stage_seconds.push_back({"retrieval_index", retrieval_s});
  map.info["timings_s"]["retrieval_index"] = retrieval_s;
  map.info["build"] = r.ToJson();
  return map;
}

void SaveMapBundle(const MapBundle& map, const fs::path& out, MapBuildReport* report,
                   const StagedBundleStep& finish) {
  if (!report) throw InputError("SaveMapBundle: no report to record the save in");
  StagingDir staging(out);
  const fs::path bundle = staging.path();
  Timer timer;
  map.Save(bundle);
  report->stage_seconds.push_back({"save", timer.ElapsedMs() / 1000.0});
  if (finish) finish(bundle, report);
  // The manifest records what ran on the staged bundle too.
  nlohmann::json manifest = nlohmann::json::parse(ReadTextFile(bundle / "manifest.json"));
  manifest["build"] = report->ToJson();
  WriteTextFile(bundle / "manifest.json", manifest.dump(2) + "\n");
  staging.Commit();
}

}  // namespace dnd
