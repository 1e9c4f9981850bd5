// Localisation latency per stage (features, retrieval, matching, RANSAC,
// refinement, active search) at 640x480 on a fixed number of threads, and accuracy,
// for two localiser configurations in the same run: `session1` (the parameters of
// the first version: 128 FLANN checks, exact mutual check, the k images matched one
// after the other) and `default` (LocalizerOptions{}). Scenes: the rendered room of
// the localisation tests (distorted TUM fr1 camera, 24 database views, novel query
// poses; the default) or a dataset with a map (`--dataset DIR --map MAP`: DIR/query,
// DIR/query_gt, e.g. `dnd synth --preset tiny` + `dnd map --dense`, or an imported
// TUM sequence). Baselines in the same run: OpenCV's solvePnPRansac (+ its LM
// refinement) on the same 2D-3D matches as our LO-RANSAC + Ceres, and, with
// `--colmap`, COLMAP's own image_registrator on the same queries against the same
// map and dnd's shortlist (bench/common/colmap_baselines.h; docs/localize.md#colmap-baseline).
// Prints JSON. bench/localize_compare_bench compares with COLMAP's own pipeline.
// --first-octave is the queries' SIFT first octave (LocalizerOptions::features, default 0),
// --map-first-octave the rendered room map's (default -1, as `dnd map`); a loaded map
// keeps the octave it was built with (reported as map_features).
//
//   localize_bench [--threads 2] [--queries 20] [--dataset DIR --map MAP] [--colmap]
//                  [--only session1|default] [--rival|--no-rival] [--checks C] [--mutual-checks M] [--exhaustive-max-pairs P] [--trees T] [--max-features N] [--first-octave O] [--map-first-octave O] [--double-below PX] [--top-k K]
//                  [--fallback-top-k K] [--alternatives A] [--as-words W] [--as-max-distance M] [--as-rounds R] [--as-skip-inliers N]
#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <map>
#include <optional>
#include <numeric>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "bench/common/bench_queries.h"
#include "bench/common/colmap_baselines.h"
#include "core/fs.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "localize/localizer.h"
#include "localize/matching.h"
#include "localize/retrieval.h"
#include "mapping/build_map.h"
#include "tests/localize/test_scene.h"

namespace {

dnd::Rigid3d QueryPose(int i, int n) {
  const double yaw = 2.0 * M_PI * (i + 0.37) / n;
  const double radius = 0.5 + 0.3 * ((i * 7) % 5) / 4.0;
  return dnd::test::LookingPose(Eigen::Vector3d(radius * std::cos(yaw), radius * std::sin(yaw), 1.3 + 0.05 * (i % 4)),
                                yaw + 0.08 * ((i % 3) - 1), 0.05 + 0.05 * (i % 3));
}

using Query = dnd::bench::BenchQuery;
using dnd::bench::CpuMs;
using dnd::bench::LoadAverage;
using dnd::bench::Mean;
using dnd::bench::Median;

nlohmann::json Accuracy(const std::vector<std::optional<dnd::Rigid3d>>& est, const std::vector<Query>& queries) {
  return dnd::bench::PoseAccuracy(est, queries);
}

// One localiser configuration: load time, per-stage latency with one query at a
// time (each gets all threads), CPU per query, throughput with queries in
// parallel, accuracy.
nlohmann::json RunConfig(const std::shared_ptr<const dnd::MapBundle>& map, const dnd::LocalizerOptions& options,
                         const std::vector<Query>& queries, std::vector<dnd::LocalizationResult>* results_out) {
  nlohmann::json out;
  out["options"] = {{"top_k", options.retrieval.top_k},
                    {"flann_checks", options.matching.checks},
                    {"flann_mutual_checks", options.matching.mutual_checks},
                    {"flann_trees", options.matching.kdtree_count},
                    {"parallel_matching", options.parallel_matching},
                    {"exhaustive_max_pairs", options.matching.exhaustive_max_pairs},
                    {"max_features", options.features.max_features},
                    {"first_octave", options.features.first_octave},
                    {"double_below_long_side", options.features.double_below_long_side},
                    {"active_search_rounds", options.active_search.rounds},
                    {"fallback_top_k", options.retrieval.fallback_top_k},
                    {"ransac_alternatives", options.pose.ransac.max_alternatives},
                    {"active_search_words", options.active_search.words},
                    {"active_search_max_distance_m", options.active_search.max_distance_m},
                    {"active_search_skip_inliers", options.active_search.skip_inliers}};
  dnd::Timer load_timer;
  auto localizer = dnd::Localizer::Create(map, options);
  out["localizer_load_ms"] = load_timer.ElapsedMs();
  const int n = static_cast<int>(queries.size());
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<dnd::LocalizationResult> results(n);
  std::vector<dnd::Features> features(n);
  for (int i = 0; i < n; ++i) {
    results[i] = localizer->Localize(queries[i].image, queries[i].camera);
    for (const auto& [stage, ms] : results[i].timing_ms) stage_ms[stage].push_back(ms);
    features[i] = dnd::ExtractRootSift(queries[i].image, options.features);
  }
  // CPU time per query: features alone, then everything after features.
  double cpu0 = CpuMs();
  for (int i = 0; i < n; ++i) dnd::ExtractRootSift(queries[i].image, options.features);
  const double cpu_features = (CpuMs() - cpu0) / n;
  cpu0 = CpuMs();
  for (int i = 0; i < n; ++i) localizer->LocalizeFeatures(features[i], queries[i].camera);
  const double cpu_rest = (CpuMs() - cpu0) / n;
  dnd::Timer tp_timer;
  tbb::parallel_for(0, n, [&](int i) { localizer->Localize(queries[i].image, queries[i].camera); });
  out["throughput_queries_per_s"] = n / (tp_timer.ElapsedMs() / 1000.0);

  nlohmann::json stages;
  for (const auto& [stage, v] : stage_ms) stages[stage] = {{"median_ms", Median(v)}, {"mean_ms", Mean(v)}};
  out["latency_per_stage"] = stages;
  out["cpu_ms_per_query"] = {{"features", cpu_features}, {"retrieval_to_end", cpu_rest},
                             {"total", cpu_features + cpu_rest}};
  std::vector<std::optional<dnd::Rigid3d>> est(n);
  nlohmann::json per_query = nlohmann::json::array();
  for (int i = 0; i < n; ++i) {
    const dnd::LocalizationResult& r = results[i];
    nlohmann::json q = {{"query", queries[i].name}, {"registered", r.registered}, {"matches", r.num_matches},
                        {"inliers", r.num_inliers}};
    if (r.registered) {
      est[i] = r.cam_from_world;
      q["t_err_m"] = dnd::CenterErrorM(r.cam_from_world, queries[i].gt);
      q["r_err_deg"] = dnd::RotationErrorDeg(r.cam_from_world, queries[i].gt);
    } else {
      q["reason"] = r.reason;
    }
    per_query.push_back(q);
  }
  out["per_query"] = per_query;
  out["accuracy"] = Accuracy(est, queries);
  if (results_out) *results_out = std::move(results);
  return out;
}

// Our LO-RANSAC + Ceres against OpenCV's solvePnPRansac (SOLVEPNP_AP3P minimal
// solver, distortion given) + solvePnPRefineLM on the same 2D-3D matches.
nlohmann::json PnpOnSameMatches(const dnd::MapBundle& map, const dnd::LocalizerOptions& options,
                                const std::vector<Query>& queries) {
  auto retrieval = dnd::LoadRetrievalIndex(map);
  dnd::MatchingOptions mopts;
  std::vector<double> ours_ms, cv_ms;
  std::vector<std::optional<dnd::Rigid3d>> ours(queries.size()), theirs(queries.size());
  for (size_t i = 0; i < queries.size(); ++i) {
    const dnd::Camera& camera = queries[i].camera;
    const dnd::Features features = dnd::ExtractRootSift(queries[i].image, options.features);
    const auto top = retrieval->Query(features.descriptors, options.retrieval.top_k);
    const auto query_index = dnd::DescriptorIndex::ForQuery(features.DescriptorsFloat(), mopts);
    std::vector<Eigen::Vector2d> pixels;
    std::vector<Eigen::Vector3d> points;
    std::set<int32_t> seen;
    for (const auto& m : top) {
      const dnd::MapImage& db = map.images[m.image_index];
      dnd::Features f;
      std::vector<int32_t> ids;
      std::vector<int> rows;
      for (int r = 0; r < db.descriptors.rows; ++r) if (db.point_ids[r] >= 0) rows.push_back(r);
      f.descriptors.create(rows.size(), 128, CV_8U);
      for (size_t k = 0; k < rows.size(); ++k) {
        db.descriptors.row(rows[k]).copyTo(f.descriptors.row(k));
        ids.push_back(db.point_ids[rows[k]]);
      }
      const auto db_index = dnd::DescriptorIndex::ForDatabase(f.DescriptorsFloat(), mopts);
      for (const auto& dm : dnd::MatchDescriptors(*query_index, *db_index, mopts)) {
        if (!seen.insert(ids[dm.database_index]).second) continue;
        const auto& pt = features.keypoints[dm.query_index].pt;
        pixels.emplace_back(pt.x, pt.y);
        points.push_back(map.points[ids[dm.database_index]].point_in_world.cast<double>());
      }
    }
    if (pixels.size() < 10) continue;
    dnd::Timer t1;
    dnd::AbsolutePoseOptions apo;
    apo.ransac.max_error = options.pose.ransac.max_error;
    const auto est = dnd::EstimateAbsolutePose(camera, pixels, points, apo);
    if (est.success) {
      std::vector<Eigen::Vector2d> ip;
      std::vector<Eigen::Vector3d> iw;
      for (size_t k = 0; k < pixels.size(); ++k) if (est.inlier_mask[k]) { ip.push_back(pixels[k]); iw.push_back(points[k]); }
      dnd::PoseRefinementOptions ro;
      ro.compute_covariance = false;
      ours[i] = dnd::RefineAbsolutePose(camera, ip, iw, est.cam_from_world, ro).cam_from_world;
    }
    ours_ms.push_back(t1.ElapsedMs());

    cv::Mat K = cv::Mat::eye(3, 3, CV_64F), dist = cv::Mat::zeros(1, 8, CV_64F);
    const std::vector<double>& p = camera.params;
    if (camera.model == dnd::CameraModel::kSimplePinhole) {
      K.at<double>(0, 0) = K.at<double>(1, 1) = p[0];
      K.at<double>(0, 2) = p[1];
      K.at<double>(1, 2) = p[2];
    } else if (camera.model == dnd::CameraModel::kPinhole || camera.model == dnd::CameraModel::kOpenCV ||
               camera.model == dnd::CameraModel::kFullOpenCV) {
      K.at<double>(0, 0) = p[0];
      K.at<double>(1, 1) = p[1];
      K.at<double>(0, 2) = p[2];
      K.at<double>(1, 2) = p[3];
      for (size_t k = 4; k < p.size() && k < 12; ++k) dist.at<double>(k - 4) = p[k];
    } else {
      continue;  // the comparison only covers the models OpenCV shares
    }
    std::vector<cv::Point2f> ip;
    std::vector<cv::Point3f> iw;
    for (size_t k = 0; k < pixels.size(); ++k) {
      ip.emplace_back(pixels[k].x(), pixels[k].y());
      iw.emplace_back(points[k].x(), points[k].y(), points[k].z());
    }
    dnd::Timer t2;
    cv::Mat rvec, tvec;
    std::vector<int> inliers;
    const bool ok = cv::solvePnPRansac(iw, ip, K, dist, rvec, tvec, false, 10000, options.pose.ransac.max_error,
                                       0.9999, inliers, cv::SOLVEPNP_AP3P);
    if (ok && inliers.size() >= 4) {
      std::vector<cv::Point2f> ip2;
      std::vector<cv::Point3f> iw2;
      for (int k : inliers) { ip2.push_back(ip[k]); iw2.push_back(iw[k]); }
      cv::solvePnPRefineLM(iw2, ip2, K, dist, rvec, tvec);
    }
    cv_ms.push_back(t2.ElapsedMs());
    if (ok) {
      cv::Mat R;
      cv::Rodrigues(rvec, R);
      Eigen::Matrix3d Re;
      for (int a = 0; a < 3; ++a) for (int b = 0; b < 3; ++b) Re(a, b) = R.at<double>(a, b);
      theirs[i] = dnd::Rigid3d::FromMatrix(Re, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
    }
  }
  nlohmann::json ours_json = Accuracy(ours, queries), theirs_json = Accuracy(theirs, queries);
  ours_json["median_ms"] = Median(ours_ms);
  theirs_json["median_ms"] = Median(cv_ms);
  return {{"dnd_lo_ransac_p3p_ceres", ours_json}, {"opencv_solvePnPRansac_ap3p_lm", theirs_json}};
}

}  // namespace

int main(int argc, char** argv) {
  int threads = 2, num_queries = 20;
  std::string dataset, map_dir, only;
  bool with_colmap = false;
  dnd::LocalizerOptions options;
  int map_first_octave = dnd::MapBuildOptions{}.features.first_octave;
  for (int i = 1; i < argc; ++i) {
    const bool has_value = i + 1 < argc;
    if (has_value && !std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--queries")) num_queries = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--dataset")) dataset = argv[++i];
    else if (has_value && !std::strcmp(argv[i], "--map")) map_dir = argv[++i];
    else if (has_value && !std::strcmp(argv[i], "--only")) only = argv[++i];
    else if (!std::strcmp(argv[i], "--colmap")) with_colmap = true;
    else if (!std::strcmp(argv[i], "--rival")) options.verification.find_rival = true;
    else if (!std::strcmp(argv[i], "--no-rival")) options.verification.find_rival = false;
    else if (has_value && !std::strcmp(argv[i], "--checks")) options.matching.checks = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--mutual-checks")) options.matching.mutual_checks = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--exhaustive-max-pairs")) options.matching.exhaustive_max_pairs = std::atoll(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--trees")) options.matching.kdtree_count = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--max-features")) options.features.max_features = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--first-octave")) options.features.first_octave = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--map-first-octave")) map_first_octave = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--double-below")) options.features.double_below_long_side = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--top-k")) options.retrieval.top_k = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--fallback-top-k")) options.retrieval.fallback_top_k = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--alternatives")) options.pose.ransac.max_alternatives = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--as-words")) options.active_search.words = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--as-max-distance")) options.active_search.max_distance_m = std::atof(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--as-rounds")) options.active_search.rounds = std::atoi(argv[++i]);
    else if (has_value && !std::strcmp(argv[i], "--as-skip-inliers")) options.active_search.skip_inliers = std::atoi(argv[++i]);
    else {
      std::fprintf(stderr, "unknown or incomplete argument '%s'\n", argv[i]);
      return 2;
    }
  }
  if (dataset.empty() != map_dir.empty()) {
    std::fprintf(stderr, "--dataset and --map go together\n");
    return 2;
  }
  tbb::global_control control(tbb::global_control::max_allowed_parallelism, threads);
  cv::setNumThreads(threads);
  const double load_start = LoadAverage();

  nlohmann::json out;
  out["benchmark"] = "localize";
  out["threads"] = threads;
  std::shared_ptr<const dnd::MapBundle> map;
  std::vector<Query> queries;
  if (dataset.empty()) {
    const dnd::test::RoomScene scene = dnd::test::RoomScene::Make(5);
    const dnd::Camera camera = dnd::test::TumFr1Camera();
    dnd::Timer map_timer;
    dnd::FeatureOptions map_features = options.features;
    map_features.first_octave = map_first_octave;
    map = std::make_shared<dnd::MapBundle>(
        dnd::test::BuildRoomMap(scene, camera, dnd::test::RingPoses(24, 1.0, 1.5), map_features));
    out["map_features"] = {{"first_octave", map_features.first_octave},
                           {"double_below_long_side", map_features.double_below_long_side}};
    out["map_build_s"] = map_timer.ElapsedMs() / 1000.0;
    out["scene"] = "rendered room, 24 database views, FULL_OPENCV 640x480";
    for (int i = 0; i < num_queries; ++i) {
      Query q;
      q.name = "room_" + std::to_string(i);
      q.camera = camera;
      q.gt = QueryPose(i, num_queries);
      scene.Render(camera, q.gt, &q.image);
      queries.push_back(std::move(q));
    }
  } else {
    map = std::make_shared<const dnd::MapBundle>(dnd::MapBundle::Load(map_dir));
    queries = dnd::bench::LoadDatasetQueries(dataset, false);
    out["scene"] = dataset + " with map " + map_dir;
    // The map's extractor, as recorded (queries use --first-octave whatever it is).
    dnd::FeatureOptions recorded;
    if (dnd::RecordedOctaves(*map, &recorded)) {
      out["map_features"] = {{"first_octave", recorded.first_octave},
                             {"double_below_long_side", recorded.double_below_long_side}};
    }
  }
  out["queries"] = queries.size();
  out["database_images"] = map->images.size();
  if (queries.empty()) {
    std::fprintf(stderr, "no queries\n");
    return 1;
  }

  // The first version's matching parameters, on the same code.
  dnd::LocalizerOptions session1 = options;
  session1.matching.checks = 128;
  session1.matching.mutual_checks = 0;
  session1.parallel_matching = false;
  session1.matching.exhaustive_max_pairs = 0;
  nlohmann::json configs;
  if (only.empty() || only == "session1") configs["session1"] = RunConfig(map, session1, queries, nullptr);
  if (only.empty() || only == "default") configs["default"] = RunConfig(map, options, queries, nullptr);
  out["configs"] = configs;
  out["target_total_ms"] = 60.0;
  out["pnp_on_same_matches"] = PnpOnSameMatches(*map, options, queries);
  if (with_colmap) {
    out["colmap_image_registrator"] =
        dnd::bench::ColmapOnDndMap(*map, options.features, options.retrieval.top_k, queries, threads,
                                   dnd::fs::temp_directory_path() / "dnd_localize_bench_colmap")
            .json;
  }
  out["load_average"] = {{"start", load_start}, {"end", LoadAverage()}};
  std::printf("%s\n", out.dump(2).c_str());
  return 0;
}
