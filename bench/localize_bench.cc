// Localisation latency per stage (features, retrieval, matching, RANSAC,
// refinement) at 640x480 on a fixed number of threads, on the rendered room scene
// of the localisation tests (distorted TUM fr1 camera, 24 database views, novel
// query poses). Baseline in the same run: OpenCV's solvePnPRansac (+ its LM
// refinement) on the same 2D-3D matches. Prints JSON.
//
//   localize_bench [--threads 2] [--queries 20] [--checks C] [--trees T] [--max-features N] [--top-k K]
#include <algorithm>
#include <cstdio>
#include <ctime>
#include <cstring>
#include <map>
#include <numeric>
#include <set>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/calib3d.hpp>
#include <opencv2/core.hpp>
#include <tbb/global_control.h>
#include <tbb/parallel_for.h>

#include "core/timer.h"
#include "localize/localizer.h"
#include "localize/matching.h"
#include "localize/retrieval.h"
#include "tests/localize/test_scene.h"

namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}
// Process CPU time (all threads), ms: robust to other processes on a loaded machine.
double CpuMs() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

double Mean(const std::vector<double>& v) {
  return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
}

dnd::Rigid3d QueryPose(int i, int n) {
  const double yaw = 2.0 * M_PI * (i + 0.37) / n;
  const double radius = 0.5 + 0.3 * ((i * 7) % 5) / 4.0;
  return dnd::test::LookingPose(Eigen::Vector3d(radius * std::cos(yaw), radius * std::sin(yaw), 1.3 + 0.05 * (i % 4)),
                                yaw + 0.08 * ((i % 3) - 1), 0.05 + 0.05 * (i % 3));
}

}  // namespace

int main(int argc, char** argv) {
  int threads = 2, num_queries = 20;
  dnd::LocalizerOptions options;
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--queries")) num_queries = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--checks")) options.flann_checks = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--trees")) options.flann_trees = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--max-features")) options.features.max_features = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--top-k")) options.top_k = std::atoi(argv[++i]);
  }
  tbb::global_control control(tbb::global_control::max_allowed_parallelism, threads);
  cv::setNumThreads(threads);

  const dnd::test::RoomScene scene = dnd::test::RoomScene::Make(5);
  const dnd::Camera camera = dnd::test::TumFr1Camera();
  dnd::Timer map_timer;
  auto map = std::make_shared<dnd::MapBundle>(
      dnd::test::BuildRoomMap(scene, camera, dnd::test::RingPoses(24, 1.0, 1.5)));
  const double map_s = map_timer.ElapsedMs() / 1000.0;
  dnd::Timer load_timer;
  auto localizer = dnd::Localizer::Create(map, options);
  const double load_ms = load_timer.ElapsedMs();

  std::vector<cv::Mat> images(num_queries);
  std::vector<dnd::Rigid3d> gts(num_queries);
  for (int i = 0; i < num_queries; ++i) {
    gts[i] = QueryPose(i, num_queries);
    scene.Render(camera, gts[i], &images[i]);
  }

  // Latency: one query at a time, the threads available to each.
  std::map<std::string, std::vector<double>> stage_ms;
  std::vector<double> t_err, r_err;
  int registered = 0;
  std::vector<dnd::Features> features(num_queries);
  for (int i = 0; i < num_queries; ++i) {
    const dnd::LocalizationResult r = localizer->Localize(images[i], camera);
    for (const auto& [stage, ms] : r.timing_ms) stage_ms[stage].push_back(ms);
    if (r.registered) {
      ++registered;
      t_err.push_back(dnd::CenterErrorM(r.cam_from_world, gts[i]));
      r_err.push_back(dnd::RotationErrorDeg(r.cam_from_world, gts[i]));
    }
    features[i] = dnd::ExtractRootSift(images[i], options.features);
  }
  // CPU time per query: features alone, then everything after features.
  double cpu0 = CpuMs();
  for (int i = 0; i < num_queries; ++i) dnd::ExtractRootSift(images[i], options.features);
  const double cpu_features = (CpuMs() - cpu0) / num_queries;
  cpu0 = CpuMs();
  for (int i = 0; i < num_queries; ++i) localizer->LocalizeFeatures(features[i], camera);
  const double cpu_rest = (CpuMs() - cpu0) / num_queries;

  // Throughput: queries in parallel over the threads.
  dnd::Timer tp_timer;
  tbb::parallel_for(0, num_queries, [&](int i) { localizer->Localize(images[i], camera); });
  const double throughput = num_queries / (tp_timer.ElapsedMs() / 1000.0);

  // Baseline on the same 2D-3D matches: our RANSAC + refinement vs OpenCV's
  // solvePnPRansac (SOLVEPNP_AP3P minimal solver, distortion given) + solvePnPRefineLM.
  auto retrieval = dnd::LoadRetrievalIndex(*map);
  dnd::MatchingOptions mopts;
  std::vector<double> ours_ms, cv_ms, ours_t, cv_t, ours_r, cv_r;
  int cv_registered = 0, ours_registered = 0;
  cv::Mat K = cv::Mat::eye(3, 3, CV_64F);
  K.at<double>(0, 0) = camera.params[0];
  K.at<double>(1, 1) = camera.params[1];
  K.at<double>(0, 2) = camera.params[2];
  K.at<double>(1, 2) = camera.params[3];
  cv::Mat dist(1, 8, CV_64F);
  for (int k = 0; k < 8; ++k) dist.at<double>(k) = camera.params[4 + k];
  for (int i = 0; i < num_queries; ++i) {
    const auto top = retrieval->Query(features[i].descriptors, options.top_k);
    dnd::DescriptorIndex query_index(features[i].DescriptorsFloat(), dnd::DescriptorIndex::Kind::kSingleTree, mopts);
    std::vector<Eigen::Vector2d> pixels;
    std::vector<Eigen::Vector3d> points;
    std::set<int32_t> seen;
    for (const auto& m : top) {
      const dnd::MapImage& db = map->images[m.image_index];
      dnd::Features f;
      std::vector<int32_t> ids;
      std::vector<int> rows;
      for (int r = 0; r < db.descriptors.rows; ++r) if (db.point_ids[r] >= 0) rows.push_back(r);
      f.descriptors.create(rows.size(), 128, CV_8U);
      for (size_t k = 0; k < rows.size(); ++k) {
        db.descriptors.row(rows[k]).copyTo(f.descriptors.row(k));
        ids.push_back(db.point_ids[rows[k]]);
      }
      dnd::DescriptorIndex db_index(f.DescriptorsFloat(), dnd::DescriptorIndex::Kind::kRandomizedForest, mopts);
      for (const auto& dm : dnd::MatchDescriptors(query_index, db_index, mopts)) {
        if (!seen.insert(ids[dm.database_index]).second) continue;
        const auto& pt = features[i].keypoints[dm.query_index].pt;
        pixels.emplace_back(pt.x, pt.y);
        points.push_back(map->points[ids[dm.database_index]].point_in_world.cast<double>());
      }
    }
    if (pixels.size() < 10) continue;
    dnd::Timer t1;
    dnd::AbsolutePoseOptions apo;
    apo.ransac.max_error = options.max_reprojection_px;
    const auto est = dnd::EstimateAbsolutePose(camera, pixels, points, apo);
    dnd::Rigid3d pose = est.cam_from_world;
    if (est.success) {
      std::vector<Eigen::Vector2d> ip;
      std::vector<Eigen::Vector3d> iw;
      for (size_t k = 0; k < pixels.size(); ++k) if (est.inlier_mask[k]) { ip.push_back(pixels[k]); iw.push_back(points[k]); }
      dnd::PoseRefinementOptions ro;
      ro.compute_covariance = false;
      pose = dnd::RefineAbsolutePose(camera, ip, iw, pose, ro).cam_from_world;
    }
    ours_ms.push_back(t1.ElapsedMs());
    if (est.success) {
      ++ours_registered;
      ours_t.push_back(dnd::CenterErrorM(pose, gts[i]));
      ours_r.push_back(dnd::RotationErrorDeg(pose, gts[i]));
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
    const bool ok = cv::solvePnPRansac(iw, ip, K, dist, rvec, tvec, false, 10000, options.max_reprojection_px,
                                       0.9999, inliers, cv::SOLVEPNP_AP3P);
    if (ok && inliers.size() >= 4) {
      std::vector<cv::Point2f> ip2;
      std::vector<cv::Point3f> iw2;
      for (int k : inliers) { ip2.push_back(ip[k]); iw2.push_back(iw[k]); }
      cv::solvePnPRefineLM(iw2, ip2, K, dist, rvec, tvec);
    }
    cv_ms.push_back(t2.ElapsedMs());
    if (ok) {
      ++cv_registered;
      cv::Mat R;
      cv::Rodrigues(rvec, R);
      Eigen::Matrix3d Re;
      for (int a = 0; a < 3; ++a) for (int b = 0; b < 3; ++b) Re(a, b) = R.at<double>(a, b);
      const dnd::Rigid3d cv_pose = dnd::Rigid3d::FromMatrix(
          Re, Eigen::Vector3d(tvec.at<double>(0), tvec.at<double>(1), tvec.at<double>(2)));
      cv_t.push_back(dnd::CenterErrorM(cv_pose, gts[i]));
      cv_r.push_back(dnd::RotationErrorDeg(cv_pose, gts[i]));
    }
  }

  nlohmann::json out;
  out["benchmark"] = "localize";
  out["scene"] = "rendered room, 24 database views, FULL_OPENCV 640x480";
  out["threads"] = threads;
  out["options"] = {{"top_k", options.top_k}, {"flann_checks", options.flann_checks},
                    {"flann_trees", options.flann_trees}, {"max_features", options.features.max_features}};
  out["queries"] = num_queries;
  out["map_build_s"] = map_s;
  out["localizer_load_ms"] = load_ms;
  nlohmann::json stages;
  for (const auto& [stage, v] : stage_ms) stages[stage] = {{"median_ms", Median(v)}, {"mean_ms", Mean(v)}};
  out["latency_per_stage"] = stages;
  out["throughput_queries_per_s"] = throughput;
  out["cpu_ms_per_query"] = {{"features", cpu_features}, {"retrieval_to_refinement", cpu_rest},
                             {"total", cpu_features + cpu_rest}};
  out["registered"] = registered;
  out["median_t_m"] = Median(t_err);
  out["median_r_deg"] = Median(r_err);
  out["target_total_ms"] = 60.0;
  out["pnp_on_same_matches"] = {
      {"dnd_lo_ransac_p3p_ceres", {{"median_ms", Median(ours_ms)}, {"registered", ours_registered},
                                   {"median_t_m", Median(ours_t)}, {"median_r_deg", Median(ours_r)}}},
      {"opencv_solvePnPRansac_ap3p_lm", {{"median_ms", Median(cv_ms)}, {"registered", cv_registered},
                                         {"median_t_m", Median(cv_t)}, {"median_r_deg", Median(cv_r)}}}};
  std::printf("%s\n", out.dump(2).c_str());
  return 0;
}
