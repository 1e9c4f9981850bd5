// dnd's localiser against COLMAP 3.8 on the same maps and queries, with the recall@k
// of dnd's retrieval against co-visibility ground truth (issue 19 items 3 and 4),
// for several datasets in one run. Per dataset (`--run NAME:DIR:MAP`: DIR/query,
// DIR/query_gt with GT poses and depth, DIR/mapping the kapture MAP was built from):
//  - dnd: LocalizerOptions{} (with the flags below), one query at a time on
//    --threads; registered, recall at (0.1 m, 1 deg), (0.25 m, 2 deg), (1 m, 5 deg),
//    wrong poses (> 0.5 m or > 5 deg), wall and CPU ms per query (features included).
//  - retrieval: recall@1/5/10/20 of the map's index on the queries' features; a
//    database image is relevant when >= --min-shared of its points are visible at
//    the query's GT pose (localize/retrieval_recall.h).
//  - COLMAP's own pipeline (`--colmap`, bench/common/colmap_baselines.h): its SIFT,
//    point_triangulator at the map's poses, vocab_tree_matcher, image_registrator;
//    the same accuracy figures, ms per query over its query-side commands, and the
//    recall of its retrieval's shortlist against the same ground truth.
//  - COLMAP's image_registrator on dnd's map and shortlist (`--colmap-dnd-map`).
// Prints one JSON on stdout, a Markdown table on stderr (and to --markdown FILE).
//
//   localize_compare_bench --run NAME:DIR:MAP [--run ...] [--threads 2] [--markdown FILE] [--workspace DIR]
//       [--colmap] [--colmap-dnd-map] [--colmap-images 20] [--colmap-words 4096] [--colmap-features 2000]
//       [--colmap-tree-images -1] [--colmap-min-inliers 30] [--colmap-min-inlier-ratio 0.25] [--min-shared 20]
//       [--max-view-angle 60] [--max-distance-ratio 4]
//       [--top-k K] [--fallback-top-k K] [--retrieval-only]
//       [--retrieval-words N] [--retrieval-pca-min-images N] [--retrieval-pca-dims N] (rebuild the maps' index)
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <tbb/global_control.h>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "bench/common/bench_queries.h"
#include "bench/common/colmap_baselines.h"
#include "core/error.h"
#include "core/timer.h"
#include "localize/localizer.h"
#include "localize/retrieval.h"
#include "localize/retrieval_recall.h"

namespace dnd::bench {
namespace {

// recall@k cut-offs: the Markdown table shows the first four (1, top_k, 10,
// fallback_top_k of the defaults), the JSON all.
const std::vector<int> kRecallK = {1, 5, 10, 20, 50, 100};

struct Run {
  std::string name;
  fs::path dataset, map;
};

struct Settings {
  int threads = 2;
  bool colmap = false, colmap_dnd_map = false;
  ColmapOwnOptions colmap_options;
  RetrievalRelevanceOptions relevance;
  LocalizerOptions localizer;
  // The map's retrieval index rebuilt with these options (--retrieval-words,
  // --retrieval-pca-min-images) instead of the stored one.
  bool rebuild_retrieval = false;
  bool retrieval_only = false;  // --retrieval-only: no localisation, no COLMAP
  RetrievalOptions retrieval;
  fs::path workspace = fs::temp_directory_path() / "dnd_localize_compare";
};

// One Markdown row: dataset, method, then the figures.
std::string Row(const std::string& dataset, const std::string& method, size_t n, const nlohmann::json& acc, double ms,
                double cpu_ms /* < 0: not measured */, const std::string& retrieval) {
  const nlohmann::json& r = acc["recall"];
  return fmt::format("| {} | {} | {}/{} | {:.3f} | {:.3f} | {:.3f} | {} | {:.0f} | {} | {} |\n", dataset, method,
                     acc["registered"].get<int>(), n, r["0.1m_1deg"].get<double>(), r["0.25m_2deg"].get<double>(),
                     r["1m_5deg"].get<double>(), acc["wrong"].get<int>(), ms,
                     cpu_ms < 0 ? std::string("-") : fmt::format("{:.0f}", cpu_ms), retrieval);
}

std::string RecallText(const RecallAtK& r) {
  std::string s;
  for (size_t j = 0; j < r.k.size() && j < 4; ++j) s += fmt::format("{}{:.3f}", j ? " / " : "", r.recall[j]);
  return s + fmt::format(" ({} judged)", r.judged);
}

nlohmann::json RecallJson(const RecallAtK& r) {
  nlohmann::json j = {{"queries", r.queries}, {"judged", r.judged}};
  for (size_t i = 0; i < r.k.size(); ++i) j["recall"]["@" + std::to_string(r.k[i])] = r.recall[i];
  return j;
}

// dnd's localiser over the queries, one at a time (all threads each): estimates, a
// JSON object per query, wall ms per query. Returns the CPU ms per query.
double LocalizeAll(const std::shared_ptr<const MapBundle>& map, const std::vector<BenchQuery>& queries,
                   const Settings& s, std::vector<std::optional<Rigid3d>>* est, nlohmann::json* per_query,
                   std::vector<double>* wall_ms) {
  auto localizer = Localizer::Create(map, s.localizer);
  localizer->Localize(queries[0].image, queries[0].camera);  // warm-up: first-touch of the map's pages
  std::map<std::string, int> index_of;
  for (size_t i = 0; i < map->images.size(); ++i) index_of[map->images[i].name] = static_cast<int>(i);
  const double cpu0 = CpuMs();
  for (size_t q = 0; q < queries.size(); ++q) {
    Timer t;
    const LocalizationResult r = localizer->Localize(queries[q].image, queries[q].camera);
    wall_ms->push_back(t.ElapsedMs());
    nlohmann::json& j = (*per_query)[q];
    j["registered"] = r.registered;
    j["inliers"] = r.num_inliers;
    j["fallback"] = !r.fallback_reason.empty();
    // The shortlist matched (the fallback's when it ran) and its 2D-2D matches per image.
    j["matched_images"] = nlohmann::json::array();
    for (size_t k = 0; k < r.retrieved.size() && k < r.matches_per_image.size(); ++k)
      j["matched_images"].push_back({index_of.at(r.retrieved[k]), r.matches_per_image[k]});
    if (r.registered) {
      (*est)[q] = r.cam_from_world;
      j["t_err_m"] = CenterErrorM(r.cam_from_world, queries[q].gt);
      j["r_err_deg"] = RotationErrorDeg(r.cam_from_world, queries[q].gt);
    } else {
      j["reason"] = r.reason;
    }
  }
  return (CpuMs() - cpu0) / queries.size();
}

// dnd on one dataset: localisation (timed; skipped with --retrieval-only), retrieval
// recall. Appends its row.
nlohmann::json RunDnd(const std::shared_ptr<const MapBundle>& map, const std::vector<BenchQuery>& queries,
                      const Settings& s, const std::vector<std::vector<int>>& covisible,
                      const std::vector<std::vector<int>>& relevant, std::string* markdown, const std::string& name,
                      std::vector<std::vector<int>>* ranked_out) {
  std::vector<std::optional<Rigid3d>> est(queries.size());
  std::vector<double> wall_ms;
  nlohmann::json per_query = nlohmann::json::array();
  for (const BenchQuery& q : queries) per_query.push_back({{"query", q.name}});
  Timer all;
  const double cpu_ms = s.retrieval_only ? 0.0 : LocalizeAll(map, queries, s, &est, &per_query, &wall_ms);
  const double n = static_cast<double>(queries.size());
  const double total_ms = all.ElapsedMs();

  // Retrieval alone, on the features the localiser extracts.
  FeatureOptions features = s.localizer.features;
  if (s.localizer.features_from_map) RecordedFeatureOptions(*map, &features);
  auto retrieval = LoadRetrievalIndex(*map);
  std::vector<std::vector<int>> ranked(queries.size());
  for (size_t q = 0; q < queries.size(); ++q) {
    for (const RetrievalMatch& m :
         retrieval->Query(ExtractRootSift(queries[q].image, features).descriptors, kRecallK.back()))
      ranked[q].push_back(m.image_index);
    int first = -1;
    for (size_t r = 0; r < ranked[q].size() && first < 0; ++r)
      if (std::find(relevant[q].begin(), relevant[q].end(), ranked[q][r]) != relevant[q].end()) first = r;
    // The database image sharing most points with the query, and where it ranks.
    const int best =
        static_cast<int>(std::max_element(covisible[q].begin(), covisible[q].end()) - covisible[q].begin());
    const auto at = std::find(ranked[q].begin(), ranked[q].end(), best);
    per_query[q]["relevant_images"] = relevant[q].size();
    per_query[q]["relevant"] = relevant[q];
    per_query[q]["first_relevant_rank"] = first;  // 0-based, -1 = none in the top 100
    per_query[q]["covisible_max"] = covisible[q][best];
    per_query[q]["best_image_rank"] = at == ranked[q].end() ? -1 : static_cast<int>(at - ranked[q].begin());
  }
  const RecallAtK recall = ComputeRecallAtK(ranked, relevant, kRecallK);
  nlohmann::json out = PoseAccuracy(est, queries);
  out["ms_per_query"] = {{"wall_mean", total_ms / n}, {"wall_median", Median(wall_ms)}, {"cpu_mean", cpu_ms}};
  out["retrieval"] = RecallJson(recall);
  out["per_query"] = per_query;
  *ranked_out = std::move(ranked);
  *markdown += Row(name, "dnd", queries.size(), out, total_ms / n, cpu_ms, RecallText(recall));
  return out;
}

nlohmann::json RunDataset(const Run& run, const Settings& s, std::string* markdown) {
  nlohmann::json out = {{"name", run.name},
                        {"dataset", run.dataset.string()},
                        {"map", run.map.string()},
                        {"load_average_start", LoadAverage()}};
  MapBundle loaded = MapBundle::Load(run.map);
  if (s.rebuild_retrieval) {
    Timer timer;
    BuildRetrievalIndex(&loaded, s.retrieval);
    out["retrieval_rebuilt"] = {{"vocabulary_size", s.retrieval.vocabulary_size},
                                {"pca_min_images", s.retrieval.pca_min_images},
                                {"pca_dims", s.retrieval.pca_dims},
                                {"s", timer.ElapsedMs() / 1000.0}};
  }
  auto map = std::make_shared<const MapBundle>(std::move(loaded));
  const std::vector<BenchQuery> queries = LoadDatasetQueries(run.dataset, true);
  if (queries.empty()) throw InputError(run.dataset.string(), 0, "no queries with a GT pose");
  out["queries"] = queries.size();
  out["database_images"] = map->images.size();
  out["map_points"] = map->points.size();

  // Ground truth for retrieval, shared by dnd's and COLMAP's shortlists.
  std::vector<std::vector<int>> covisible(queries.size()), relevant(queries.size());
  int with_depth = 0;
  std::vector<double> relevant_counts;
  for (size_t q = 0; q < queries.size(); ++q) {
    with_depth += !queries[q].depth.empty();
    covisible[q] = CovisiblePointsPerImage(*map, queries[q].camera, queries[q].gt, queries[q].depth, s.relevance);
    relevant[q] = RelevantImages(covisible[q], s.relevance.min_shared_points);
    relevant_counts.push_back(relevant[q].size());
  }
  out["relevance"] = {
      {"queries_with_gt_depth", with_depth},
      {"relevant_images_median", Median(relevant_counts)},
      {"queries_without_relevant_image", std::count(relevant_counts.begin(), relevant_counts.end(), 0.0)}};

  std::vector<std::vector<int>> ranked;
  out["dnd"] = RunDnd(map, queries, s, covisible, relevant, markdown, run.name, &ranked);
  // The same shortlists against co-visibility at any viewpoint (no angle or scale
  // bound): an upper bound of what "relevant" can mean.
  RetrievalRelevanceOptions any_viewpoint = s.relevance;
  any_viewpoint.max_view_angle_deg = 180.0;
  any_viewpoint.max_distance_ratio = 1e9;
  std::vector<std::vector<int>> relevant_any(queries.size());
  for (size_t q = 0; q < queries.size(); ++q)
    relevant_any[q] =
        RelevantImages(CovisiblePointsPerImage(*map, queries[q].camera, queries[q].gt, queries[q].depth, any_viewpoint),
                       any_viewpoint.min_shared_points);
  out["dnd"]["retrieval_any_viewpoint"] = RecallJson(ComputeRecallAtK(ranked, relevant_any, kRecallK));
  if (s.colmap && !s.retrieval_only) {
    const ColmapBaselineResult colmap = ColmapOwnPipeline(*map, run.dataset / "mapping", queries, s.colmap_options,
                                                          s.workspace / (run.name + "_colmap"));
    out["colmap"] = colmap.json;
    const RecallAtK recall = ComputeRecallAtK(colmap.shortlist, relevant, {s.colmap_options.vocab_tree_images});
    out["colmap"]["retrieval"] = RecallJson(recall);
    const nlohmann::json& ms = colmap.json["ms_per_query"];
    *markdown +=
        Row(run.name, "COLMAP", queries.size(), colmap.json, ms["total"].get<double>(), ms["cpu_total"].get<double>(),
            fmt::format("@{} (set): {:.3f}", s.colmap_options.vocab_tree_images, recall.recall[0]));
  }
  if (s.colmap_dnd_map && !s.retrieval_only) {
    FeatureOptions features = s.localizer.features;
    if (s.localizer.features_from_map) RecordedFeatureOptions(*map, &features);
    const ColmapBaselineResult colmap =
        ColmapOnDndMap(*map, features, s.localizer.retrieval.top_k, queries, s.threads,
                       s.workspace / (run.name + "_colmap_dnd_map"), s.colmap_options.registration);
    out["colmap_on_dnd_map"] = colmap.json;
    *markdown += Row(run.name, "COLMAP on dnd's map", queries.size(), colmap.json,
                     colmap.json["ms_per_query"]["total_without_features"].get<double>(), -1, "(dnd's)");
  }
  out["load_average_end"] = LoadAverage();
  return out;
}

int Main(int argc, char** argv) {
  Settings s;
  std::vector<Run> runs;
  std::string markdown_path;
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    auto is = [&](const char* flag) { return has_value && !std::strcmp(argv[i], flag); };
    auto int_value = [&] { return std::atoi(argv[++i]); };
    auto double_value = [&] { return std::atof(argv[++i]); };
    if (is("--run")) {
      const std::string spec = argv[++i];
      const size_t a = spec.find(':'), b = spec.find(':', a == std::string::npos ? a : a + 1);
      if (a == std::string::npos || b == std::string::npos)
        throw InputError("--run wants NAME:DATASET_DIR:MAP_DIR, got '" + spec + "'");
      runs.push_back({spec.substr(0, a), spec.substr(a + 1, b - a - 1), spec.substr(b + 1)});
    } else if (is("--threads")) {
      s.threads = int_value();
    } else if (!std::strcmp(argv[i], "--colmap")) {
      s.colmap = true;
    } else if (!std::strcmp(argv[i], "--retrieval-only")) {
      s.retrieval_only = true;
    } else if (!std::strcmp(argv[i], "--colmap-dnd-map")) {
      s.colmap_dnd_map = true;
    } else if (is("--colmap-images")) {
      s.colmap_options.vocab_tree_images = int_value();
    } else if (is("--colmap-words")) {
      s.colmap_options.vocab_tree_words = int_value();
    } else if (is("--colmap-tree-images")) {
      s.colmap_options.vocab_tree_train_images = int_value();
    } else if (is("--colmap-min-inliers")) {
      s.colmap_options.registration.min_num_inliers = int_value();
    } else if (is("--colmap-min-inlier-ratio")) {
      s.colmap_options.registration.min_inlier_ratio = double_value();
    } else if (is("--colmap-features")) {
      s.colmap_options.max_num_features = int_value();
    } else if (is("--min-shared")) {
      s.relevance.min_shared_points = int_value();
    } else if (is("--max-view-angle")) {
      s.relevance.max_view_angle_deg = double_value();
    } else if (is("--max-distance-ratio")) {
      s.relevance.max_distance_ratio = double_value();
    } else if (is("--top-k")) {
      s.localizer.retrieval.top_k = int_value();
    } else if (is("--fallback-top-k")) {
      s.localizer.retrieval.fallback_top_k = int_value();
    } else if (is("--retrieval-words")) {
      s.retrieval.vocabulary_size = int_value();
      s.rebuild_retrieval = true;
    } else if (is("--retrieval-pca-min-images")) {
      s.retrieval.pca_min_images = int_value();
      s.rebuild_retrieval = true;
    } else if (is("--retrieval-pca-dims")) {
      s.retrieval.pca_dims = int_value();
      s.rebuild_retrieval = true;
    } else if (is("--markdown")) {
      markdown_path = argv[++i];
    } else if (is("--workspace")) {
      s.workspace = argv[++i];
    } else {
      throw InputError(std::string("unknown or incomplete argument '") + argv[i] + "'");
    }
  }
  if (runs.empty()) throw InputError("give at least one --run NAME:DATASET_DIR:MAP_DIR");
  std::string why;
  if (!s.localizer.Check(&why)) throw InputError("localizer options: " + why);
  if (!s.relevance.Check(&why)) throw InputError("relevance options: " + why);
  s.colmap_options.threads = s.threads;
  tbb::global_control control(tbb::global_control::max_allowed_parallelism, s.threads);
  cv::setNumThreads(s.threads);

  std::string markdown =
      "| dataset | method | registered | recall 0.1 m, 1 deg | 0.25 m, 2 deg | 1 m, 5 deg | wrong (> 0.5 m or 5 deg) "
      "| ms/query (wall) | CPU ms/query | retrieval recall@1 / 5 / 10 / 20 |\n"
      "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n";
  nlohmann::json out = {{"benchmark", "localize_compare"}, {"threads", s.threads}};
  out["relevance"] = {{"min_shared_points", s.relevance.min_shared_points},
                      {"max_view_angle_deg", s.relevance.max_view_angle_deg},
                      {"max_distance_ratio", s.relevance.max_distance_ratio},
                      {"depth_tolerance_m", s.relevance.depth_tolerance_m},
                      {"depth_tolerance_rel", s.relevance.depth_tolerance_rel}};
  out["localizer"] = {{"top_k", s.localizer.retrieval.top_k}, {"fallback_top_k", s.localizer.retrieval.fallback_top_k}};
  for (const Run& run : runs) {
    std::fprintf(stderr, "%s ...\n", run.name.c_str());
    out["datasets"].push_back(RunDataset(run, s, &markdown));
  }
  std::printf("%s\n", out.dump(2).c_str());
  std::fprintf(stderr, "%s", markdown.c_str());
  if (!markdown_path.empty()) WriteTextFile(markdown_path, markdown);
  return 0;
}

}  // namespace
}  // namespace dnd::bench

int main(int argc, char** argv) {
  try {
    return dnd::bench::Main(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "localize_compare_bench: %s\n", e.what());
    return 1;
  }
}
