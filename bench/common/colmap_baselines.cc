#include "bench/common/colmap_baselines.h"

#include <algorithm>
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
                         const fs::path& output, const ColmapRegistrationOptions& registration) {
  fs::create_directories(output);
  colmap.Run("image_registrator",
             {{"database_path", database.string()},
              {"input_path", input.string()},
              {"output_path", output.string()},
              {"Mapper.num_threads", colmap.NumThreadsArg()},
              {"Mapper.ba_refine_focal_length", "0"},
              {"Mapper.ba_refine_extra_params", "0"},
              {"Mapper.max_extra_param", "1e9"},
              {"Mapper.abs_pose_min_num_inliers", std::to_string(registration.min_num_inliers)},
              {"Mapper.abs_pose_min_inlier_ratio", std::to_string(registration.min_inlier_ratio)}});
}

}  // namespace

// Consecutive database images are matched as well, only so that every model image
// is in COLMAP's correspondence graph (it looks up every triangulated observation
// there); that step is not timed.
ColmapBaselineResult ColmapOnDndMap(const MapBundle& map, const FeatureOptions& features, int top_k,
                                    const std::vector<BenchQuery>& queries, int threads, const fs::path& workspace,
                                    const ColmapRegistrationOptions& registration) {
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
  RunImageRegistrator(colmap, database, model_dir, out_dir, registration);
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
  result.json["min_num_inliers"] = registration.min_num_inliers;
  result.json["min_inlier_ratio"] = registration.min_inlier_ratio;
  return result;
}

namespace {

// COLMAP's own pipeline in one workspace: the images laid out by link, its
// database, the map-side and query-side steps.
class OwnPipeline {
 public:
  OwnPipeline(const MapBundle& map, const std::vector<BenchQuery>& queries, const ColmapOwnOptions& options,
              const fs::path& workspace)
      : map_(map),
        queries_(queries),
        options_(options),
        workspace_(workspace),
        colmap_(DriverOptions(options), workspace),
        database_(workspace / "database.db"),
        images_root_(workspace / "images") {}

  // Cameras: the map's, then one per query sensor; images by link under images/,
  // so that COLMAP's names say which side an image is on. Creates the database.
  void LayOut(const fs::path& mapping_dir) {
    std::map<std::string, uint32_t> camera_of_query;
    for (const auto& [id, camera] : map_.cameras) {
      camera_of_map_[id] = static_cast<uint32_t>(cameras_.size() + 1);
      cameras_.push_back({camera_of_map_[id], camera});
    }
    for (const BenchQuery& q : queries_)
      if (!camera_of_query.count(q.sensor_id)) {
        camera_of_query[q.sensor_id] = static_cast<uint32_t>(cameras_.size() + 1);
        cameras_.push_back({camera_of_query[q.sensor_id], q.camera});
      }
    auto link = [&](const fs::path& target, const std::string& name) {
      if (!fs::exists(target)) throw InputError(target.string(), 0, "image missing for the COLMAP baseline");
      fs::create_directories((images_root_ / name).parent_path());
      fs::create_symlink(fs::absolute(target), images_root_ / name);
    };
    for (const MapImage& image : map_.images) {
      db_names_.push_back("db/" + image.name);
      link(RecordsDataDir(mapping_dir) / image.name, db_names_.back());
      db_by_camera_[camera_of_map_.at(image.camera_id)].push_back(db_names_.back());
    }
    for (const BenchQuery& q : queries_) {
      query_names_.push_back("query/" + q.name);
      link(q.image_path, query_names_.back());
      query_by_camera_[camera_of_query.at(q.sensor_id)].push_back(query_names_.back());
    }
    colmap_.CreateDatabase(database_, cameras_, {});
  }

  // The map side, untimed in the per-query figure: database features, the
  // vocabulary tree (from the database images only, before the queries are in),
  // pairs chosen by pose as `dnd map --source sfm` does, matched, triangulated at
  // the known poses. Returns the seconds per step.
  nlohmann::json BuildMap() {
    nlohmann::json seconds;
    Timer timer;
    Extract(db_by_camera_, "db");
    seconds["db_features"] = timer.ElapsedMs() / 1000.0;
    timer.Restart();
    colmap_.Run("vocab_tree_builder", {{"database_path", database_.string()},
                                       {"vocab_tree_path", tree().string()},
                                       {"num_visual_words", std::to_string(options_.vocab_tree_words)},
                                       {"max_num_images", std::to_string(TreeTrainImages())}});
    seconds["vocab_tree"] = timer.ElapsedMs() / 1000.0;
    const std::map<std::string, uint32_t> ids = ReadColmapImageIds(database_);
    std::vector<Rigid3d> poses;
    for (const MapImage& image : map_.images) poses.push_back(image.cam_from_world);
    const auto pairs = SelectImagePairs(static_cast<int>(poses.size()), poses, {}, PairSelectionOptions{});
    db_pairs_ = pairs.size();
    WriteColmapPairs(workspace_ / "db_pairs.txt", db_names_, pairs);
    timer.Restart();
    colmap_.Run("matches_importer", {{"database_path", database_.string()},
                                     {"match_list_path", (workspace_ / "db_pairs.txt").string()},
                                     {"match_type", "pairs"},
                                     {"SiftMatching.use_gpu", "0"},
                                     {"SiftMatching.num_threads", colmap_.NumThreadsArg()}});
    seconds["db_matching"] = timer.ElapsedMs() / 1000.0;
    ColmapModel known;
    for (const ColmapDatabaseCamera& c : cameras_) known.cameras[c.camera_id] = ColmapCamera{c.camera_id, c.camera};
    for (size_t i = 0; i < map_.images.size(); ++i) {
      ColmapImage ci;
      ci.image_id = ids.at(db_names_[i]);
      ci.camera_id = camera_of_map_.at(map_.images[i].camera_id);
      ci.name = db_names_[i];
      ci.cam_from_world = map_.images[i].cam_from_world;
      known.images[ci.image_id] = ci;
    }
    WriteColmapModel(workspace_ / "known_poses", known, ColmapFormat::kText);
    fs::create_directories(map_dir());
    timer.Restart();
    colmap_.Run("point_triangulator", {{"database_path", database_.string()},
                                       {"image_path", images_root_.string()},
                                       {"input_path", (workspace_ / "known_poses").string()},
                                       {"output_path", map_dir().string()},
                                       {"Mapper.num_threads", colmap_.NumThreadsArg()},
                                       // Its triangulator skips the images of a camera with
                                       // "bogus" parameters: TUM's k3 = 1.16 > 1 left no point.
                                       {"Mapper.max_extra_param", "1e9"}});
    seconds["triangulation"] = timer.ElapsedMs() / 1000.0;
    return seconds;
  }

  // The query side, timed: features, retrieval + matching, registration. Returns
  // ms per query per command, whole processes (start-up included), and the CPU time
  // of all three.
  nlohmann::json RegisterQueries() {
    const double cpu_start = ChildrenCpuMs();
    std::ostringstream list;
    for (const std::string& name : query_names_) list << name << "\n";
    WriteTextFile(workspace_ / "queries.txt", list.str());
    Timer timer;
    Extract(query_by_camera_, "query");
    const double features_ms = timer.ElapsedMs();
    timer.Restart();
    colmap_.Run("vocab_tree_matcher", {{"database_path", database_.string()},
                                       {"VocabTreeMatching.vocab_tree_path", tree().string()},
                                       {"VocabTreeMatching.match_list_path", (workspace_ / "queries.txt").string()},
                                       {"VocabTreeMatching.num_images", std::to_string(options_.vocab_tree_images)},
                                       {"SiftMatching.use_gpu", "0"},
                                       {"SiftMatching.num_threads", colmap_.NumThreadsArg()}});
    const double matching_ms = timer.ElapsedMs();
    timer.Restart();
    RunImageRegistrator(colmap_, database_, map_dir(), workspace_ / "registered", options_.registration);
    const double register_ms = timer.ElapsedMs();
    const double cpu_ms = ChildrenCpuMs() - cpu_start;
    const double n = static_cast<double>(queries_.size());
    return {{"feature_extractor", features_ms / n},
            {"vocab_tree_matcher", matching_ms / n},
            {"image_registrator", register_ms / n},
            {"total", (features_ms + matching_ms + register_ms) / n},
            {"total_without_features", (matching_ms + register_ms) / n},
            {"cpu_total", cpu_ms / n}};
  }

  std::vector<std::optional<Rigid3d>> Registered() const {
    return RegisteredPoses(workspace_ / "registered", query_names_);
  }

  // The database images each query was matched with (its retrieval's shortlist);
  // counts the query-query pairs the matcher also tried.
  std::vector<std::vector<int>> Shortlists(int* query_query_pairs) const {
    const std::map<std::string, uint32_t> ids = ReadColmapImageIds(database_);
    std::map<uint32_t, int> db_index, query_index;
    for (size_t i = 0; i < db_names_.size(); ++i) db_index[ids.at(db_names_[i])] = static_cast<int>(i);
    for (size_t q = 0; q < query_names_.size(); ++q) query_index[ids.at(query_names_[q])] = static_cast<int>(q);
    std::vector<std::vector<int>> shortlist(queries_.size());
    *query_query_pairs = 0;
    for (const ColmapPair& p : ReadColmapPairs(database_)) {
      for (const auto& [a, b] : {std::make_pair(p.image_id1, p.image_id2), std::make_pair(p.image_id2, p.image_id1)}) {
        if (!query_index.count(a)) continue;
        if (db_index.count(b)) {
          shortlist[query_index[a]].push_back(db_index[b]);
        } else if (a < b) {
          ++*query_query_pairs;  // both ends are queries: count the pair once
        }
      }
    }
    return shortlist;
  }

  size_t MapPoints() const { return ReadColmapModel(map_dir()).points3D.size(); }
  size_t DbPairs() const { return db_pairs_; }

 private:
  static ColmapDriverOptions DriverOptions(const ColmapOwnOptions& options) {
    ColmapDriverOptions driver;
    driver.threads = options.threads;
    return driver;
  }
  fs::path tree() const { return workspace_ / "vocab_tree.bin"; }
  // COLMAP aborts when max_num_images exceeds the database's images.
  int TreeTrainImages() const {
    const int n = static_cast<int>(map_.images.size());
    return options_.vocab_tree_train_images > 0 ? std::min(options_.vocab_tree_train_images, n) : -1;
  }
  fs::path map_dir() const { return workspace_ / "triangulated"; }

  // feature_extractor per camera, each group into its existing database camera
  // (the calibrated intrinsics, not COLMAP's guess from the image size).
  void Extract(const std::map<uint32_t, std::vector<std::string>>& groups, const std::string& side) {
    for (const auto& [camera_id, names] : groups) {
      std::ostringstream list;
      for (const std::string& name : names) list << name << "\n";
      const fs::path list_path = workspace_ / ("extract_" + side + "_" + std::to_string(camera_id) + ".txt");
      WriteTextFile(list_path, list.str());
      colmap_.Run("feature_extractor",
                  {{"database_path", database_.string()},
                   {"image_path", images_root_.string()},
                   {"image_list_path", list_path.string()},
                   {"ImageReader.existing_camera_id", std::to_string(camera_id)},
                   {"SiftExtraction.use_gpu", "0"},
                   {"SiftExtraction.num_threads", colmap_.NumThreadsArg()},
                   {"SiftExtraction.max_num_features", std::to_string(options_.max_num_features)}});
    }
  }

  const MapBundle& map_;
  const std::vector<BenchQuery>& queries_;
  ColmapOwnOptions options_;
  fs::path workspace_;
  ColmapDriver colmap_;
  fs::path database_, images_root_;
  std::vector<ColmapDatabaseCamera> cameras_;
  std::map<std::string, uint32_t> camera_of_map_;
  std::map<uint32_t, std::vector<std::string>> db_by_camera_, query_by_camera_;
  std::vector<std::string> db_names_, query_names_;
  size_t db_pairs_ = 0;
};

}  // namespace

ColmapBaselineResult ColmapOwnPipeline(const MapBundle& map, const fs::path& mapping_dir,
                                       const std::vector<BenchQuery>& queries, const ColmapOwnOptions& options,
                                       const fs::path& workspace) {
  fs::remove_all(workspace);
  fs::create_directories(workspace / "images");
  OwnPipeline pipeline(map, queries, options, workspace);
  pipeline.LayOut(mapping_dir);
  const nlohmann::json map_side_s = pipeline.BuildMap();
  const nlohmann::json ms_per_query = pipeline.RegisterQueries();

  ColmapBaselineResult result;
  result.est = pipeline.Registered();
  int query_query_pairs = 0;
  result.shortlist = pipeline.Shortlists(&query_query_pairs);
  result.json = PoseAccuracy(result.est, queries);
  result.json["per_query"] = PerQuery(result.est, queries);
  result.json["ms_per_query"] = ms_per_query;
  result.json["map_side_s"] = map_side_s;
  result.json["map_points"] = pipeline.MapPoints();
  result.json["db_pairs"] = pipeline.DbPairs();
  result.json["query_query_pairs"] = query_query_pairs;
  result.json["settings"] = {{"vocab_tree_words", options.vocab_tree_words},
                             {"vocab_tree_train_images", options.vocab_tree_train_images},
                             {"vocab_tree_images", options.vocab_tree_images},
                             {"max_num_features", options.max_num_features},
                             {"min_num_inliers", options.registration.min_num_inliers},
                             {"min_inlier_ratio", options.registration.min_inlier_ratio}};
  return result;
}

}  // namespace dnd::bench
