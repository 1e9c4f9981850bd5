// Mapping benchmark: time per stage of `dnd map` (--source depth and --source sfm with
// known poses) on the TUM fr1 dev frames, next to COLMAP's own CPU pipeline on the
// same mapping images in the same run (feature_extractor + sequential_matcher +
// mapper). Prints one JSON object. Usage: mapping_bench [TUM_DIR] [--skip-colmap]
#include <chrono>
#include <cstdlib>
#include <iostream>
#include <string>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"
#include "datasets/tum_import.h"
#include "mapping/build_map.h"

namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

nlohmann::json Dnd(const dnd::fs::path& mapping, dnd::MapSource source) {
  dnd::MapBuildOptions o;
  o.source = source;
  o.progress = false;
  dnd::MapBuildReport report;
  const auto t0 = std::chrono::steady_clock::now();
  const dnd::MapBundle map = dnd::BuildMap(mapping, o, &report);
  nlohmann::json j = report.ToJson();
  j["total_s"] = Seconds(t0);
  return j;
}

int Colmap(const std::string& args) {
  return std::system(("QT_QPA_PLATFORM=offscreen colmap " + args + " > /dev/null 2>&1").c_str());
}

}  // namespace

int main(int argc, char** argv) {
  const dnd::fs::path tum = argc > 1 && argv[1][0] != '-' ? argv[1] : "../shared/data/tum_fr1_rpy_dev";
  const bool skip_colmap = std::string(argv[argc - 1]) == "--skip-colmap";
  const dnd::fs::path work = dnd::fs::temp_directory_path() / "dnd_mapping_bench";
  dnd::fs::remove_all(work);
  dnd::TumImportOptions import;
  import.query_every = 5;
  dnd::ImportTum(tum, work / "ds", import);
  const dnd::fs::path mapping = work / "ds" / "mapping";

  nlohmann::json out;
  out["data"] = tum.string();
  out["dnd_depth"] = Dnd(mapping, dnd::MapSource::kDepth);
  out["dnd_sfm_known_poses"] = Dnd(mapping, dnd::MapSource::kSfm);
  if (!skip_colmap) {
    // Baseline: COLMAP's own CPU pipeline from the images alone (no poses).
    const std::string db = (work / "colmap.db").string();
    const std::string images = dnd::RecordsDataDir(mapping).string();
    const dnd::fs::path sparse = work / "colmap_sparse";
    dnd::fs::create_directories(sparse);
    nlohmann::json c;
    auto t = std::chrono::steady_clock::now();
    int rc = Colmap("feature_extractor --database_path " + db + " --image_path " + images +
                    " --ImageReader.single_camera 1 --SiftExtraction.use_gpu 0");
    c["feature_extractor_s"] = Seconds(t);
    t = std::chrono::steady_clock::now();
    rc |= Colmap("sequential_matcher --database_path " + db + " --SiftMatching.use_gpu 0");
    c["sequential_matcher_s"] = Seconds(t);
    t = std::chrono::steady_clock::now();
    rc |= Colmap("mapper --database_path " + db + " --image_path " + images + " --output_path " + sparse.string());
    c["mapper_s"] = Seconds(t);
    c["exit_status"] = rc;
    size_t registered = 0;
    for (const auto& e : dnd::fs::directory_iterator(sparse))
      if (dnd::fs::exists(e.path() / "images.bin"))
        registered = std::max(registered, dnd::ReadColmapModel(e.path()).images.size());
    c["registered"] = registered;
    c["total_s"] = c["feature_extractor_s"].get<double>() + c["sequential_matcher_s"].get<double>() +
                   c["mapper_s"].get<double>();
    out["colmap_cpu_pipeline"] = c;
  }
  std::cout << out.dump(2) << std::endl;
  dnd::fs::remove_all(work);
  return 0;
}
