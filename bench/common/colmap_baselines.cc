#include "bench/common/colmap_baselines.h"

#include <map>
#include <set>
#include <sstream>
#include <string>

#include "core/error.h"
#include "core/timer.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"
#include "localize/retrieval.h"
#include "mapping/colmap_driver.h"
#include "mapping/pair_selection.h"

namespace dnd::bench {
namespace {

nlohmann::json PerQuery(const std::vector<std::optional<Rigid3d>>& est, const std::vector<BenchQuery>& queries) {
  nlohmann::json per_query = nlohmann::json::array();
  for (size_t q = 0; q < queries.size(); ++q) {
    nlohmann::json j = {{"query", queries[q].name}, {"registered", est[q].has_value()}};
    if (est[q]) {
      j["t_err_m"] = CenterErrorM(*est[q], queries[q].gt);
      j["r_err_deg"] = RotationErrorDeg(*est[q], queries[q].gt);
    }
    per_query.push_back(j);
  }
  return per_query;
}

// The registered queries' poses of COLMAP's output model, by the names they were
// given in its database.
std::vector<std::optional<Rigid3d>> RegisteredPoses(const fs::path& model_dir, const std::vector<std::string>& names) {
  const ColmapModel registered = ReadColmapModel(model_dir);
  std::vector<std::optional<Rigid3d>> est(names.size());
  for (size_t q = 0; q < names.size(); ++q)
    if (const ColmapImage* image = registered.FindImageByName(names[q])) est[q] = image->cam_from_world;
  return est;
}

// image_registrator with the intrinsics fixed: its absolute-pose refinement follows
// Mapper.ba_refine_*, and calibrated distortion must not be taken for bogus (TUM's
// k3 = 1.16 is above max_extra_param's default 1, which failed every registration).
void RunImageRegistrator(const ColmapDriver& colmap, const fs::path& database, const fs::path& input,
                         const fs::path& output) {
  fs::create_directories(output);
  colmap.Run("image_registrator", {{"database_path", database.string()},
                                   {"input_path", input.string()},
                                   {"output_path", output.string()},
                                   {"Mapper.num_threads", colmap.NumThreadsArg()},
                                   {"Mapper.ba_refine_focal_length", "0"},
                                   {"Mapper.ba_refine_extra_params", "0"},
                                   {"Mapper.max_extra_param", "1e9"}});
}

}  // namespace

// Consecutive database images are matched as well, only so that every model image
// is in COLMAP's correspondence graph (it looks up every triangulated observation
// there); that step is not timed.
ColmapBaselineResult ColmapOnDndMap(const MapBundle& map, const FeatureOptions& features, int top_k,
                                    const std::vector<BenchQuery>& queries, int threads, const fs::path& workspace) {
  fs::remove_all(workspace);
  fs::create_directories(workspace);
  ColmapDriverOptions driver_options;
  driver_options.threads = threads;
  ColmapDriver colmap(driver_options, workspace);
  auto retrieval = LoadRetrievalIndex(map);

  std::vector<ColmapDatabaseCamera> cameras;
  std::map<std::string, uint32_t> camera_of_map;
  for (const auto& [id, camera] : map.cameras) {
    camera_of_map[id] = static_cast<uint32_t>(cameras.size() + 1);
    cameras.push_back({static_cast<uint32_t>(cameras.size() + 1), camera});
  }
  std::vector<ColmapDatabaseImage> images;
  std::vector<std::string> names;
  ColmapModel model;
  for (const ColmapDatabaseCamera& c : cameras) model.cameras[c.camera_id] = ColmapCamera{c.camera_id, c.camera};
  for (size_t i = 0; i < map.images.size(); ++i) {
    const MapImage& db = map.images[i];
    ColmapDatabaseImage d;
    d.image_id = static_cast<uint32_t>(i + 1);
    d.camera_id = camera_of_map.at(db.camera_id);
    d.name = "db/" + db.name;
    d.keypoints = db.keypoints;
    d.descriptors = db.descriptors;
    names.push_back(d.name);
    ColmapImage ci;
    ci.image_id = d.image_id;
    ci.camera_id = d.camera_id;
    ci.name = d.name;
    ci.cam_from_world = db.cam_from_world;
    for (size_t k = 0; k < db.keypoints.size(); ++k) {
      ci.points2D.emplace_back(db.keypoints[k].pt.x, db.keypoints[k].pt.y);
      const int32_t p = db.point_ids[k];
      ci.point3D_ids.push_back(p >= 0 ? static_cast<uint64_t>(p) + 1 : kColmapInvalidPoint3DId);
      if (p < 0) continue;
      ColmapPoint3D& point = model.points3D[static_cast<uint64_t>(p) + 1];
      point.point3D_id = static_cast<uint64_t>(p) + 1;
      point.point_in_world = map.points[p].point_in_world.cast<double>();
      point.error = -1.0;
      point.track.push_back({d.image_id, static_cast<uint32_t>(k)});
    }
    model.images[ci.image_id] = std::move(ci);
    images.push_back(std::move(d));
  }
  std::vector<std::pair<int, int>> db_pairs, query_pairs;
  for (int i = 0; i + 1 < static_cast<int>(map.images.size()); ++i) {
    db_pairs.emplace_back(i, i + 1);
    if (i + 2 < static_cast<int>(map.images.size())) db_pairs.emplace_back(i, i + 2);
  }
  std::vector<std::string> query_names;
  for (size_t q = 0; q < queries.size(); ++q) {
    const Features f = ExtractRootSift(queries[q].image, features);
    ColmapDatabaseImage d;
    d.image_id = static_cast<uint32_t>(images.size() + 1);
    d.camera_id = static_cast<uint32_t>(cameras.size() + 1);
    cameras.push_back({d.camera_id, queries[q].camera});
    d.name = "query/" + std::to_string(q) + ".png";
    d.keypoints = f.keypoints;
    d.descriptors = f.descriptors;
    const int index = static_cast<int>(names.size());
    names.push_back(d.name);
    query_names.push_back(d.name);
    images.push_back(std::move(d));
    for (const auto& m : retrieval->Query(f.descriptors, top_k)) query_pairs.emplace_back(index, m.image_index);
  }
  const fs::path database = workspace / "database.db";
  colmap.CreateDatabase(database, cameras, images);
  const fs::path model_dir = workspace / "map_model", out_dir = workspace / "registered";
  WriteColmapModel(model_dir, model, ColmapFormat::kBinary);
  auto match = [&](const std::vector<std::pair<int, int>>& pairs, const std::string& file) {
    WriteColmapPairs(workspace / file, names, pairs);
    colmap.Run("matches_importer", {{"database_path", database.string()},
                                    {"match_list_path", (workspace / file).string()},
                                    {"match_type", "pairs"},
                                    {"SiftMatching.use_gpu", "0"},
                                    {"SiftMatching.num_threads", colmap.NumThreadsArg()}});
  };
  match(db_pairs, "db_pairs.txt");
  Timer match_timer;
  match(query_pairs, "query_pairs.txt");
  const double match_ms = match_timer.ElapsedMs();
  Timer register_timer;
  RunImageRegistrator(colmap, database, model_dir, out_dir);
  const double register_ms = register_timer.ElapsedMs();

  ColmapBaselineResult result;
  result.est = RegisteredPoses(out_dir, query_names);
  result.json = PoseAccuracy(result.est, queries);
  result.json["per_query"] = PerQuery(result.est, queries);
  const double n = static_cast<double>(queries.size());
  result.json["ms_per_query"] = {{"matches_importer", match_ms / n},
                                 {"image_registrator", register_ms / n},
                                 {"total_without_features", (match_ms + register_ms) / n}};
  result.json["pairs_per_query"] = top_k;
  return result;
}

ColmapBaselineResult ColmapOwnPipeline(const MapBundle& map, const fs::path& mapping_dir,
                                       const std::vector<BenchQuery>& queries, const ColmapOwnOptions& options,
                                       const fs::path& workspace) {
  fs::remove_all(workspace);
  fs::create_directories(workspace / "images");
  ColmapDriverOptions driver_options;
  driver_options.threads = options.threads;
  ColmapDriver colmap(driver_options, workspace);
  const fs::path database = workspace / "database.db", images_root = workspace / "images";
  nlohmann::json seconds;  // map-side commands, not in the per-query figure

  // Cameras: the map's, then one per query sensor; images by link under images/,
  // so that COLMAP's names say which side an image is on.
  std::vector<ColmapDatabaseCamera> cameras;
  std::map<std::string, uint32_t> camera_of_map, camera_of_query;
  for (const auto& [id, camera] : map.cameras) {
    camera_of_map[id] = static_cast<uint32_t>(cameras.size() + 1);
    cameras.push_back({camera_of_map[id], camera});
  }
  for (const BenchQuery& q : queries)
    if (!camera_of_query.count(q.sensor_id)) {
      camera_of_query[q.sensor_id] = static_cast<uint32_t>(cameras.size() + 1);
      cameras.push_back({camera_of_query[q.sensor_id], q.camera});
    }
  auto link = [&](const fs::path& target, const std::string& name) {
    if (!fs::exists(target)) throw InputError(target.string(), 0, "image missing for the COLMAP baseline");
    fs::create_directories((images_root / name).parent_path());
    fs::create_symlink(fs::absolute(target), images_root / name);
  };
  std::map<uint32_t, std::vector<std::string>> db_by_camera, query_by_camera;
  std::vector<std::string> db_names, query_names;
  for (const MapImage& image : map.images) {
    db_names.push_back("db/" + image.name);
    link(RecordsDataDir(mapping_dir) / image.name, db_names.back());
    db_by_camera[camera_of_map.at(image.camera_id)].push_back(db_names.back());
  }
  for (const BenchQuery& q : queries) {
    query_names.push_back("query/" + q.name);
    link(q.image_path, query_names.back());
    query_by_camera[camera_of_query.at(q.sensor_id)].push_back(query_names.back());
  }
  colmap.CreateDatabase(database, cameras, {});
  // feature_extractor per camera, each group into its existing database camera (the
  // calibrated intrinsics, not COLMAP's guess from the image size).
  auto extract = [&](const std::map<uint32_t, std::vector<std::string>>& groups, const std::string& side) {
    for (const auto& [camera_id, names] : groups) {
      std::ostringstream list;
      for (const std::string& name : names) list << name << "\n";
      const fs::path list_path = workspace / ("extract_" + side + "_" + std::to_string(camera_id) + ".txt");
      WriteTextFile(list_path, list.str());
      colmap.Run("feature_extractor", {{"database_path", database.string()},
                                       {"image_path", images_root.string()},
                                       {"image_list_path", list_path.string()},
                                       {"ImageReader.existing_camera_id", std::to_string(camera_id)},
                                       {"SiftExtraction.use_gpu", "0"},
                                       {"SiftExtraction.num_threads", colmap.NumThreadsArg()},
                                       {"SiftExtraction.max_num_features", std::to_string(options.max_num_features)}});
    }
  };
  Timer timer;
  extract(db_by_camera, "db");
  seconds["db_features"] = timer.ElapsedMs() / 1000.0;
  // The vocabulary tree from the database images only (before the queries are in).
  const fs::path tree = workspace / "vocab_tree.bin";
  timer.Restart();
  colmap.Run("vocab_tree_builder", {{"database_path", database.string()},
                                    {"vocab_tree_path", tree.string()},
                                    {"num_visual_words", std::to_string(options.vocab_tree_words)}});
  seconds["vocab_tree"] = timer.ElapsedMs() / 1000.0;

  // The map: database pairs chosen by pose as `dnd map --source sfm` does, matched,
  // then triangulated at the known poses.
  const std::map<std::string, uint32_t> ids = ReadColmapImageIds(database);
  std::vector<Rigid3d> poses;
  for (const MapImage& image : map.images) poses.push_back(image.cam_from_world);
  const auto pairs = SelectImagePairs(static_cast<int>(poses.size()), poses, {}, PairSelectionOptions{});
  WriteColmapPairs(workspace / "db_pairs.txt", db_names, pairs);
  timer.Restart();
  colmap.Run("matches_importer", {{"database_path", database.string()},
                                  {"match_list_path", (workspace / "db_pairs.txt").string()},
                                  {"match_type", "pairs"},
                                  {"SiftMatching.use_gpu", "0"},
                                  {"SiftMatching.num_threads", colmap.NumThreadsArg()}});
  seconds["db_matching"] = timer.ElapsedMs() / 1000.0;
  ColmapModel known;
  for (const ColmapDatabaseCamera& c : cameras) known.cameras[c.camera_id] = ColmapCamera{c.camera_id, c.camera};
  for (size_t i = 0; i < map.images.size(); ++i) {
    ColmapImage ci;
    ci.image_id = ids.at(db_names[i]);
    ci.camera_id = camera_of_map.at(map.images[i].camera_id);
    ci.name = db_names[i];
    ci.cam_from_world = map.images[i].cam_from_world;
    known.images[ci.image_id] = ci;
  }
  const fs::path known_dir = workspace / "known_poses", map_dir = workspace / "triangulated";
  WriteColmapModel(known_dir, known, ColmapFormat::kText);
  fs::create_directories(map_dir);
  timer.Restart();
  colmap.Run("point_triangulator", {{"database_path", database.string()},
                                    {"image_path", images_root.string()},
                                    {"input_path", known_dir.string()},
                                    {"output_path", map_dir.string()},
                                    {"Mapper.num_threads", colmap.NumThreadsArg()}});
  seconds["triangulation"] = timer.ElapsedMs() / 1000.0;
  const size_t map_points = ReadColmapModel(map_dir).points3D.size();

  // The queries, timed: features, retrieval + matching, registration.
  const double cpu_start = ChildrenCpuMs();
  std::ostringstream list;
  for (const std::string& name : query_names) list << name << "\n";
  WriteTextFile(workspace / "queries.txt", list.str());
  timer.Restart();
  extract(query_by_camera, "query");
  const double features_ms = timer.ElapsedMs();
  timer.Restart();
  colmap.Run("vocab_tree_matcher", {{"database_path", database.string()},
                                    {"VocabTreeMatching.vocab_tree_path", tree.string()},
                                    {"VocabTreeMatching.match_list_path", (workspace / "queries.txt").string()},
                                    {"VocabTreeMatching.num_images", std::to_string(options.vocab_tree_images)},
                                    {"SiftMatching.use_gpu", "0"},
                                    {"SiftMatching.num_threads", colmap.NumThreadsArg()}});
  const double matching_ms = timer.ElapsedMs();
  timer.Restart();
  RunImageRegistrator(colmap, database, map_dir, workspace / "registered");
  const double register_ms = timer.ElapsedMs();
  const double cpu_ms = ChildrenCpuMs() - cpu_start;

  ColmapBaselineResult result;
  result.est = RegisteredPoses(workspace / "registered", query_names);
  // The shortlists: the database images each query was matched with.
  const std::map<std::string, uint32_t> all_ids = ReadColmapImageIds(database);
  std::map<uint32_t, int> db_index, query_index;
  for (size_t i = 0; i < db_names.size(); ++i) db_index[all_ids.at(db_names[i])] = static_cast<int>(i);
  for (size_t q = 0; q < query_names.size(); ++q) query_index[all_ids.at(query_names[q])] = static_cast<int>(q);
  result.shortlist.assign(queries.size(), {});
  int query_query_pairs = 0;
  for (const ColmapPair& p : ReadColmapPairs(database)) {
    for (const auto& [a, b] : {std::make_pair(p.image_id1, p.image_id2), std::make_pair(p.image_id2, p.image_id1)}) {
      if (!query_index.count(a)) continue;
      if (db_index.count(b))
        result.shortlist[query_index[a]].push_back(db_index[b]);
      else if (a < b)
        ++query_query_pairs;
    }
  }
  result.json = PoseAccuracy(result.est, queries);
  result.json["per_query"] = PerQuery(result.est, queries);
  const double n = static_cast<double>(queries.size());
  result.json["ms_per_query"] = {{"feature_extractor", features_ms / n},
                                 {"vocab_tree_matcher", matching_ms / n},
                                 {"image_registrator", register_ms / n},
                                 {"total", (features_ms + matching_ms + register_ms) / n},
                                 {"total_without_features", (matching_ms + register_ms) / n},
                                 {"cpu_total", cpu_ms / n}};
  result.json["map_side_s"] = seconds;
  result.json["map_points"] = map_points;
  result.json["db_pairs"] = pairs.size();
  result.json["query_query_pairs"] = query_query_pairs;
  result.json["settings"] = {{"vocab_tree_words", options.vocab_tree_words},
                             {"vocab_tree_images", options.vocab_tree_images},
                             {"max_num_features", options.max_num_features}};
  return result;
}

}  // namespace dnd::bench
