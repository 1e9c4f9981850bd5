#include "mapping/build_map.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <memory>
#include <numeric>
#include <set>
#include <sstream>
#include <thread>

#include <fmt/format.h>
#include <Eigen/Eigenvalues>
#include <opencv2/imgproc.hpp>
#include <tbb/parallel_for.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "core/timer.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"

namespace dnd {
namespace {

// One database image while the map is being built.
struct BuildImage {
  const KaptureRecord* record = nullptr;
  fs::path image_path;
  std::string camera_id;
  Rigid3d cam_from_world;   // known pose (or identity when unknown)
  bool has_pose = false;
  Features features;
  std::vector<Eigen::Matrix<uint8_t, 3, 1>> keypoint_colors;  // RGB per keypoint
  LiftedKeypoints lifted;   // --source depth
  fs::path depth_path;      // --source depth
  int depth_width = 0, depth_height = 0;
  TransientView transient_view;  // --source depth, the transient test's copy of the depth
  cv::Mat mover_mask;            // CV_8UC1 at the depth's size, 255 = transient; may be empty
};

class StageClock {
 public:
  explicit StageClock(std::vector<std::pair<std::string, double>>* stages) : stages_(stages) {}
  void Done(const std::string& stage) {
    stages_->push_back({stage, timer_.ElapsedMs() / 1000.0});
    timer_.Restart();
  }

 private:
  std::vector<std::pair<std::string, double>>* stages_;
  Timer timer_;
};

// The PINHOLE camera COLMAP sees for a (possibly distorted) dnd camera: same linear
// part, no distortion. Keypoints are moved into it through the camera model.
Camera PinholeFor(const Camera& camera) {
  return Camera::Pinhole(camera.width, camera.height, camera.FocalX(), camera.FocalY(), camera.PrincipalX(),
                         camera.PrincipalY());
}

cv::KeyPoint UndistortKeypoint(const cv::KeyPoint& kp, const Camera& camera, const Camera& pinhole) {
  if (!camera.HasDistortion()) return kp;
  const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(kp.pt.x, kp.pt.y));
  const Eigen::Vector2d uv = pinhole.ImgFromCam(ray);
  cv::KeyPoint out = kp;
  out.pt = cv::Point2f(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
  return out;
}

// Temporary COLMAP workspace, removed on destruction unless the user chose one.
class Workspace {
 public:
  explicit Workspace(const fs::path& chosen) {
    if (!chosen.empty()) {
      path_ = chosen;
      keep_ = true;
    } else {
      static std::atomic<int> counter{0};
      path_ = fs::temp_directory_path() /
              fmt::format("dnd_colmap_{}_{}", static_cast<long>(::getpid()), counter++);
      std::error_code ec;
      fs::remove_all(path_, ec);
    }
    fs::create_directories(path_);
  }
  ~Workspace() {
    if (!keep_) {
      std::error_code ec;
      fs::remove_all(path_, ec);
    }
  }
  const fs::path& path() const { return path_; }

 private:
  fs::path path_;
  bool keep_ = false;
};

// The sensor depth of `im` for --dense fusion, with the readings inside its person
// mask (grown) set to 0 when options.person_masks is on and the mask file exists.
cv::Mat ReadMappingDepth(const BuildImage& im, const fs::path& kapture_dir, const MapBuildOptions& options) {
  cv::Mat depth = ReadKaptureDepth(im.depth_path.string(), im.depth_width, im.depth_height);
  if (!im.mover_mask.empty()) {
    cv::Mat mover = im.mover_mask;
    if (mover.size() != depth.size()) cv::resize(mover, mover, depth.size(), 0, 0, cv::INTER_NEAREST);
    depth.setTo(0.f, mover);
  }
  if (!options.person_masks) return depth;
  const cv::Mat mask = ReadMaskIfPresent(kapture_dir, im.record->path);
  if (mask.empty()) return depth;
  cv::Mat person = mask > 0;
  if (person.size() != depth.size()) cv::resize(person, person, depth.size(), 0, 0, cv::INTER_NEAREST);
  if (options.person_mask_grow_px > 0) {
    const int k = 2 * options.person_mask_grow_px + 1;
    cv::dilate(person, person, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  }
  depth.setTo(0.f, person);
  return depth;
}

void ExtractFeatures(std::vector<BuildImage>* images, const Kapture& kapture, bool lift,
                     const MapBuildOptions& options) {
  ProgressBar bar(lift ? "features + depth lifting" : "features", images->size());
  tbb::parallel_for(size_t{0}, images->size(), [&](size_t i) {
    BuildImage& im = (*images)[i];
    const cv::Mat image = ReadImage(im.image_path.string());
    const Camera& camera = kapture.Sensor(im.camera_id).camera;
    if (image.cols != camera.width || image.rows != camera.height)
      throw InputError(im.image_path.string(), 0,
                       fmt::format("image is {}x{} but camera {} is {}x{}", image.cols, image.rows, im.camera_id,
                                   camera.width, camera.height));
    im.features = ExtractRootSift(image, options.features);
    im.keypoint_colors.resize(im.features.keypoints.size());
    for (size_t k = 0; k < im.features.keypoints.size(); ++k) {
      const cv::Point2f& p = im.features.keypoints[k].pt;
      const int x = std::clamp(static_cast<int>(std::lround(p.x)), 0, image.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(p.y)), 0, image.rows - 1);
      if (image.channels() == 3) {
        const cv::Vec3b bgr = image.at<cv::Vec3b>(y, x);
        im.keypoint_colors[k] << bgr[2], bgr[1], bgr[0];
      } else {
        const uint8_t g = image.at<uint8_t>(y, x);
        im.keypoint_colors[k] << g, g, g;
      }
    }
    if (lift) {
      const cv::Mat depth = ReadKaptureDepth(im.depth_path.string(), im.depth_width, im.depth_height);
      im.lifted = LiftKeypoints(im.features.keypoints, image, depth, camera, im.cam_from_world, options.depth);
      if (options.remove_transients) {
        const Camera depth_camera =
            depth.cols == camera.width && depth.rows == camera.height ? camera : camera.Scaled(depth.cols, depth.rows);
        im.transient_view = MakeTransientView(depth_camera, im.cam_from_world, depth, options.transients);
      }
    }
    bar.Tick();
  });
}

// Mean colour of a track from the keypoints' colours.
Eigen::Matrix<uint8_t, 3, 1> TrackColor(const std::vector<BuildImage>& images,
                                        const std::vector<std::pair<int, int>>& obs) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto& [i, k] : obs) sum += images[i].keypoint_colors[k].cast<double>();
  if (obs.empty()) return Eigen::Matrix<uint8_t, 3, 1>::Zero();
  return (sum / static_cast<double>(obs.size())).array().round().cast<uint8_t>();
}

struct SfmOutput {
  std::vector<MapPoint> points;
  std::vector<std::vector<int32_t>> point_ids;  // per build image
  std::vector<char> registered;                 // per build image: in COLMAP's model
  std::vector<Rigid3d> cam_from_world;          // per build image (metric)
};

SfmOutput RunSfm(std::vector<BuildImage>& images, const Kapture& kapture, const fs::path& kapture_dir, bool known,
                 const std::vector<std::pair<int, int>>& pairs, const MapBuildOptions& options,
                 MapBuildReport* report, StageClock* clock) {
  Workspace ws(options.workspace);
  ColmapDriverOptions colmap_options = options.colmap;
  colmap_options.threads = options.threads;
  ColmapDriver colmap(colmap_options, ws.path());
  const fs::path database = ws.path() / "database.db";

  // Cameras: one COLMAP camera per kapture sensor used, PINHOLE.
  std::map<std::string, uint32_t> colmap_camera_of;
  std::vector<ColmapDatabaseCamera> db_cameras;
  for (const BuildImage& im : images)
    if (!colmap_camera_of.count(im.camera_id)) {
      const uint32_t id = static_cast<uint32_t>(db_cameras.size() + 1);
      colmap_camera_of[im.camera_id] = id;
      db_cameras.push_back({id, PinholeFor(kapture.Sensor(im.camera_id).camera)});
    }
  std::vector<ColmapDatabaseImage> db_images(images.size());
  std::vector<std::string> names(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    const BuildImage& im = images[i];
    const Camera& camera = kapture.Sensor(im.camera_id).camera;
    const Camera& pinhole = db_cameras[colmap_camera_of[im.camera_id] - 1].camera;
    ColmapDatabaseImage& d = db_images[i];
    d.image_id = static_cast<uint32_t>(i + 1);
    d.camera_id = colmap_camera_of[im.camera_id];
    d.name = im.record->path;
    names[i] = d.name;
    d.keypoints.reserve(im.features.keypoints.size());
    for (const cv::KeyPoint& kp : im.features.keypoints) d.keypoints.push_back(UndistortKeypoint(kp, camera, pinhole));
    d.descriptors = im.features.descriptors;
  }
  colmap.CreateDatabase(database, db_cameras, db_images);
  const fs::path pairs_file = ws.path() / "pairs.txt";
  WriteColmapPairs(pairs_file, names, pairs);
  clock->Done("colmap_import");

  colmap.Run("matches_importer", {{"database_path", database.string()},
                                  {"match_list_path", pairs_file.string()},
                                  {"match_type", "pairs"},
                                  {"SiftMatching.use_gpu", "0"},
                                  {"SiftMatching.num_threads", colmap.NumThreadsArg()}});
  clock->Done("colmap_matching");

  const fs::path image_root = RecordsDataDir(kapture_dir);
  fs::path model_dir;
  if (known) {
    ColmapModel input;
    for (const ColmapDatabaseCamera& c : db_cameras) input.cameras[c.camera_id] = ColmapCamera{c.camera_id, c.camera};
    for (size_t i = 0; i < images.size(); ++i) {
      ColmapImage ci;
      ci.image_id = db_images[i].image_id;
      ci.camera_id = db_images[i].camera_id;
      ci.name = db_images[i].name;
      ci.cam_from_world = images[i].cam_from_world;
      input.images[ci.image_id] = ci;
    }
    const fs::path in_dir = ws.path() / "known_poses";
    WriteColmapModel(in_dir, input, ColmapFormat::kText);
    model_dir = ws.path() / "triangulated";
    fs::create_directories(model_dir);
    colmap.Run("point_triangulator", {{"database_path", database.string()},
                                      {"image_path", image_root.string()},
                                      {"input_path", in_dir.string()},
                                      {"output_path", model_dir.string()},
                                      {"Mapper.num_threads", colmap.NumThreadsArg()}});
    clock->Done("colmap_triangulation");
  } else {
    const fs::path sparse = ws.path() / "sparse";
    fs::create_directories(sparse);
    colmap.Run("mapper", {{"database_path", database.string()},
                          {"image_path", image_root.string()},
                          {"output_path", sparse.string()},
                          {"Mapper.num_threads", colmap.NumThreadsArg()},
                          {"Mapper.ba_refine_focal_length", "0"},
                          {"Mapper.ba_refine_principal_point", "0"},
                          {"Mapper.ba_refine_extra_params", "0"},
                          {"Mapper.abs_pose_min_num_inliers", std::to_string(options.mapper.abs_pose_min_num_inliers)},
                          {"Mapper.abs_pose_min_inlier_ratio", fmt::format("{}", options.mapper.abs_pose_min_inlier_ratio)},
                          {"Mapper.init_min_tri_angle", fmt::format("{}", options.mapper.init_min_tri_angle_deg)}});
    clock->Done("colmap_mapper");
    // COLMAP writes one numbered model per connected component: take the largest.
    size_t best_images = 0;
    for (const auto& entry : fs::directory_iterator(sparse)) {
      if (!entry.is_directory() || !fs::exists(entry.path() / "images.bin")) continue;
      const ColmapModel m = ReadColmapModel(entry.path());
      if (m.images.size() > best_images) {
        best_images = m.images.size();
        model_dir = entry.path();
      }
    }
    if (model_dir.empty())
      throw InputError(sparse.string(), 0,
                       "COLMAP mapper reconstructed no model (too few matches between the images?); see " +
                           (ws.path() / "logs" / "mapper.log").string());
  }

  ColmapModel model = ReadColmapModel(model_dir);
  SfmOutput out;
  out.point_ids.resize(images.size());
  out.registered.assign(images.size(), 0);
  out.cam_from_world.resize(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    out.point_ids[i].assign(images[i].features.keypoints.size(), -1);
    out.cam_from_world[i] = images[i].cam_from_world;
  }

  // --poses unknown: a similarity from COLMAP's frame to the known camera centres,
  // then (position_prior_ba) a bundle adjustment with the known positions as priors.
  Sim3d metric_from_colmap;
  std::vector<char> rejected(images.size(), 0);  // registered by COLMAP, but refused here
  if (!known) {
    std::vector<Rigid3d> src, dst;
    for (const auto& [id, ci] : model.images) {
      const size_t i = id - 1;
      if (i >= images.size() || !images[i].has_pose) continue;
      src.push_back(ci.cam_from_world);
      dst.push_back(images[i].cam_from_world);
    }
    // Orientations as well as centres: a straight mapping walk leaves a
    // centres-only similarity free to spin about the walking line.
    const Sim3RansacResult align =
        EstimateSim3FromPosesRansac(src, dst, options.alignment, options.alignment_max_rotation_deg);
    if (!align.success)
      throw InputError(kapture_dir.string(), 0,
                       "cannot align the unknown-pose reconstruction to the known camera positions (" +
                           align.reason + "); refusing to write an unscaled map");
    metric_from_colmap = align.sim3;
    int num_inliers = align.num_inliers;
    double rms = align.rms_error_m;
    int checked = static_cast<int>(src.size());
    if (options.position_prior_ba) {
      // The model in the metric frame, then adjusted with the known centres as priors.
      for (auto& [id, ci] : model.images) ci.cam_from_world = metric_from_colmap.TransformPose(ci.cam_from_world);
      for (auto& [pid, p] : model.points3D) p.point_in_world = metric_from_colmap * p.point_in_world;
      metric_from_colmap = Sim3d();
      std::map<uint32_t, Eigen::Vector3d> known_centres;
      for (const auto& [id, ci] : model.images) {
        const size_t i = id - 1;
        if (i < images.size() && images[i].has_pose && (id % options.prior_ba.prior_stride) == 0)
          known_centres[id] = CameraCenterInWorld(images[i].cam_from_world);
      }
      if (known_centres.size() < 3)
        throw InputError(kapture_dir.string(), 0,
                         fmt::format("only {} registered cameras carry a known position for the position-prior "
                                     "adjustment (need 3; --prior-stride {} too large?)",
                                     known_centres.size(), options.prior_ba.prior_stride));
      PriorBundleAdjustmentOptions ba = options.prior_ba.adjustment;
      ba.threads = options.threads > 0 ? options.threads
                                       : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
      const PriorBundleAdjustmentResult adjusted = AdjustWithPositionPriors(&model, known_centres, ba);
      report->notes.push_back("position-prior bundle adjustment: " + adjusted.Summary());
      // Centres alone leave the rotation about their line free (a straight walk): the
      // adjustment may turn the model about it. Then the pose similarity fixes it again,
      // as before the adjustment; otherwise a centres-only similarity (a near-identity:
      // the orientations, through their chordal mean, would tilt the whole map by their
      // few tenths of a degree of error, 1 cm at the far end of the venue's loop).
      {
        std::vector<Rigid3d> adj_src, adj_dst;
        std::vector<Eigen::Vector3d> c_src, c_dst;
        for (const auto& [id, ci] : model.images) {
          const size_t i = id - 1;
          if (i >= images.size() || !images[i].has_pose) continue;
          adj_src.push_back(ci.cam_from_world);
          adj_dst.push_back(images[i].cam_from_world);
          c_src.push_back(CameraCenterInWorld(ci.cam_from_world));
          c_dst.push_back(CameraCenterInWorld(images[i].cam_from_world));
        }
        bool collinear = true;
        if (c_dst.size() >= 3) {
          Eigen::Vector3d mean = Eigen::Vector3d::Zero();
          for (const Eigen::Vector3d& c : c_dst) mean += c;
          mean /= static_cast<double>(c_dst.size());
          Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
          for (const Eigen::Vector3d& c : c_dst) cov += (c - mean) * (c - mean).transpose();
          const Eigen::Vector3d ev = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(cov).eigenvalues();
          collinear = !(ev(1) > 1e-2 * ev(2));  // second spread < 10 % of the first
        }
        const Sim3RansacResult again =
            collinear ? EstimateSim3FromPosesRansac(adj_src, adj_dst, options.alignment,
                                                    options.alignment_max_rotation_deg)
                      : EstimateSim3Ransac(c_src, c_dst, options.alignment);
        if (again.success) {
          for (auto& [id, ci] : model.images) ci.cam_from_world = again.sim3.TransformPose(ci.cam_from_world);
          for (auto& [pid, p] : model.points3D) p.point_in_world = again.sim3 * p.point_in_world;
        }
      }
      clock->Done("prior_bundle_adjustment");
      // Each camera is checked against its known pose; those that disagree are left out.
      num_inliers = 0;
      checked = 0;
      double sum2 = 0;
      const double max_rot = options.alignment_max_rotation_deg * M_PI / 180.0;
      for (const auto& [id, ci] : model.images) {
        const size_t i = id - 1;
        if (i >= images.size() || !images[i].has_pose) continue;
        ++checked;
        const double e = (CameraCenterInWorld(ci.cam_from_world) - CameraCenterInWorld(images[i].cam_from_world)).norm();
        const double r = ci.cam_from_world.rotation.angularDistance(images[i].cam_from_world.rotation);
        if (e <= options.alignment.max_error_m && r <= max_rot) {
          ++num_inliers;
          sum2 += e * e;
        } else {
          rejected[i] = 1;
        }
      }
      rms = num_inliers ? std::sqrt(sum2 / num_inliers) : 0.0;
      int n_rejected = 0;
      for (char r : rejected) n_rejected += r;
      if (n_rejected > 0)
        report->notes.push_back(fmt::format("{} registered cameras left out: farther than {} m or {} deg from their "
                                            "known pose after the adjustment",
                                            n_rejected, options.alignment.max_error_m,
                                            options.alignment_max_rotation_deg));
    }
    const int needed = static_cast<int>(std::ceil(options.alignment_min_inlier_ratio * static_cast<double>(checked)));
    if (num_inliers < needed)
      throw InputError(kapture_dir.string(), 0,
                       fmt::format("the unknown-pose reconstruction disagrees with the known camera positions: only "
                                   "{} of {} registered cameras fit{} within {} m and {} deg (need {}); "
                                   "COLMAP's model is probably wrong (a near-planar or low-parallax scene: try fewer "
                                   "wide-baseline pairs, e.g. --retrieval-pairs 0, or --poses known); refusing "
                                   "to write a map that is wrong away from those cameras",
                                   num_inliers, checked,
                                   options.position_prior_ba ? " after the position-prior adjustment" : " one similarity",
                                   options.alignment.max_error_m, options.alignment_max_rotation_deg, needed));
    report->alignment_rms_m = rms;
    report->alignment_inliers = num_inliers;
    clock->Done("metric_alignment");
  }

  std::map<uint64_t, int32_t> point_index;
  for (const auto& [pid, p] : model.points3D) {
    if (p.error > options.max_reprojection_error_px ||
        static_cast<int>(p.track.size()) < options.min_track_length_sfm)
      continue;
    std::vector<std::pair<int, int>> obs;
    for (const ColmapTrackElement& t : p.track) {
      const size_t i = t.image_id - 1;
      if (i < images.size() && !rejected[i] && t.point2D_idx < images[i].features.keypoints.size())
        obs.push_back({static_cast<int>(i), static_cast<int>(t.point2D_idx)});
    }
    if (obs.empty() || static_cast<int>(obs.size()) < options.min_track_length_sfm) continue;
    MapPoint mp;
    const Eigen::Vector3d xyz = known ? p.point_in_world : metric_from_colmap * p.point_in_world;
    mp.point_in_world = xyz.cast<float>();
    mp.color = TrackColor(images, obs);
    mp.error = static_cast<float>(std::max(0.0, p.error));
    mp.track_length = static_cast<uint32_t>(obs.size());
    const int32_t index = static_cast<int32_t>(out.points.size());
    point_index[pid] = index;
    out.points.push_back(mp);
  }
  for (const auto& [id, ci] : model.images) {
    const size_t i = id - 1;
    if (i >= images.size()) continue;
    if (ci.point3D_ids.size() != images[i].features.keypoints.size())
      throw InputError(model_dir.string(), 0,
                       fmt::format("COLMAP image {} has {} 2D points, dnd imported {}", ci.name, ci.point3D_ids.size(),
                                   images[i].features.keypoints.size()));
    if (rejected[i]) continue;
    out.registered[i] = 1;
    if (!known) out.cam_from_world[i] = metric_from_colmap.TransformPose(ci.cam_from_world);
    for (size_t k = 0; k < ci.point3D_ids.size(); ++k) {
      const auto it = point_index.find(ci.point3D_ids[k]);
      if (it != point_index.end()) out.point_ids[i][k] = it->second;
    }
  }
  return out;
}

std::vector<DensePoint> ToDense(const std::vector<FusedPoint>& fused) {
  std::vector<DensePoint> dense;
  dense.reserve(fused.size());
  for (const FusedPoint& p : fused) dense.push_back({p.point_in_world, p.normal, p.color, {}});
  return dense;
}

// --dense: the sensor depth maps of the database images fused into one cloud.
std::vector<DensePoint> FuseSensorDepth(const MapBundle& map, const std::vector<BuildImage>& images,
                                        const std::vector<int>& bundle_index, const Kapture& kapture,
                                        const MapBuildOptions& options, const fs::path& kapture_dir) {
  std::vector<FusionView> views;
  for (size_t i = 0; i < images.size(); ++i) {
    if (bundle_index[i] < 0) continue;
    const BuildImage& im = images[i];
    FusionView v;
    v.camera = kapture.Sensor(im.camera_id).camera;
    v.cam_from_world = im.cam_from_world;
    v.depth = ReadMappingDepth(im, kapture_dir, options);
    if (v.depth.cols != v.camera.width || v.depth.rows != v.camera.height)
      v.camera = v.camera.Scaled(v.depth.cols, v.depth.rows);
    v.image = ReadImage(im.image_path.string());
    if (v.image.cols != v.camera.width || v.image.rows != v.camera.height) {
      cv::Mat resized;
      cv::resize(v.image, resized, cv::Size(v.camera.width, v.camera.height), 0, 0, cv::INTER_AREA);
      v.image = resized;
    }
    views.push_back(std::move(v));
  }
  DepthFusionOptions fusion = options.dense_fusion;
  fusion.min_depth = std::max(fusion.min_depth, options.depth.min_depth_m);
  if (fusion.max_depth <= 0) fusion.max_depth = options.depth.max_depth_m;
  const DepthFusionResult fused = FuseDepthMaps(views, fusion);
  return ToDense(FilterPointCloud(fused.points, options.dense_filter));
}

// The MVS depth maps vote on the sparse and the dense points as sensor depth maps
// do (fusion/transient_removal.h): dense evidence where the track test has only
// the sparse points. Removes the transient ones; returns how many of each.
std::pair<int64_t, int64_t> RemoveMvsTransients(const MvsResult& mvs, const TransientTestOptions& options,
                                                MapBundle* map, std::vector<DensePoint>* dense) {
  std::vector<TransientView> views;
  for (const MvsViewResult& v : mvs.views)
    if (!v.depth.empty()) views.push_back(MakeTransientView(v.camera, v.cam_from_world, v.depth, options));
  std::vector<Eigen::Vector3f> positions;
  for (const MapPoint& p : map->points) positions.push_back(p.point_in_world);
  std::vector<char> transient(positions.size(), 0);
  const std::vector<TransientPointVotes> sparse_votes = VoteOnPoints(views, positions, options);
  for (size_t k = 0; k < sparse_votes.size(); ++k) transient[k] = IsTransient(sparse_votes[k], options);
  const int64_t sparse_removed = RemoveMapPoints(transient, map);
  positions.clear();
  for (const DensePoint& p : *dense) positions.push_back(p.point_in_world);
  const std::vector<TransientPointVotes> dense_votes = VoteOnPoints(views, positions, options);
  size_t out = 0;
  for (size_t k = 0; k < dense->size(); ++k)
    if (!IsTransient(dense_votes[k], options)) (*dense)[out++] = std::move((*dense)[k]);
  const int64_t dense_removed = static_cast<int64_t>(dense->size() - out);
  dense->resize(out);
  return {sparse_removed, dense_removed};
}

// --mvs: CPU PatchMatch over the database images, seeded with the sparse points;
// with `transients`, its depth maps then vote on the points (RemoveMvsTransients).
std::vector<DensePoint> RunMvs(MapBundle* map_ptr, const std::vector<BuildImage>& images,
                               const std::vector<int>& bundle_index, const MapBuildOptions& options,
                               MapBuildReport::Transients* transients) {
  const MapBundle& map = *map_ptr;
  std::vector<MvsView> views;
  std::vector<uint32_t> image_of_view;  // MVS view -> index into map.images
  for (size_t i = 0; i < images.size(); ++i) {
    if (bundle_index[i] < 0) continue;
    image_of_view.push_back(static_cast<uint32_t>(bundle_index[i]));
    const MapImage& mi = map.images[bundle_index[i]];
    MvsView v;
    v.name = mi.name;
    v.image = ReadImage(images[i].image_path.string());
    v.camera = map.cameras.at(mi.camera_id);
    v.cam_from_world = mi.cam_from_world;
    for (size_t k = 0; k < mi.point_ids.size(); ++k)
      if (mi.point_ids[k] >= 0) {
        v.points_in_world.push_back(map.points[mi.point_ids[k]].point_in_world.cast<double>());
        v.point_ids.push_back(mi.point_ids[k]);
      }
    views.push_back(std::move(v));
  }
  const MvsResult result = ComputeMvs(views, options.mvs_options);
  std::vector<DensePoint> dense = ToDense(result.points);
  for (size_t p = 0; p < dense.size(); ++p) {
    for (int view : result.points[p].views) {
      if (view < 0 || view >= static_cast<int>(image_of_view.size()))
        throw InternalError(fmt::format("MVS point observed by view {} of {}", view, image_of_view.size()));
      dense[p].views.push_back(image_of_view[view]);
    }
    std::sort(dense[p].views.begin(), dense[p].views.end());
  }
  if (transients) {
    Timer timer;
    const auto [sparse_removed, dense_removed] = RemoveMvsTransients(result, options.transients, map_ptr, &dense);
    transients->sparse_removed += sparse_removed;
    transients->dense_removed += dense_removed;
    transients->mvs_sparse_removed = sparse_removed;
    transients->seconds += timer.ElapsedMs() / 1000.0;
  }
  return dense;
}

// The transient test's point part: which of `positions` the recording saw through.
std::vector<char> TransientPoints(const std::vector<TransientView>& views,
                                  const std::vector<Eigen::Vector3f>& positions, const TransientTestOptions& options) {
  const std::vector<TransientPointVotes> votes = VoteOnPoints(views, positions, options);
  std::vector<char> transient(positions.size(), 0);
  for (size_t k = 0; k < votes.size(); ++k) transient[k] = IsTransient(votes[k], options);
  return transient;
}

// The transient test's per-pixel part (fusion/transient_removal.h): each image's
// mover mask; then each lifted keypoint the recording saw through is unlifted (it
// would put the recording's people into the map). The test's views move to `views`, for the
// point test that follows.
void FindMovers(std::vector<BuildImage>* images, const MapBuildOptions& options,
                std::vector<TransientView>* views, MapBuildReport::Transients* report) {
  views->clear();
  for (BuildImage& im : *images) views->push_back(std::move(im.transient_view));
  const TransientPixelsResult result = FindTransientPixels(*views, options.transients);
  report->ran = true;
  report->cells_tested = result.tested_cells;
  report->cells_transient = result.transient_cells;
  for (size_t i = 0; i < images->size(); ++i) {
    BuildImage& im = (*images)[i];
    const Camera& depth_camera = (*views)[i].camera;
    cv::Mat mask = FullResolutionMask(result.cell_masks[i], depth_camera.width, depth_camera.height,
                                      options.transients);
    const int pixels = cv::countNonZero(mask);
    if (pixels == 0) continue;
    report->mask_pixels += pixels;
    ++report->masked_images;
    im.mover_mask = std::move(mask);
  }
  // Keypoints: each lifted one is put to the test at its own depth (not through the
  // grown mask, whose band around a person holds background keypoints the localiser
  // needs: on tiny seed 7 unlifting by the mask lost 2 of 15 queries at 0.1 m / 1 deg).
  // All images' keypoints in one test: the test indexes the views once per call.
  std::vector<Eigen::Vector3f> positions;
  std::vector<std::pair<size_t, size_t>> index;  // (image, keypoint)
  for (size_t i = 0; i < images->size(); ++i) {
    const LiftedKeypoints& lifted = (*images)[i].lifted;
    for (size_t k = 0; k < lifted.valid.size(); ++k)
      if (lifted.valid[k]) {
        positions.push_back(lifted.points_in_world[k].cast<float>());
        index.emplace_back(i, k);
      }
  }
  const std::vector<char> transient = TransientPoints(*views, positions, options.transients);
  for (size_t n = 0; n < transient.size(); ++n)
    if (transient[n]) {
      (*images)[index[n].first].lifted.valid[index[n].second] = 0;
      ++report->keypoints_unlifted;
    }
}

// Removes the sparse points the recording saw through, renumbering the keypoints'
// point ids. Returns how many were removed.
int64_t RemoveTransientPoints(const std::vector<TransientView>& views, const TransientTestOptions& options,
                              std::vector<MapPoint>* points, std::vector<std::vector<int32_t>>* point_ids) {
  std::vector<Eigen::Vector3f> positions;
  positions.reserve(points->size());
  for (const MapPoint& p : *points) positions.push_back(p.point_in_world);
  const std::vector<char> transient = TransientPoints(views, positions, options);
  std::vector<int32_t> new_id(points->size(), -1);
  std::vector<MapPoint> kept;
  for (size_t k = 0; k < points->size(); ++k) {
    if (transient[k]) continue;
    new_id[k] = static_cast<int32_t>(kept.size());
    kept.push_back((*points)[k]);
  }
  const int64_t removed = static_cast<int64_t>(points->size() - kept.size());
  *points = std::move(kept);
  for (std::vector<int32_t>& ids : *point_ids)
    for (int32_t& id : ids)
      if (id >= 0) id = new_id[id];
  return removed;
}

int64_t RemoveTransientDense(const std::vector<TransientView>& views, const TransientTestOptions& options,
                             std::vector<DensePoint>* dense) {
  std::vector<Eigen::Vector3f> positions;
  positions.reserve(dense->size());
  for (const DensePoint& p : *dense) positions.push_back(p.point_in_world);
  const std::vector<char> transient = TransientPoints(views, positions, options);
  size_t out = 0;
  for (size_t k = 0; k < dense->size(); ++k)
    if (!transient[k]) (*dense)[out++] = std::move((*dense)[k]);
  const int64_t removed = static_cast<int64_t>(dense->size() - out);
  dense->resize(out);
  return removed;
}

// The report's point and observation counts of `map`.
void CountPoints(const MapBundle& map, MapBuildReport* report) {
  report->observations = 0;
  report->images_registered = 0;
  for (const MapImage& mi : map.images) {
    int n = 0;
    for (int32_t id : mi.point_ids) n += id >= 0;
    report->observations += n;
    if (n > 0) ++report->images_registered;
  }
  double err_sum = 0, track_sum = 0;
  for (const MapPoint& p : map.points) {
    err_sum += p.error;
    track_sum += p.track_length;
  }
  report->points = map.points.size();
  report->mean_track_length = map.points.empty() ? 0.0 : track_sum / map.points.size();
  report->mean_reprojection_error_px = map.points.empty() ? 0.0 : err_sum / map.points.size();
}

// A mover mask as the bundle stores it: 16-bit instances, one per connected region.
cv::Mat MoverInstances(const cv::Mat& mask) {
  cv::Mat labels;
  cv::connectedComponents(mask, labels, 8, CV_32S);
  cv::Mat instances;
  labels.convertTo(instances, CV_16U);
  return instances;
}

}  // namespace

std::string MapSourceToString(MapSource source) {
  switch (source) {
    case MapSource::kAuto: return "auto";
    case MapSource::kSfm: return "sfm";
    case MapSource::kDepth: return "depth";
  }
  return "auto";
}

MapSource MapSourceFromString(const std::string& name) {
  if (name == "auto") return MapSource::kAuto;
  if (name == "sfm") return MapSource::kSfm;
  if (name == "depth") return MapSource::kDepth;
  throw InputError("unknown map source '" + name + "' (expected sfm, depth or auto)");
}

std::string MapPosesToString(MapPoses poses) {
  switch (poses) {
    case MapPoses::kAuto: return "auto";
    case MapPoses::kKnown: return "known";
    case MapPoses::kUnknown: return "unknown";
  }
  return "auto";
}

MapPoses MapPosesFromString(const std::string& name) {
  if (name == "auto") return MapPoses::kAuto;
  if (name == "known") return MapPoses::kKnown;
  if (name == "unknown") return MapPoses::kUnknown;
  throw InputError("unknown pose mode '" + name + "' (expected known, unknown or auto)");
}

bool MapBuildOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  std::string sub;
  if (threads < 0) return fail("threads must be >= 0");
  if (person_mask_grow_px < 0 || person_mask_grow_px > 32) return fail("person_mask_grow_px must be in [0, 32]");
  if (!features.Check(&sub)) return fail(sub);
  if (!pairs.Check(&sub)) return fail("pairs: " + sub);
  if (!depth.Check(&sub)) return fail("depth: " + sub);
  if (!colmap.Check(&sub)) return fail("colmap: " + sub);
  if (!alignment.Check(&sub)) return fail("alignment: " + sub);
  if (position_prior_ba && !prior_ba.adjustment.Check(&sub)) return fail("prior_ba: " + sub);
  if (mapper.abs_pose_min_num_inliers < 3) return fail("mapper.abs_pose_min_num_inliers must be >= 3");
  if (!(mapper.abs_pose_min_inlier_ratio > 0 && mapper.abs_pose_min_inlier_ratio <= 1))
    return fail("mapper.abs_pose_min_inlier_ratio must be in (0, 1]");
  if (!(mapper.init_min_tri_angle_deg > 0)) return fail("mapper.init_min_tri_angle_deg must be > 0");
  if (prior_ba.prior_stride < 1) return fail("prior_ba.prior_stride must be >= 1");
  if (!(alignment_min_inlier_ratio >= 0 && alignment_min_inlier_ratio <= 1))
    return fail("alignment_min_inlier_ratio must be in [0, 1]");
  if (!(max_reprojection_error_px > 0)) return fail("max_reprojection_error_px must be > 0");
  if (min_track_length_sfm < 2) return fail("min_track_length_sfm must be >= 2");
  if (min_registered_images < 1) return fail("min_registered_images must be >= 1");
  if (dense && !dense_fusion.Check(&sub)) return fail("dense_fusion: " + sub);
  if (dense && !dense_filter.Check(&sub)) return fail("dense_filter: " + sub);
  if (mvs && !mvs_options.Check(&sub)) return fail("mvs: " + sub);
  if (remove_transients && !transients.Check(&sub)) return fail("transients: " + sub);
  if (remove_transients && !track_transients.Check(&sub)) return fail("track_transients: " + sub);
  return true;
}

std::string MapBuildReport::Summary() const {
  std::ostringstream s;
  s << fmt::format("map from {} (poses {})\n", source, poses);
  s << fmt::format("  images registered: {} of {}\n", images_registered, images_total);
  s << fmt::format("  points: {} ({} observations, mean track length {:.2f}, mean reprojection error {:.2f} px)\n",
                   points, observations, mean_track_length, mean_reprojection_error_px);
  if (dense_points > 0) s << fmt::format("  dense points: {}\n", dense_points);
  s << fmt::format("  image pairs matched: {}\n", pairs);
  if (transients.tracks_ran)
    s << fmt::format(
        "  transients: {} of {} points inconsistent with the other views and removed ({} by the track test, {} seen "
        "through by the MVS depth maps), {} dense points ({:.2f} s)\n",
        transients.sparse_removed, transients.points_tested, transients.sparse_removed - transients.mvs_sparse_removed,
        transients.mvs_sparse_removed, transients.dense_removed, transients.seconds);
  if (transients.ran)
    s << fmt::format(
        "  transients: {:.1f} % of the tested pixels ({} images with movers), {} keypoints not lifted, {} sparse and "
        "{} dense points seen through and removed ({:.1f} s)\n",
        transients.cells_tested > 0 ? 100.0 * transients.cells_transient / transients.cells_tested : 0.0,
        transients.masked_images, transients.keypoints_unlifted, transients.sparse_removed, transients.dense_removed,
        transients.seconds);
  if (alignment_rms_m)
    s << fmt::format("  metric alignment: {} camera centres, rms {:.4f} m\n", alignment_inliers, *alignment_rms_m);
  if (floor)
    s << fmt::format("  floor plane: n = ({:.3f}, {:.3f}, {:.3f}), d = {:.3f} m ({} points)\n",
                     floor->plane.normal().x(), floor->plane.normal().y(), floor->plane.normal().z(),
                     floor->plane.offset(), floor->num_inliers);
  if (ceiling)
    s << fmt::format("  ceiling plane: n = ({:.3f}, {:.3f}, {:.3f}), d = {:.3f} m ({} points)\n",
                     ceiling->plane.normal().x(), ceiling->plane.normal().y(), ceiling->plane.normal().z(),
                     ceiling->plane.offset(), ceiling->num_inliers);
  double total = 0;
  std::string stages;
  for (const auto& [name, sec] : stage_seconds) {
    stages += fmt::format("{}{} {:.1f} s", stages.empty() ? "" : ", ", name, sec);
    total += sec;
  }
  s << fmt::format("  time: {:.1f} s ({})\n", total, stages);
  for (const std::string& n : notes) s << "  note: " << n << "\n";
  return s.str();
}

nlohmann::json MapBuildReport::ToJson() const {
  nlohmann::json j;
  j["source"] = source;
  j["poses"] = poses;
  j["images_total"] = images_total;
  j["images_registered"] = images_registered;
  j["points"] = points;
  j["dense_points"] = dense_points;
  j["observations"] = observations;
  j["mean_track_length"] = mean_track_length;
  j["mean_reprojection_error_px"] = mean_reprojection_error_px;
  j["pairs"] = pairs;
  if (alignment_rms_m) j["alignment"] = {{"rms_m", *alignment_rms_m}, {"inliers", alignment_inliers}};
  if (transients.ran)
    j["transients"] = {{"cells_tested", transients.cells_tested},
                       {"cells_transient", transients.cells_transient},
                       {"masked_images", transients.masked_images},
                       {"mask_pixels", transients.mask_pixels},
                       {"keypoints_unlifted", transients.keypoints_unlifted},
                       {"sparse_points_removed", transients.sparse_removed},
                       {"dense_points_removed", transients.dense_removed},
                       {"seconds", transients.seconds}};
  if (transients.tracks_ran)
    j["transients"] = {{"test", "tracks"},
                       {"points_tested", transients.points_tested},
                       {"sparse_points_removed", transients.sparse_removed},
                       {"mvs_sparse_points_removed", transients.mvs_sparse_removed},
                       {"dense_points_removed", transients.dense_removed},
                       {"seconds", transients.seconds}};
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& [name, sec] : stage_seconds) stages[name] = sec;
  j["timings_s"] = stages;
  j["notes"] = notes;
  return j;
}

MapBundle BuildMap(const fs::path& kapture_dir, const MapBuildOptions& options, MapBuildReport* report_out) {
  std::string why;
  if (!options.Check(&why)) throw InputError("map options: " + why);
  MapBuildReport report;
  StageClock clock(&report.stage_seconds);

  if (!fs::is_directory(kapture_dir)) throw InputError(kapture_dir.string(), 0, "mapping folder does not exist");
  if (!fs::is_directory(kapture_dir / "sensors"))
    throw InputError(kapture_dir.string(), 0, "not a kapture folder (no sensors/ inside; expected DATASET/mapping)");
  const Kapture kapture = ReadKapture(kapture_dir);
  const std::string records_file = (kapture_dir / "sensors" / "records_camera.txt").string();

  const MapSource source =
      options.source != MapSource::kAuto ? options.source : (kapture.HasDepth() ? MapSource::kDepth : MapSource::kSfm);
  const MapPoses poses = options.poses != MapPoses::kAuto
                             ? options.poses
                             : (kapture.HasTrajectories() ? MapPoses::kKnown : MapPoses::kUnknown);
  report.source = MapSourceToString(source);
  report.poses = MapPosesToString(poses);
  const std::string trajectories_file = (kapture_dir / "sensors" / "trajectories.txt").string();
  if (!kapture.HasTrajectories())
    throw InputError(trajectories_file, 0,
                     poses == MapPoses::kKnown
                         ? "--poses known needs trajectories, and the mapping kapture has none"
                         : "the mapping kapture has no trajectories: an unknown-pose reconstruction has no metric "
                           "reference (known camera positions) to be scaled by, and dnd will not emit an unscaled "
                           "map as if it were metric");
  if (source == MapSource::kDepth && !kapture.HasDepth())
    throw InputError((kapture_dir / "sensors" / "records_depth.txt").string(), 0,
                     "--source depth needs depth records, and the mapping kapture has none");
  if (source == MapSource::kDepth && poses == MapPoses::kUnknown)
    throw InputError("--source depth needs known poses (use --source sfm for --poses unknown)");
  if (options.dense && source != MapSource::kDepth)
    throw InputError("--dense fuses sensor depth and needs --source depth (use --mvs for an image-only dense map)");
  const bool known = poses == MapPoses::kKnown;

  // Database images, in capture order (sequential pairs rely on it).
  std::vector<const KaptureRecord*> records;
  for (const KaptureRecord& r : kapture.records_camera) records.push_back(&r);
  std::stable_sort(records.begin(), records.end(), [](const KaptureRecord* a, const KaptureRecord* b) {
    return std::tie(a->timestamp, a->sensor_id) < std::tie(b->timestamp, b->sensor_id);
  });
  const std::set<std::string> only(options.only_images.begin(), options.only_images.end());
  std::set<std::string> recorded;
  for (const KaptureRecord* r : records) recorded.insert(r->path);
  for (const std::string& name : only)
    if (!recorded.count(name))
      throw InputError(records_file, 0, "the partition's image " + name + " is not in the recording");
  std::vector<BuildImage> images;
  int skipped_unposed = 0, skipped_no_depth = 0;
  for (const KaptureRecord* r : records) {
    const KaptureSensor& sensor = kapture.Sensor(r->sensor_id);
    if (sensor.type != "camera") continue;
    if (!only.empty() && !only.count(r->path)) continue;
    ++report.images_total;
    BuildImage im;
    im.record = r;
    im.camera_id = r->sensor_id;
    im.image_path = RecordPath(kapture_dir, *r);
    if (!fs::is_regular_file(im.image_path))
      throw InputError(im.image_path.string(), 0, "image listed in " + records_file + " is missing on disk");
    const std::optional<Rigid3d> pose = kapture.CamFromWorld(*r);
    im.has_pose = pose.has_value();
    if (pose) im.cam_from_world = *pose;
    // Known poses: an image without one cannot be placed; unknown poses: COLMAP
    // places it, and it just does not serve as a metric reference.
    if (known && !pose) {
      ++skipped_unposed;
      continue;
    }
    if (source == MapSource::kDepth) {
      const KaptureRecord* d = kapture.DepthRecordFor(*r);
      if (!d) {
        ++skipped_no_depth;
        continue;
      }
      im.depth_path = RecordPath(kapture_dir, *d);
      const Camera& dcam = kapture.Sensor(d->sensor_id).camera;
      im.depth_width = dcam.width > 0 ? dcam.width : sensor.camera.width;
      im.depth_height = dcam.height > 0 ? dcam.height : sensor.camera.height;
      if (!fs::is_regular_file(im.depth_path))
        throw InputError(im.depth_path.string(), 0, "depth map listed in records_depth.txt is missing on disk");
    }
    images.push_back(std::move(im));
  }
  if (skipped_unposed > 0)
    report.notes.push_back(fmt::format("{} images without a pose were skipped", skipped_unposed));
  if (skipped_no_depth > 0)
    report.notes.push_back(fmt::format("{} images without a depth record were skipped", skipped_no_depth));
  if (static_cast<int>(images.size()) < std::max(2, options.min_registered_images))
    throw InputError(records_file, 0,
                     fmt::format("{} usable images (need at least {})", images.size(),
                                 std::max(2, options.min_registered_images)));
  clock.Done("read");

  ExtractFeatures(&images, kapture, source == MapSource::kDepth, options);
  clock.Done(source == MapSource::kDepth ? "features_and_lifting" : "features");
  std::vector<TransientView> transient_views;
  const bool transient_test = source == MapSource::kDepth && options.remove_transients;
  if (transient_test) {
    Timer transient_timer;
    FindMovers(&images, options, &transient_views, &report.transients);
    report.transients.seconds += transient_timer.ElapsedMs() / 1000.0;
    clock.Done("transient_pixels");
  }

  std::vector<Rigid3d> pair_poses;
  if (known)
    for (const BuildImage& im : images) pair_poses.push_back(im.cam_from_world);
  std::vector<cv::Mat> pair_descriptors;
  PairSelectionOptions pair_options = options.pairs;
  // Known poses find revisits by pose already; appearance pairs are for unknown poses.
  if (known) pair_options.retrieval_neighbors = 0;
  if (known) pair_options.exhaustive_up_to = 0;
  if (pair_options.retrieval_neighbors > 0)
    for (const BuildImage& im : images) pair_descriptors.push_back(im.features.descriptors);
  const auto pairs = SelectImagePairs(static_cast<int>(images.size()), pair_poses, pair_descriptors, pair_options);
  report.pairs = static_cast<int>(pairs.size());
  clock.Done("pairs");

  std::vector<MapPoint> points;
  std::vector<std::vector<int32_t>> point_ids;
  std::vector<char> in_bundle(images.size(), 1);
  if (source == MapSource::kDepth) {
    std::vector<DepthTrackView> views(images.size());
    for (size_t i = 0; i < images.size(); ++i) {
      views[i].camera = &kapture.Sensor(images[i].camera_id).camera;
      views[i].cam_from_world = images[i].cam_from_world;
      views[i].keypoints = &images[i].features.keypoints;
      views[i].descriptors = &images[i].features.descriptors;
      views[i].lifted = &images[i].lifted;
    }
    DepthTracksResult tracks = MergeDepthTracks(views, pairs, options.depth);
    points = std::move(tracks.points);
    point_ids = std::move(tracks.point_ids);
    if (transient_test) {
      Timer transient_timer;
      report.transients.sparse_removed =
          RemoveTransientPoints(transient_views, options.transients, &points, &point_ids);
      report.transients.seconds += transient_timer.ElapsedMs() / 1000.0;
    }
    int64_t no_depth = 0, edge = 0, total = 0;
    for (const BuildImage& im : images) {
      no_depth += im.lifted.num_no_depth;
      edge += im.lifted.num_on_edge;
      total += static_cast<int64_t>(im.features.keypoints.size());
    }
    report.notes.push_back(fmt::format(
        "{} of {} keypoints lifted ({} without depth, {} on depth edges), {} matches joined, {} matches refused "
        "(tracks disagreed or shared a view)",
        tracks.lifted_keypoints, total, no_depth, edge, tracks.matches, tracks.split_observations));
    clock.Done("tracks");
  } else {
    SfmOutput sfm = RunSfm(images, kapture, kapture_dir, known, pairs, options, &report, &clock);
    points = std::move(sfm.points);
    point_ids = std::move(sfm.point_ids);
    for (size_t i = 0; i < images.size(); ++i) {
      in_bundle[i] = sfm.registered[i];
      images[i].cam_from_world = sfm.cam_from_world[i];
    }
  }

  MapBundle map;
  std::vector<int> bundle_index(images.size(), -1);
  for (size_t i = 0; i < images.size(); ++i) {
    if (!in_bundle[i]) continue;
    BuildImage& im = images[i];
    if (!map.cameras.count(im.camera_id)) map.cameras[im.camera_id] = kapture.Sensor(im.camera_id).camera;
    MapImage mi;
    mi.name = im.record->path;
    mi.camera_id = im.camera_id;
    mi.cam_from_world = im.cam_from_world;
    mi.keypoints = im.features.keypoints;
    mi.descriptors = im.features.descriptors;
    mi.point_ids = point_ids[i];
    bundle_index[i] = static_cast<int>(map.images.size());
    map.images.push_back(std::move(mi));
  }
  map.points = std::move(points);
  if (source == MapSource::kSfm && options.remove_transients) {
    const TrackTransientResult tracks = FindTransientTracks(map, options.track_transients);
    report.transients.tracks_ran = true;
    report.transients.points_tested = static_cast<int64_t>(map.points.size());
    report.transients.sparse_removed = RemoveMapPoints(tracks.transient, &map);
    report.transients.seconds = tracks.seconds;
    clock.Done("transient_tracks");
  }
  for (size_t i = 0; i < images.size(); ++i)
    if (in_bundle[i] && !images[i].mover_mask.empty())
      map.mover_masks.emplace_back(images[i].record->path, MoverInstances(images[i].mover_mask));

  CountPoints(map, &report);
  if (report.images_registered < options.min_registered_images)
    throw InputError(kapture_dir.string(), 0,
                     fmt::format("only {} images observe map points (need at least {}); the images may not overlap",
                                 report.images_registered, options.min_registered_images));
  if (map.points.empty()) throw InputError(kapture_dir.string(), 0, "the map has no points");

  if (options.dense) {
    map.dense = FuseSensorDepth(map, images, bundle_index, kapture, options, kapture_dir);
    clock.Done("dense_fusion");
    if (transient_test) {
      Timer transient_timer;
      report.transients.dense_removed = RemoveTransientDense(transient_views, options.transients, &map.dense);
      report.transients.seconds += transient_timer.ElapsedMs() / 1000.0;
      clock.Done("transient_points_dense");
    }
  }
  if (options.mvs) {
    const bool mvs_votes = source == MapSource::kSfm && options.remove_transients;
    std::vector<DensePoint> mvs = RunMvs(&map, images, bundle_index, options, mvs_votes ? &report.transients : nullptr);
    map.dense.insert(map.dense.end(), mvs.begin(), mvs.end());
    if (mvs_votes) CountPoints(map, &report);  // its depth maps removed sparse points
    clock.Done("mvs");
  }
  report.dense_points = map.dense.size();

  // The floor and the ceiling: from the dense cloud when there is one (more samples), else the sparse points.
  {
    std::vector<Rigid3d> cams;
    for (const MapImage& mi : map.images) cams.push_back(mi.cam_from_world);
    std::vector<Eigen::Vector3d> pts;
    if (!map.dense.empty())
      for (const DensePoint& p : map.dense) pts.push_back(p.point_in_world.cast<double>());
    else
      for (const MapPoint& p : map.points) pts.push_back(p.point_in_world.cast<double>());
    const VenuePlanes planes = FitVenuePlanes(pts, cams);
    report.floor = planes.floor;
    report.ceiling = planes.ceiling;
    clock.Done("floor_plane");
  }
  // After the floor fit, whose samples keep the fusion's order: the bundle stores
  // the cloud in block order with its index, for the depth prior's culling.
  if (!map.dense.empty()) {
    map.dense_blocks = std::make_shared<const DenseBlockIndex>(SortDenseIntoBlocks(&map.dense));
    clock.Done("dense_blocks");
  }

  map.info = nlohmann::json::object();
  map.info["source"] = report.source;
  map.info["poses"] = report.poses;
  map.info["options"] = {
      {"features", FeatureOptionsToJson(options.features)},
      {"mvs", options.mvs},
      {"dense", options.dense},
      {"remove_transients", options.remove_transients},
      {"pairs",
       {{"sequential_overlap", options.pairs.sequential_overlap},
        {"pose_neighbors", options.pairs.pose_neighbors},
        {"retrieval_neighbors", options.pairs.retrieval_neighbors},
        {"exhaustive_up_to", options.pairs.exhaustive_up_to}}},
      {"max_reprojection_error_px", options.max_reprojection_error_px},
  };
  if (poses == MapPoses::kUnknown)
    map.info["options"]["prior_ba"] = {{"enabled", options.position_prior_ba},
                                       {"prior_stride", options.position_prior_ba ? options.prior_ba.prior_stride : 0},
                                       {"position_sigma_m", options.prior_ba.adjustment.position_sigma_m}};
  map.info["build"] = report.ToJson();
  nlohmann::json timings = nlohmann::json::object();
  for (const auto& [name, sec] : report.stage_seconds) timings[name] = sec;
  map.info["timings_s"] = timings;
  WriteVenuePlanes({report.floor, report.ceiling}, &map.info);
  map.info["input"] = fs::absolute(kapture_dir).lexically_normal().string();
  if (report_out) *report_out = report;
  return map;
}

}  // namespace dnd
