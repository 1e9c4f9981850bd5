// Mapping benchmark on the TUM fr1 dev frames: time per stage of `dnd map` (depth
// source, known poses; optionally the sfm source too) next to COLMAP's own CPU
// pipeline (feature_extractor + sequential_matcher + mapper) on the same mapping
// images in the same run, and the accuracy of each map the same way: the sparse
// prior (MapReprojector::Reproject, default options) at the GT poses of the held-out query frames
// against their Kinect depth, AbsRel and coverage pooled over pixels as `dnd eval
// depth` does (GT in [0.1, 10] m), with and without the visibility tests. COLMAP's
// model has its own frame and scale: it is aligned to the GT mapping poses first
// (scale from the Kinect depth, see AlignedColmapModel), its alignment error is
// reported, and its points reprojected like ours. Prints one JSON object with the
// load average before and after (the machine is shared).
// Usage: mapping_bench [TUM_DIR] [--skip-colmap] [--with-sfm] [--keep DIR]
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/SVD>
#include <nlohmann/json.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/fs.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"
#include "datasets/tum_import.h"
#include "depth/reproject_map.h"
#include "localize/retrieval.h"
#include "mapping/build_map.h"
#include "mapping/metric_alignment.h"
#include "query/map_bundle_build.h"

namespace {

using Clock = std::chrono::steady_clock;

double Seconds(Clock::time_point since) { return std::chrono::duration<double>(Clock::now() - since).count(); }

std::string LoadAverage() {
  std::ifstream in("/proc/loadavg");
  std::string one, five, fifteen;
  in >> one >> five >> fifteen;
  return one + " " + five + " " + fifteen;
}

// The sparse prior of `map` at the query frames' GT poses against their GT depth.
nlohmann::json PriorAccuracy(const dnd::MapBundle& map, const dnd::fs::path& query_gt_dir,
                             const dnd::ReprojectOptions& options = {}) {
  const dnd::Kapture gt = dnd::ReadKapture(query_gt_dir);
  const dnd::MapReprojector reprojector(map);
  double abs_rel_sum = 0;
  long pixels = 0, valid = 0;
  int frames = 0;
  for (const dnd::KaptureRecord& record : gt.records_camera) {
    const auto cam_from_world = gt.CamFromWorld(record);
    const dnd::KaptureRecord* depth_record = gt.DepthRecordFor(record);
    if (!cam_from_world || !depth_record) continue;
    const dnd::Camera& camera = gt.Sensor(record.sensor_id).camera;
    const dnd::Camera& depth_camera = gt.Sensor(depth_record->sensor_id).camera;
    const cv::Mat gt_depth = dnd::ReadKaptureDepth(dnd::RecordPath(query_gt_dir, *depth_record).string(),
                                                   depth_camera.width, depth_camera.height);
    const dnd::SparsePrior prior = reprojector.Reproject(camera, *cam_from_world, options);
    ++frames;
    for (int v = 0; v < gt_depth.rows; ++v)
      for (int u = 0; u < gt_depth.cols; ++u) {
        const float g = gt_depth.at<float>(v, u);
        if (!(g >= 0.1f && g <= 10.f)) continue;
        ++valid;
        const float p = prior.depth.at<float>(v, u);
        if (!(p > 0) || !std::isfinite(p)) continue;
        ++pixels;
        abs_rel_sum += std::abs(p - g) / g;
      }
  }
  return {{"frames", frames},
          {"pixels", pixels},
          {"abs_rel", pixels > 0 ? nlohmann::json(abs_rel_sum / pixels) : nlohmann::json()},
          {"coverage", valid > 0 ? static_cast<double>(pixels) / valid : 0.0}};
}

// Both with the default options and without the visibility tests (ReprojectOptions::test_visibility).
nlohmann::json PriorAccuracies(const dnd::MapBundle& map, const dnd::fs::path& query_gt_dir) {
  dnd::ReprojectOptions without;
  without.test_visibility = false;
  nlohmann::json out = PriorAccuracy(map, query_gt_dir);
  out["without_visibility_tests"] = PriorAccuracy(map, query_gt_dir, without);
  return out;
}

nlohmann::json Dnd(const dnd::fs::path& mapping, const dnd::fs::path& query_gt, dnd::MapSource source) {
  dnd::MapBuildOptions o;
  o.source = source;
  o.progress = false;
  dnd::MapBuildReport report;
  const auto t0 = Clock::now();
  // As `dnd map` builds it: with the localiser's retrieval index.
  dnd::MapBundle map = dnd::BuildMapBundle(mapping, o, &report);
  nlohmann::json j = report.ToJson();
  j["total_s"] = Seconds(t0);
  j["prior_at_gt_query_poses"] = PriorAccuracies(map, query_gt);
  return j;
}

int Colmap(const std::string& args, const dnd::fs::path& log) {
  return std::system(("QT_QPA_PLATFORM=offscreen colmap " + args + " >> " + log.string() + " 2>&1").c_str());
}

// COLMAP's largest model, aligned to the GT mapping poses, as a map bundle (points,
// images with keypoint -> point ids, cameras) for the same prior measurement.
nlohmann::json AlignedColmapModel(const dnd::fs::path& sparse, const dnd::fs::path& mapping,
                                  const dnd::fs::path& query_gt) {
  nlohmann::json out;
  dnd::ColmapModel model;
  for (const auto& entry : dnd::fs::directory_iterator(sparse)) {
    if (!dnd::fs::exists(entry.path() / "images.bin")) continue;
    dnd::ColmapModel candidate = dnd::ReadColmapModel(entry.path());
    if (candidate.images.size() > model.images.size()) model = std::move(candidate);
  }
  out["registered"] = model.images.size();
  out["points"] = model.points3D.size();
  if (model.images.size() < 3) return out;

  // The similarity gt_from_colmap: rotation from the poses (chordal mean of
  // R_gt^T R_colmap), scale from the Kinect depth at COLMAP's keypoints (median of
  // Kinect / COLMAP depth: camera-frame depths scale with it, whatever the rotation
  // and translation), translation from the camera centres. The motion is mostly
  // rotation, which leaves a scale from camera centres undetermined; the Kinect scale
  // is a best case for COLMAP, which cannot know it.
  const dnd::Kapture kapture = dnd::ReadKapture(mapping);
  std::vector<const dnd::ColmapImage*> images;
  std::vector<dnd::Rigid3d> cam_from_gt;
  Eigen::Matrix3d rotation_sum = Eigen::Matrix3d::Zero();
  std::vector<double> depth_ratios;
  for (const dnd::KaptureRecord& record : kapture.records_camera) {
    const dnd::ColmapImage* image = model.FindImageByName(record.path);
    const auto gt_pose = kapture.CamFromWorld(record);
    const dnd::KaptureRecord* depth_record = kapture.DepthRecordFor(record);
    if (!image || !gt_pose) continue;
    images.push_back(image);
    cam_from_gt.push_back(*gt_pose);
    rotation_sum += gt_pose->RotationMatrix().transpose() * image->cam_from_world.RotationMatrix();
    if (!depth_record) continue;
    const dnd::Camera& depth_camera = kapture.Sensor(depth_record->sensor_id).camera;
    const cv::Mat depth = dnd::ReadKaptureDepth(dnd::RecordPath(mapping, *depth_record).string(), depth_camera.width,
                                                depth_camera.height);
    for (size_t k = 0; k < image->points2D.size(); ++k) {
      const auto point = model.points3D.find(image->point3D_ids[k]);
      if (point == model.points3D.end()) continue;
      const int u = static_cast<int>(std::lround(image->points2D[k].x()));
      const int v = static_cast<int>(std::lround(image->points2D[k].y()));
      if (u < 0 || v < 0 || u >= depth.cols || v >= depth.rows) continue;
      const float kinect = depth.at<float>(v, u);
      const double z = (image->cam_from_world * point->second.point_in_world).z();
      if (kinect > 0 && z > 0) depth_ratios.push_back(kinect / z);
    }
  }
  out["alignment"] = {{"cameras", images.size()}, {"depth_samples", depth_ratios.size()}};
  if (images.size() < 3 || depth_ratios.size() < 10) return out;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(rotation_sum, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d gt_R_colmap = svd.matrixU() * svd.matrixV().transpose();
  if (gt_R_colmap.determinant() < 0) {
    Eigen::Matrix3d flip = Eigen::Matrix3d::Identity();
    flip(2, 2) = -1;
    gt_R_colmap = svd.matrixU() * flip * svd.matrixV().transpose();
  }
  std::nth_element(depth_ratios.begin(), depth_ratios.begin() + depth_ratios.size() / 2, depth_ratios.end());
  dnd::Sim3d gt_from_colmap;
  gt_from_colmap.scale = depth_ratios[depth_ratios.size() / 2];
  gt_from_colmap.rotation = Eigen::Quaterniond(gt_R_colmap);
  Eigen::Vector3d offset = Eigen::Vector3d::Zero();
  for (size_t i = 0; i < images.size(); ++i)
    offset += dnd::CameraCenterInWorld(cam_from_gt[i]) -
              gt_from_colmap.scale * (gt_R_colmap * dnd::CameraCenterInWorld(images[i]->cam_from_world));
  gt_from_colmap.translation = offset / images.size();
  double squared_m = 0, squared_deg = 0;
  for (size_t i = 0; i < images.size(); ++i) {
    const dnd::Rigid3d metric = gt_from_colmap.TransformPose(images[i]->cam_from_world);
    squared_m += (dnd::CameraCenterInWorld(metric) - dnd::CameraCenterInWorld(cam_from_gt[i])).squaredNorm();
    squared_deg += std::pow(dnd::RotationErrorDeg(metric, cam_from_gt[i]), 2);
  }
  out["alignment"]["scale"] = gt_from_colmap.scale;
  out["alignment"]["center_rms_m"] = std::sqrt(squared_m / images.size());
  out["alignment"]["rotation_rms_deg"] = std::sqrt(squared_deg / images.size());

  dnd::MapBundle map;
  for (const auto& [id, camera] : model.cameras) map.cameras[std::to_string(id)] = camera.camera;
  std::map<uint64_t, int> index_of;
  for (const auto& [id, point] : model.points3D) {
    dnd::MapPoint p;
    p.point_in_world = (gt_from_colmap * point.point_in_world).cast<float>();
    p.color = point.color;
    p.error = static_cast<float>(point.error);
    p.track_length = static_cast<uint32_t>(point.track.size());
    index_of[id] = static_cast<int>(map.points.size());
    map.points.push_back(p);
  }
  for (const auto& [id, image] : model.images) {
    dnd::MapImage mi;
    mi.name = image.name;
    mi.camera_id = std::to_string(image.camera_id);
    mi.cam_from_world = gt_from_colmap.TransformPose(image.cam_from_world);
    for (size_t k = 0; k < image.points2D.size(); ++k) {
      const auto it = index_of.find(image.point3D_ids[k]);
      if (it == index_of.end()) continue;
      mi.keypoints.emplace_back(static_cast<float>(image.points2D[k].x()), static_cast<float>(image.points2D[k].y()),
                                4.f);
      mi.point_ids.push_back(it->second);
    }
    map.images.push_back(std::move(mi));
  }
  out["prior_at_gt_query_poses"] = PriorAccuracies(map, query_gt);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  dnd::fs::path tum = "../shared/data/tum_fr1_rpy_dev";
  bool skip_colmap = false, with_sfm = false;
  dnd::fs::path keep;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--skip-colmap") {
      skip_colmap = true;
    } else if (arg == "--with-sfm") {
      with_sfm = true;
    } else if (arg == "--keep" && i + 1 < argc) {
      keep = argv[++i];
    } else if (!arg.empty() && arg[0] != '-') {
      tum = arg;
    } else {
      std::cerr << "usage: mapping_bench [TUM_DIR] [--skip-colmap] [--with-sfm] [--keep DIR]\n";
      return 2;
    }
  }
  try {
    const dnd::fs::path work = keep.empty() ? dnd::fs::temp_directory_path() / "dnd_mapping_bench" : keep;
    dnd::fs::remove_all(work);
    dnd::fs::create_directories(work);
    nlohmann::json out;
    out["data"] = tum.string();
    out["hardware_threads"] = std::thread::hardware_concurrency();
    out["load_average_before"] = LoadAverage();
    dnd::TumImportOptions import;
    import.query_every = 5;
    const dnd::TumImportReport imported = dnd::ImportTum(tum, work / "ds", import);
    out["frames"] = {{"mapping", imported.mapping_frames}, {"query", imported.query_frames}};
    const dnd::fs::path mapping = work / "ds" / "mapping", query_gt = work / "ds" / "query_gt";

    out["dnd_depth"] = Dnd(mapping, query_gt, dnd::MapSource::kDepth);
    if (with_sfm) out["dnd_sfm_known_poses"] = Dnd(mapping, query_gt, dnd::MapSource::kSfm);
    if (!skip_colmap) {
      // Baseline: COLMAP's own CPU pipeline from the mapping images alone (no poses).
      const std::string db = (work / "colmap.db").string();
      const std::string images = dnd::RecordsDataDir(mapping).string();
      const dnd::fs::path sparse = work / "colmap_sparse", log = work / "colmap.log";
      dnd::fs::create_directories(sparse);
      nlohmann::json c;
      auto t = Clock::now();
      int rc = Colmap("feature_extractor --database_path " + db + " --image_path " + images +
                          " --ImageReader.single_camera 1 --SiftExtraction.use_gpu 0",
                      log);
      c["feature_extractor_s"] = Seconds(t);
      t = Clock::now();
      rc |= Colmap("sequential_matcher --database_path " + db + " --SiftMatching.use_gpu 0", log);
      c["sequential_matcher_s"] = Seconds(t);
      t = Clock::now();
      rc |= Colmap("mapper --database_path " + db + " --image_path " + images + " --output_path " + sparse.string(),
                   log);
      c["mapper_s"] = Seconds(t);
      c["exit_status"] = rc;
      c["total_s"] = c["feature_extractor_s"].get<double>() + c["sequential_matcher_s"].get<double>() +
                     c["mapper_s"].get<double>();
      c.update(AlignedColmapModel(sparse, mapping, query_gt));
      out["colmap_cpu_pipeline"] = c;
      out["dnd_depth_time_over_colmap"] = out["dnd_depth"]["total_s"].get<double>() / c["total_s"].get<double>();
    }
    out["load_average_after"] = LoadAverage();
    std::cout << out.dump(2) << std::endl;
    if (keep.empty()) dnd::fs::remove_all(work);
  } catch (const std::exception& e) {
    std::cerr << "mapping_bench: " << e.what() << "\n";
    return 2;
  }
  return 0;
}
