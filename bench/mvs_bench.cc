// CPU MVS benchmark: ms per view at 320x240 and 640x480 with N neighbours on 2
// threads (rendered textured planes with analytic depth), printed as JSON with the
// depth accuracy. The baseline in the same run is the same PatchMatch reduced to
// its cheapest setting (1 photometric iteration, no geometric pass), which shows
// what the extra iterations buy. COLMAP's own patch_match_stereo needs CUDA, so it
// cannot be the baseline on this machine.
//
// With `--dataset DIR` (a dnd dataset: DIR/mapping with GT depth, DIR/query_gt),
// it also runs MVS on DIR/mapping at GT poses and reports per-view depth accuracy
// against the GT depth, and the fused cloud's coverage and AbsRel when projected
// (splat radius 1, nearest wins) into the DIR/query_gt frames.
//
// Usage: mvs_bench [--threads 2] [--neighbors 4] [--dataset DIR] [--max-image-size 320] [--max-views N]
//                  [--gt-points | --map MAP] [--fusion-k K] [--fusion-rel R] [--fusion-normal-deg A] [--iterations N]
//                  [--window-radius PX] [--window-step PX] [--geom-iterations N] [--geom-window-step PX]
//                  [--min-texture-std S] [--neighbor-diversity DEG] [--min-angle DEG]
//                  [--save-stereo DIR | --load-stereo DIR]
//                  [--fusion-variants k:rel,k:rel,...] [--max-seen-through N] [--seen-through-margin R]
// --save-stereo keeps the per-view maps; --load-stereo fuses saved maps instead of
// running stereo (PINHOLE datasets within --max-image-size), so fusion variants can
// be compared quickly. Every run also reports the cloud reprojected by MapReprojector::Reproject
// (what `dnd depth --method prior` projects) with and without the --map points;
// MVS_BENCH_PRIOR_OUT=DIR writes the --observed-points priors there (and to DIR_bare
// without the --map points) in the layout of `dnd depth --out`.
// --gt-points hands MVS sparse points sampled from the GT depth (ids = 10 cm voxels),
// as an SfM map would, for the depth range and neighbour choice; --map MAP hands it
// the sparse points of a map bundle instead, as `dnd map --mvs` does.
#include <tbb/global_control.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <cstring>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "core/colorize.h"
#include "core/depth_io.h"
#include "core/timer.h"
#include "datasets/kapture.h"
#include "depth/reproject_map.h"
#include "fusion/depth_fusion.h"
#include "fusion/observing_views.h"
#include "fusion/point_cloud_filter.h"
#include "mapping/map_bundle.h"
#include "mapping/mvs.h"
#include "tests/fusion/synthetic_planes.h"
#include "tests/mapping/planes_mvs_views.h"

namespace {

using dnd::MvsOptions;
using dnd::MvsResult;
using dnd::MvsView;

struct Accuracy {
  double abs_rel = 0, median_rel = 0, valid_fraction = 0, within_1pct = 0, over_10pct = 0;
  long pixels = 0;
};

Accuracy Compare(const std::vector<cv::Mat>& est, const std::vector<cv::Mat>& gt) {
  std::vector<double> rel;
  long gt_pixels = 0;
  for (size_t i = 0; i < est.size(); ++i)
    for (int y = 0; y < gt[i].rows; ++y)
      for (int x = 0; x < gt[i].cols; ++x) {
        const float g = gt[i].at<float>(y, x);
        if (!(g > 0)) continue;
        ++gt_pixels;
        const float e = est[i].at<float>(y, x);
        if (e > 0) rel.push_back(std::abs(e - g) / g);
      }
  Accuracy a;
  a.pixels = static_cast<long>(rel.size());
  if (rel.empty() || gt_pixels == 0) return a;
  double sum = 0;
  for (double r : rel) sum += r;
  a.abs_rel = sum / rel.size();
  a.valid_fraction = static_cast<double>(rel.size()) / gt_pixels;
  a.within_1pct = std::count_if(rel.begin(), rel.end(), [](double r) { return r < 0.01; }) / double(rel.size());
  a.over_10pct = std::count_if(rel.begin(), rel.end(), [](double r) { return r > 0.1; }) / double(rel.size());
  std::nth_element(rel.begin(), rel.begin() + rel.size() / 2, rel.end());
  a.median_rel = rel[rel.size() / 2];
  return a;
}

nlohmann::json ToJson(const Accuracy& a) {
  return {{"abs_rel", a.abs_rel}, {"median_rel", a.median_rel}, {"valid_fraction", a.valid_fraction},
          {"within_1pct", a.within_1pct}, {"over_10pct", a.over_10pct}, {"pixels", a.pixels}};
}

// GT depth of a view in the MVS working camera (rendered again at that camera).
nlohmann::json RunPlanes(int width, int height, int neighbors, const MvsOptions& base, const std::string& label) {
  const auto planes = dnd::test::MakePlanesScene();
  const int count = neighbors + 1;
  const auto synth = dnd::test::RenderPlanesViews(count, width, height, 0.15, planes);
  std::vector<MvsView> views = dnd::test::ToMvsViews(synth);
  MvsOptions options = base;
  options.num_neighbors = neighbors;
  options.max_image_size = std::max(width, height);
  options.fuse = false;
  dnd::Timer timer;
  const std::clock_t cpu_start = std::clock();
  const MvsResult result = ComputeMvs(views, options);
  const double ms = timer.ElapsedMs();
  const double cpu_ms = 1000.0 * (std::clock() - cpu_start) / CLOCKS_PER_SEC;
  std::vector<cv::Mat> est, gt;
  for (size_t i = 0; i < synth.size(); ++i) {
    est.push_back(result.views[i].depth);
    gt.push_back(synth[i].depth);
  }
  return {{"config", label},
          {"width", width},
          {"height", height},
          {"views", count},
          {"neighbors", neighbors},
          {"iterations", options.num_iterations},
          {"geom_iterations", options.geometric_consistency ? options.geom_iterations : 0},
          {"ms_per_view", ms / count},
          {"cpu_ms_per_view", cpu_ms / count},  // all threads; wall time depends on machine load
          {"accuracy", ToJson(Compare(est, gt))}};
}

// The query frames with GT pose and depth (DATASET/query_gt), read once per run.
struct QueryGtFrame {
  dnd::KaptureRecord record;  // the image
  std::string depth_path;     // its depth record, relative to records_data/
  dnd::Camera camera;
  dnd::Rigid3d cam_from_world;
  cv::Mat gt;                 // CV_32F metres
  cv::Mat people;             // CV_8U non-zero = person (query_gt masks); empty = none
};

// Empty when the dataset has no query_gt trajectories.
std::optional<std::vector<QueryGtFrame>> LoadQueryGt(const dnd::fs::path& root) {
  const dnd::fs::path gt_root = root / "query_gt";
  if (!dnd::fs::exists(gt_root / "sensors" / "trajectories.txt")) return std::nullopt;
  const dnd::Kapture query = dnd::ReadKapture(gt_root);
  std::vector<QueryGtFrame> frames;
  for (const auto& rec : query.records_camera) {
    const auto pose = query.CamFromWorld(rec);
    const dnd::KaptureRecord* d = query.DepthRecordFor(rec);
    if (!pose || !d) continue;
    QueryGtFrame f;
    f.record = rec;
    f.depth_path = d->path;
    f.camera = query.Sensor(rec.sensor_id).camera;
    f.cam_from_world = *pose;
    f.gt = dnd::ReadKaptureDepth(dnd::RecordPath(gt_root, *d).string(), f.camera.width, f.camera.height);
    const cv::Mat mask = dnd::ReadMaskIfPresent(gt_root, rec.path);
    if (!mask.empty()) f.people = mask > 0;
    frames.push_back(std::move(f));
  }
  return frames;
}

// The cloud as `dnd depth --method prior` sees it: MapReprojector::Reproject (its defaults) of
// `map` (the sparse points of --map, possibly none) with `dense` as its dense cloud,
// at the query GT poses, against the GT depth without person pixels (as --masks gt).
nlohmann::json EvaluateReprojectedPrior(const std::optional<std::vector<QueryGtFrame>>& frames, dnd::MapBundle map,
                                        const std::vector<dnd::FusedPoint>& dense, const std::string& write_to = "") {
  if (!frames) return {};
  map.dense.clear();
  map.dense_blocks.reset();  // the loaded index is of the cloud replaced here
  for (const auto& p : dense) map.dense.push_back({p.point_in_world, p.normal, p.color, {}});
  std::vector<cv::Mat> prior, qgt;
  const dnd::MapReprojector reprojector(map);
  for (const QueryGtFrame& f : *frames) {
    cv::Mat g = f.gt.clone();
    cv::Mat depth = reprojector.Reproject(f.camera, f.cam_from_world).depth.clone();
    if (!f.people.empty()) {
      g.setTo(0, f.people);
      depth.setTo(0, f.people);
    }
    if (!write_to.empty()) {
      // As `dnd depth` lays out its predictions, for offline analysis.
      const dnd::fs::path out = dnd::fs::path(write_to) / "sensors" / "records_data" / f.depth_path;
      dnd::fs::create_directories(out.parent_path());
      dnd::WriteKaptureDepth(out.string(), depth);
    }
    // The evaluation's GT range (dnd eval depth: 0.1 to 10 m).
    g.setTo(0, g > 10.f);
    prior.push_back(depth);
    qgt.push_back(g);
  }
  const Accuracy a = Compare(prior, qgt);
  return {{"frames", prior.size()}, {"coverage", a.valid_fraction}, {"abs_rel", a.abs_rel},
          {"median_rel", a.median_rel}, {"over_10pct", a.over_10pct}};
}

// Per-view maps saved by --save-stereo, so fusion variants can be tried without
// running stereo again.
void SaveStereo(const std::string& dir, const MvsResult& result) {
  dnd::fs::create_directories(dir);
  nlohmann::json neighbors = nlohmann::json::array();
  for (size_t i = 0; i < result.views.size(); ++i) {
    const std::string stem = dir + "/view" + std::to_string(i);
    dnd::WriteKaptureDepth(stem + "_depth.depth", result.views[i].depth);
    dnd::WriteKaptureDepth(stem + "_confidence.depth", result.views[i].confidence);
    neighbors.push_back(result.views[i].neighbors);
  }
  std::ofstream(dir + "/neighbors.json") << neighbors.dump();
}

MvsResult LoadStereo(const std::string& dir, const std::vector<MvsView>& views) {
  MvsResult result;
  nlohmann::json neighbors;
  std::ifstream(dir + "/neighbors.json") >> neighbors;
  for (size_t i = 0; i < views.size(); ++i) {
    dnd::MvsViewResult v;
    // Working camera = input camera: only PINHOLE inputs within max_image_size.
    v.camera = views[i].camera;
    v.cam_from_world = views[i].cam_from_world;
    const std::string stem = dir + "/view" + std::to_string(i);
    v.depth = dnd::ReadKaptureDepth(stem + "_depth.depth", v.camera.width, v.camera.height);
    v.confidence = dnd::ReadKaptureDepth(stem + "_confidence.depth", v.camera.width, v.camera.height);
    v.neighbors = neighbors.at(i).get<std::vector<int>>();
    v.valid_fraction = cv::countNonZero(v.depth) / static_cast<double>(v.depth.total());
    result.views.push_back(v);
  }
  return result;
}

std::vector<dnd::FusedPoint> Fuse(const MvsResult& result, const std::vector<MvsView>& views,
                                  const dnd::DepthFusionOptions& fusion, const dnd::PointCloudFilterOptions& filter,
                                  std::string* summary) {
  std::vector<dnd::FusionView> fv(result.views.size());
  for (size_t i = 0; i < fv.size(); ++i) {
    fv[i].camera = result.views[i].camera;
    fv[i].cam_from_world = result.views[i].cam_from_world;
    fv[i].depth = result.views[i].depth;
    fv[i].confidence = result.views[i].confidence;
    fv[i].neighbors = result.views[i].neighbors;
    if (views[i].image.cols == fv[i].camera.width && views[i].image.rows == fv[i].camera.height)
      fv[i].image = views[i].image;
  }
  const dnd::DepthFusionResult fused = dnd::FuseDepthMaps(fv, fusion);
  dnd::PointCloudFilterReport report;
  std::vector<dnd::FusedPoint> points = dnd::FilterPointCloud(fused.points, filter, &report);
  if (summary) *summary = fused.Summary() + "; " + report.Summary();
  return points;
}

// Experiment: the fused cloud as sparse map points observed by the views that see
// them (FusedPoint::views, fusion/observing_views.h), with stand-in keypoints, so
// that MapReprojector's visibility tests (observer directions, tangent planes,
// discs), which skip dense points, apply to them too. `image_of_view` maps view
// index -> map.images index.
dnd::MapBundle AsObservedPoints(dnd::MapBundle map, const std::vector<dnd::FusedPoint>& points,
                                const MvsResult& result, const std::vector<int>& image_of_view) {
  map.dense.clear();
  map.dense_blocks.reset();
  std::vector<std::vector<cv::KeyPoint>> extra_keypoints(map.images.size());
  std::vector<std::vector<int32_t>> extra_ids(map.images.size());
  for (const auto& p : points) {
    const int id = static_cast<int>(map.points.size());
    int observers = 0;
    for (int i : p.views) {
      if (image_of_view[i] < 0) continue;
      const auto& v = result.views[i];
      const Eigen::Vector3d pc = v.cam_from_world * p.point_in_world.cast<double>();
      const Eigen::Vector2d px = v.camera.ImgFromCam(pc);
      extra_keypoints[image_of_view[i]].emplace_back(static_cast<float>(px.x()), static_cast<float>(px.y()), 1.f);
      extra_ids[image_of_view[i]].push_back(id);
      ++observers;
    }
    dnd::MapPoint mp;
    mp.point_in_world = p.point_in_world;
    mp.color = p.color;
    mp.track_length = static_cast<uint32_t>(observers);
    map.points.push_back(mp);
  }
  for (size_t k = 0; k < map.images.size(); ++k) {
    auto& im = map.images[k];
    im.keypoints.insert(im.keypoints.end(), extra_keypoints[k].begin(), extra_keypoints[k].end());
    im.point_ids.insert(im.point_ids.end(), extra_ids[k].begin(), extra_ids[k].end());
    cv::Mat extra(static_cast<int>(extra_ids[k].size()), 128, CV_8U, cv::Scalar(0));
    if (im.descriptors.empty()) im.descriptors = extra;
    else if (!extra.empty()) cv::vconcat(im.descriptors, extra, im.descriptors);
  }
  return map;
}

struct DatasetRun {
  std::string dir, map_dir, save_stereo, load_stereo;
  int max_views = 0;
  bool gt_points = false;
  bool observed_points = false;  // also reproject the cloud as observed sparse points
  // Fusion variants "k:relative_error" tried on the same maps (reprojected prior each).
  std::vector<std::pair<int, double>> fusion_variants;
};

nlohmann::json RunDataset(const DatasetRun& run, const MvsOptions& options) {
  const std::string& dir = run.dir;
  const std::string& map_dir = run.map_dir;
  const int max_views = run.max_views;
  const bool gt_points = run.gt_points;
  const dnd::fs::path root(dir);
  // --map: the sparse points of a map bundle, as `dnd map --mvs` hands them over.
  dnd::MapBundle map;
  std::map<std::string, const dnd::MapImage*> map_images;
  if (!map_dir.empty()) {
    map = dnd::MapBundle::Load(map_dir);
    for (const auto& im : map.images) map_images[im.name] = &im;
  }
  const dnd::fs::path mapping_root = root / "mapping";
  const dnd::Kapture mapping = dnd::ReadKapture(mapping_root);
  std::vector<MvsView> views;
  std::vector<cv::Mat> gt_depth;
  for (const auto& rec : mapping.records_camera) {
    const auto pose = mapping.CamFromWorld(rec);
    if (!pose) continue;
    if (max_views > 0 && static_cast<int>(views.size()) >= max_views) break;
    MvsView v;
    v.name = rec.path;
    v.image = dnd::ReadImage(dnd::RecordPath(mapping_root, rec).string());
    v.camera = mapping.Sensor(rec.sensor_id).camera;
    v.cam_from_world = *pose;
    const dnd::KaptureRecord* d = mapping.DepthRecordFor(rec);
    gt_depth.push_back(d ? dnd::ReadKaptureDepth(dnd::RecordPath(mapping_root, *d).string(), v.camera.width,
                                                 v.camera.height)
                         : cv::Mat());
    if (auto it = map_images.find(rec.path); it != map_images.end()) {
      const dnd::MapImage& mi = *it->second;
      for (size_t k = 0; k < mi.point_ids.size(); ++k)
        if (mi.point_ids[k] >= 0) {
          v.points_in_world.push_back(map.points[mi.point_ids[k]].point_in_world.cast<double>());
          v.point_ids.push_back(mi.point_ids[k]);
        }
    } else if (gt_points && !gt_depth.back().empty()) {
      // Stand-in for SfM tracks: GT surface points on a 16 px grid, identified by
      // their 10 cm voxel, so views that see the same voxel share a "point".
      const cv::Mat& g = gt_depth.back();
      const dnd::Rigid3d world_from_cam = v.cam_from_world.Inverse();
      for (int y = 8; y < g.rows; y += 16)
        for (int x = 8; x < g.cols; x += 16) {
          const float z = g.at<float>(y, x);
          if (!(z > 0)) continue;
          const Eigen::Vector3d p = world_from_cam * (v.camera.CamFromImg(Eigen::Vector2d(x, y)) * z);
          const Eigen::Vector3i c = (p / 0.1).array().floor().cast<int>();
          v.points_in_world.push_back(p);
          v.point_ids.push_back((static_cast<int64_t>(c.x() + 1000) * 2000 + (c.y() + 1000)) * 2000 + (c.z() + 1000));
        }
    }
    views.push_back(v);
  }
  dnd::Timer timer;
  MvsResult result;
  if (!run.load_stereo.empty()) {
    result = LoadStereo(run.load_stereo, views);
    std::string summary;
    result.points = Fuse(result, views, options.fusion, options.filter, &summary);
    std::vector<dnd::FusionView> fv(result.views.size());
    for (size_t i = 0; i < fv.size(); ++i) {
      fv[i].camera = result.views[i].camera;
      fv[i].cam_from_world = result.views[i].cam_from_world;
      fv[i].depth = result.views[i].depth;
    }
    if (options.max_seen_through >= 0) {
      const std::vector<int> seen = dnd::CountSeenThrough(fv, options.seen_through_margin, result.points);
      std::vector<dnd::FusedPoint> kept;
      for (size_t k = 0; k < result.points.size(); ++k)
        if (seen[k] <= options.max_seen_through) kept.push_back(result.points[k]);
      std::fprintf(stderr, "free-space test: %zu of %zu points seen through by > %d views\n",
                   result.points.size() - kept.size(), result.points.size(), options.max_seen_through);
      result.points = std::move(kept);
    }
    dnd::AttachObservingViews(fv, options.fusion.max_relative_depth_error, &result.points);
    std::fprintf(stderr, "loaded stereo from %s; %s\n", run.load_stereo.c_str(), summary.c_str());
  } else {
    result = ComputeMvs(views, options);
  }
  const double seconds = timer.ElapsedMs() / 1000.0;
  if (!run.save_stereo.empty()) SaveStereo(run.save_stereo, result);
  // Per-view accuracy (GT resized to the working resolution with nearest samples).
  std::vector<cv::Mat> est, gt;
  for (size_t i = 0; i < views.size(); ++i) {
    if (gt_depth[i].empty()) continue;
    cv::Mat g;
    cv::resize(gt_depth[i], g, result.views[i].depth.size(), 0, 0, cv::INTER_NEAREST);
    est.push_back(result.views[i].depth);
    gt.push_back(g);
    // Optional previews for a look at the maps: MVS_BENCH_DUMP=folder.
    if (const char* dump = std::getenv("MVS_BENCH_DUMP")) {
      cv::Mat row;
      cv::Mat img;
      cv::resize(views[i].image, img, g.size(), 0, 0, cv::INTER_AREA);
      dnd::ColorizeOptions c;
      c.legend = false;
      c.min_value = 0.5;
      c.max_value = 15.0;
      cv::hconcat(std::vector<cv::Mat>{img, dnd::ColorizeDepth(result.views[i].depth, c), dnd::ColorizeDepth(g, c)}, row);
      dnd::WriteImage(std::string(dump) + "/view" + std::to_string(i) + ".png", row);
      // Raw float32 maps for offline analysis (kapture .depth layout).
      const std::string stem = std::string(dump) + "/view" + std::to_string(i);
      dnd::WriteKaptureDepth(stem + "_est.depth", result.views[i].depth);
      dnd::WriteKaptureDepth(stem + "_gt.depth", g);
      dnd::WriteKaptureDepth(stem + "_conf.depth", result.views[i].confidence);
      cv::Mat gray;
      cv::cvtColor(img, gray, cv::COLOR_BGR2GRAY);
      dnd::WriteImage(stem + "_gray.png", gray);
    }
  }
  // Upper bound for the fusion: the GT depth maps fused with the same neighbours.
  std::string gt_fusion;
  if (est.size() == views.size()) {
    std::vector<dnd::FusionView> fv(views.size());
    for (size_t i = 0; i < views.size(); ++i) {
      fv[i].camera = result.views[i].camera;
      fv[i].cam_from_world = result.views[i].cam_from_world;
      fv[i].depth = gt[i];
      fv[i].neighbors = result.views[i].neighbors;
    }
    gt_fusion = dnd::FuseDepthMaps(fv, options.fusion).Summary();
  }
  std::vector<int> neighbor_counts;
  std::vector<std::vector<int>> all_neighbors;
  for (const auto& v : result.views) {
    neighbor_counts.push_back(static_cast<int>(v.neighbors.size()));
    all_neighbors.push_back(v.neighbors);
  }
  nlohmann::json out_cloud;
  nlohmann::json out = {{"dataset", dir},
                        {"gt_fusion_same_neighbors", gt_fusion},
                        {"neighbors_per_view", neighbor_counts},
                        {"neighbors", all_neighbors},
                        {"views", views.size()},
                        {"seconds", seconds},
                        {"seconds_stereo", result.seconds_stereo},
                        {"seconds_fusion", result.seconds_fusion},
                        {"points", result.points.size()},
                        {"summary", result.Summary()},
                        {"filter", result.filter.Summary()},
                        {"fusion", result.fusion.Summary()},
                        {"per_view_depth", ToJson(Compare(est, gt))}};

  // Cloud accuracy: a point is on a surface when some mapping view's GT depth
  // passes through it (relative distance along that view's ray).
  {
    std::vector<double> best_rel;
    for (const auto& p : result.points) {
      double best = 1e9;
      for (size_t i = 0; i < views.size(); ++i) {
        if (gt_depth[i].empty()) continue;
        const Eigen::Vector3d pc = views[i].cam_from_world * p.point_in_world.cast<double>();
        if (pc.z() < 0.1) continue;
        const Eigen::Vector2d px = views[i].camera.ImgFromCam(pc);
        const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
        if (u < 0 || v < 0 || u >= gt_depth[i].cols || v >= gt_depth[i].rows) continue;
        const float g = gt_depth[i].at<float>(v, u);
        if (g > 0) best = std::min(best, std::abs(pc.z() - g) / g);
      }
      best_rel.push_back(best);
    }
    if (!best_rel.empty()) {
      const double n = static_cast<double>(best_rel.size());
      std::sort(best_rel.begin(), best_rel.end());
      out_cloud = {{"median_rel_to_nearest_gt_surface", best_rel[best_rel.size() / 2]},
                   {"within_1pct", std::count_if(best_rel.begin(), best_rel.end(), [](double r) { return r < 0.01; }) / n},
                   {"over_5pct", std::count_if(best_rel.begin(), best_rel.end(), [](double r) { return r > 0.05; }) / n}};
    }
  }

  // The cloud as a depth prior at the query GT poses.
  out["cloud_accuracy"] = out_cloud;
  const auto query_gt = LoadQueryGt(root);
  if (query_gt) {
    std::vector<cv::Mat> prior, qgt;
    for (const QueryGtFrame& f : *query_gt) {
      const dnd::Camera& cam = f.camera;
      cv::Mat g = f.gt.clone();
      // People are not in the map; their pixels say nothing about the map's accuracy.
      if (!f.people.empty()) g.setTo(0, f.people);
      cv::Mat depth(cam.height, cam.width, CV_32FC1, cv::Scalar(0));
      for (const auto& p : result.points) {
        const Eigen::Vector3d pc = f.cam_from_world * p.point_in_world.cast<double>();
        if (pc.z() < 0.1) continue;
        const Eigen::Vector2d px = cam.ImgFromCam(pc);
        const int u = static_cast<int>(std::lround(px.x())), v = static_cast<int>(std::lround(px.y()));
        for (int dy = -1; dy <= 1; ++dy)
          for (int dx = -1; dx <= 1; ++dx) {
            const int x = u + dx, y = v + dy;
            if (x < 0 || y < 0 || x >= cam.width || y >= cam.height) continue;
            float& z = depth.at<float>(y, x);
            if (z == 0 || pc.z() < z) z = static_cast<float>(pc.z());
          }
      }
      // Points seen through a surface are dropped as depth/reproject_map.cc does
      // (its defaults: 7 px window, 10 % behind the local minimum).
      cv::Mat for_min = depth.clone();
      for_min.setTo(1e9, depth == 0);
      cv::Mat local_min;
      cv::erode(for_min, local_min, cv::getStructuringElement(cv::MORPH_RECT, {7, 7}));
      depth.setTo(0, depth > 1.1 * local_min);
      if (const char* dump = std::getenv("MVS_BENCH_DUMP")) {
        dnd::ColorizeOptions c;
        c.legend = false;
        c.min_value = 0.5;
        c.max_value = 15.0;
        cv::Mat row, err(depth.size(), CV_8UC3, cv::Scalar(0, 0, 0));
        for (int y = 0; y < depth.rows; ++y)
          for (int x = 0; x < depth.cols; ++x) {
            const float z = depth.at<float>(y, x), gz = g.at<float>(y, x);
            if (z > 0 && gz > 0)
              err.at<cv::Vec3b>(y, x) = std::abs(z - gz) > 0.1 * gz ? (z > gz ? cv::Vec3b(0, 0, 255) : cv::Vec3b(255, 0, 0))
                                                                   : cv::Vec3b(0, 255, 0);
          }
        cv::hconcat(std::vector<cv::Mat>{dnd::ReadImage(dnd::RecordPath(root / "query", f.record).string()), dnd::ColorizeDepth(depth, c),
                                         dnd::ColorizeDepth(g, c), err},
                    row);
        dnd::WriteImage(std::string(dump) + "/query" + std::to_string(prior.size()) + ".png", row);
      }
      prior.push_back(depth);
      qgt.push_back(g);
    }
    const Accuracy a = Compare(prior, qgt);
    out["query_prior_static"] = {{"frames", prior.size()}, {"coverage", a.valid_fraction}, {"abs_rel", a.abs_rel},
                                 {"median_rel", a.median_rel}, {"over_10pct", a.over_10pct}, {"splat_radius", 1},
                                 {"note", "person pixels (query_gt masks) excluded; see-through filter 7 px / 10 %"}};
  }
  out["query_prior_reprojected"] = {{"map_and_dense", EvaluateReprojectedPrior(query_gt, map, result.points)},
                                    {"map_only", EvaluateReprojectedPrior(query_gt, map, {})}};
  if (run.observed_points && !map.images.empty()) {
    std::vector<int> image_of_view(views.size(), -1);
    for (size_t i = 0; i < views.size(); ++i)
      for (size_t k = 0; k < map.images.size(); ++k)
        if (map.images[k].name == views[i].name) image_of_view[i] = static_cast<int>(k);
    dnd::Timer t;
    out["query_prior_reprojected"]["map_and_cloud_as_observed_points"] =
        EvaluateReprojectedPrior(query_gt, AsObservedPoints(map, result.points, result, image_of_view), {},
                                 std::getenv("MVS_BENCH_PRIOR_OUT") ? std::getenv("MVS_BENCH_PRIOR_OUT") : "");
    out["query_prior_reprojected"]["seconds_observed_points"] = t.ElapsedMs() / 1000.0;
    // The same without the --map points (their own errors aside).
    dnd::MapBundle bare = map;
    bare.points.clear();
    for (auto& im : bare.images) std::fill(im.point_ids.begin(), im.point_ids.end(), -1);
    out["query_prior_reprojected"]["cloud_as_observed_points"] =
        EvaluateReprojectedPrior(query_gt, AsObservedPoints(bare, result.points, result, image_of_view), {},
                                 std::getenv("MVS_BENCH_PRIOR_OUT") ? std::getenv("MVS_BENCH_PRIOR_OUT") + std::string("_bare") : "");
  }
  for (const auto& [k, rel] : run.fusion_variants) {
    dnd::DepthFusionOptions fusion = options.fusion;
    fusion.min_consistent_views = k;
    fusion.max_relative_depth_error = rel;
    std::string summary;
    const std::vector<dnd::FusedPoint> points = Fuse(result, views, fusion, options.filter, &summary);
    out["fusion_variants"].push_back({{"k", k},
                                      {"max_relative_depth_error", rel},
                                      {"points", points.size()},
                                      {"summary", summary},
                                      {"map_and_dense", EvaluateReprojectedPrior(query_gt, map, points)},
                                      {"dense_only", EvaluateReprojectedPrior(query_gt, dnd::MapBundle{}, points)}});
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  int threads = 2, neighbors = 4, max_image_size = 320, max_views = 0;
  std::string dataset;
  DatasetRun run;
  bool skip_planes = false, gt_points = false;
  int fusion_k = 0, iterations = 0, window_radius = 0, window_step = 0, geom_iterations = -1, geom_window_step = -1;
  double min_texture_std = -1, seen_through_margin = -1, neighbor_diversity = -1, min_angle = -1;
  int max_seen_through = -2;
  double fusion_rel = 0, fusion_normal = 0;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string { return i + 1 < argc ? argv[++i] : ""; };
    if (a == "--threads") threads = std::stoi(next());
    else if (a == "--neighbors") neighbors = std::stoi(next());
    else if (a == "--dataset") dataset = next();
    else if (a == "--max-image-size") max_image_size = std::stoi(next());
    else if (a == "--skip-planes") skip_planes = true;
    else if (a == "--gt-points") gt_points = true;
    else if (a == "--map") run.map_dir = next();
    else if (a == "--save-stereo") run.save_stereo = next();
    else if (a == "--observed-points") run.observed_points = true;
    else if (a == "--load-stereo") run.load_stereo = next();
    else if (a == "--fusion-variants") {
      // "k:rel,k:rel"
      std::string list = next();
      for (size_t pos = 0; pos < list.size();) {
        const size_t comma = std::min(list.find(',', pos), list.size());
        const std::string item = list.substr(pos, comma - pos);
        const size_t colon = item.find(':');
        if (colon != std::string::npos) run.fusion_variants.emplace_back(std::stoi(item.substr(0, colon)), std::stod(item.substr(colon + 1)));
        pos = comma + 1;
      }
    }
    else if (a == "--max-views") max_views = std::stoi(next());
    else if (a == "--fusion-k") fusion_k = std::stoi(next());
    else if (a == "--fusion-rel") fusion_rel = std::stod(next());
    else if (a == "--fusion-normal-deg") fusion_normal = std::stod(next());
    else if (a == "--iterations") iterations = std::stoi(next());
    else if (a == "--window-radius") window_radius = std::stoi(next());
    else if (a == "--window-step") window_step = std::stoi(next());
    else if (a == "--geom-iterations") geom_iterations = std::stoi(next());
    else if (a == "--geom-window-step") geom_window_step = std::stoi(next());
    else if (a == "--min-texture-std") min_texture_std = std::stod(next());
    else if (a == "--neighbor-diversity") neighbor_diversity = std::stod(next());
    else if (a == "--min-angle") min_angle = std::stod(next());
    else if (a == "--max-seen-through") max_seen_through = std::stoi(next());
    else if (a == "--seen-through-margin") seen_through_margin = std::stod(next());
    else {
      std::fprintf(stderr, "usage: mvs_bench [--threads N] [--neighbors N] [--dataset DIR] [--max-image-size PX] [--max-views N] [--gt-points] [--skip-planes]\n");
      return 2;
    }
  }
  tbb::global_control control(tbb::global_control::max_allowed_parallelism, threads);
  cv::setNumThreads(threads);
  nlohmann::json out = {{"threads", threads}};
  MvsOptions defaults;
  MvsOptions cheapest = defaults;
  cheapest.num_iterations = 1;
  cheapest.geometric_consistency = false;
  if (!skip_planes) {
    for (auto [w, h] : {std::pair{320, 240}, std::pair{640, 480}}) {
      out["planes"].push_back(RunPlanes(w, h, neighbors, defaults, "default"));
      out["planes"].push_back(RunPlanes(w, h, neighbors, cheapest, "baseline_1_iteration_no_geometric"));
    }
  }
  if (!dataset.empty()) {
    MvsOptions options = defaults;
    options.max_image_size = max_image_size;
    if (fusion_k > 0) options.fusion.min_consistent_views = fusion_k;
    if (fusion_rel > 0) options.fusion.max_relative_depth_error = fusion_rel;
    if (fusion_normal > 0) options.fusion.max_normal_angle_deg = fusion_normal;
    if (iterations > 0) options.num_iterations = iterations;
    if (window_radius > 0) options.window_radius = window_radius;
    if (window_step > 0) options.window_step = window_step;
    if (geom_iterations >= 0) options.geom_iterations = geom_iterations;
    if (geom_window_step >= 0) options.geom_window_step = geom_window_step;
    if (min_texture_std >= 0) options.min_texture_std = min_texture_std;
    if (neighbor_diversity >= 0) options.neighbor_diversity_deg = neighbor_diversity;
    if (min_angle >= 0) options.min_triangulation_angle_deg = min_angle;
    if (max_seen_through >= -1) options.max_seen_through = max_seen_through;
    if (seen_through_margin > 0) options.seen_through_margin = seen_through_margin;
    run.dir = dataset;
    run.max_views = max_views;
    run.gt_points = gt_points;
    out["dataset"] = RunDataset(run, options);
  }
  std::printf("%s\n", out.dump(2).c_str());
  return 0;
}
