#include "mapping/internal/build_sfm.h"

#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <map>
#include <thread>

#include <fmt/format.h>
#include <Eigen/Eigenvalues>

#include "core/error.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"

#include "mapping/internal/build_features.h"

namespace dnd::internal {
namespace {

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

// Mean colour of a track from the keypoints' colours.
Eigen::Matrix<uint8_t, 3, 1> TrackColor(const std::vector<BuildImage>& images,
                                        const std::vector<std::pair<int, int>>& obs) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto& [i, k] : obs) sum += images[i].keypoint_colors[k].cast<double>();
  if (obs.empty()) return Eigen::Matrix<uint8_t, 3, 1>::Zero();
  return (sum / static_cast<double>(obs.size())).array().round().cast<uint8_t>();
}

}  // namespace

namespace {

// The database COLMAP works on: one PINHOLE camera per kapture sensor used, the
// images' keypoints moved into it, their descriptors; and the pairs to match.
struct ColmapImport {
  std::vector<ColmapDatabaseCamera> cameras;
  std::vector<ColmapDatabaseImage> images;  // image i has id i + 1
  fs::path database, pairs_file;
};

ColmapImport ImportIntoColmap(const std::vector<BuildImage>& images, const Kapture& kapture,
                              const std::vector<std::pair<int, int>>& pairs, const fs::path& workspace,
                              ColmapDriver* colmap) {
  ColmapImport import;
  import.database = workspace / "database.db";
  std::map<std::string, uint32_t> colmap_camera_of;
  for (const BuildImage& im : images)
    if (!colmap_camera_of.count(im.camera_id)) {
      const uint32_t id = static_cast<uint32_t>(import.cameras.size() + 1);
      colmap_camera_of[im.camera_id] = id;
      import.cameras.push_back({id, PinholeFor(kapture.Sensor(im.camera_id).camera)});
    }
  import.images.resize(images.size());
  std::vector<std::string> names(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    const BuildImage& im = images[i];
    const Camera& camera = kapture.Sensor(im.camera_id).camera;
    const Camera& pinhole = import.cameras[colmap_camera_of[im.camera_id] - 1].camera;
    ColmapDatabaseImage& d = import.images[i];
    d.image_id = static_cast<uint32_t>(i + 1);
    d.camera_id = colmap_camera_of[im.camera_id];
    d.name = im.record->path;
    names[i] = d.name;
    d.keypoints.reserve(im.features.keypoints.size());
    for (const cv::KeyPoint& kp : im.features.keypoints) d.keypoints.push_back(UndistortKeypoint(kp, camera, pinhole));
    d.descriptors = im.features.descriptors;
  }
  colmap->CreateDatabase(import.database, import.cameras, import.images);
  import.pairs_file = workspace / "pairs.txt";
  WriteColmapPairs(import.pairs_file, names, pairs);
  return import;
}

// Known poses: COLMAP triangulates at them; unknown: its mapper reconstructs, and
// the largest of its models (one per connected component) is taken. Returns the
// model's folder.
fs::path ReconstructWithColmap(const ColmapImport& import, const std::vector<BuildImage>& images, bool known,
                               const fs::path& kapture_dir, const fs::path& workspace, const MapBuildOptions& options,
                               ColmapDriver* colmap, StageClock* clock) {
  const fs::path image_root = RecordsDataDir(kapture_dir);
  if (known) {
    ColmapModel input;
    for (const ColmapDatabaseCamera& c : import.cameras) input.cameras[c.camera_id] = ColmapCamera{c.camera_id, c.camera};
    for (size_t i = 0; i < images.size(); ++i) {
      ColmapImage ci;
      ci.image_id = import.images[i].image_id;
      ci.camera_id = import.images[i].camera_id;
      ci.name = import.images[i].name;
      ci.cam_from_world = images[i].cam_from_world;
      input.images[ci.image_id] = ci;
    }
    const fs::path in_dir = workspace / "known_poses";
    WriteColmapModel(in_dir, input, ColmapFormat::kText);
    const fs::path model_dir = workspace / "triangulated";
    fs::create_directories(model_dir);
    const MapBuildOptions::SfmTriangulation& tri = options.triangulation;
    colmap->Run("point_triangulator",
                {{"database_path", import.database.string()},
                 {"image_path", image_root.string()},
                 {"input_path", in_dir.string()},
                 {"output_path", model_dir.string()},
                 {"Mapper.num_threads", colmap->NumThreadsArg()},
                 {"Mapper.tri_ignore_two_view_tracks", tri.keep_two_view_tracks ? "0" : "1"},
                 {"Mapper.tri_min_angle", fmt::format("{}", tri.min_angle_deg)},
                 {"Mapper.filter_min_tri_angle", fmt::format("{}", tri.min_angle_deg)},
                 {"Mapper.tri_complete_max_reproj_error", fmt::format("{}", tri.complete_max_reproj_error_px)},
                 {"Mapper.tri_merge_max_reproj_error", fmt::format("{}", tri.merge_max_reproj_error_px)}});
    clock->Done("colmap_triangulation");
    return model_dir;
  }
  const fs::path sparse = workspace / "sparse";
  fs::create_directories(sparse);
  colmap->Run("mapper", {{"database_path", import.database.string()},
                         {"image_path", image_root.string()},
                         {"output_path", sparse.string()},
                         {"Mapper.num_threads", colmap->NumThreadsArg()},
                         {"Mapper.ba_refine_focal_length", "0"},
                         {"Mapper.ba_refine_principal_point", "0"},
                         {"Mapper.ba_refine_extra_params", "0"},
                         {"Mapper.abs_pose_min_num_inliers", std::to_string(options.mapper.abs_pose_min_num_inliers)},
                         {"Mapper.abs_pose_min_inlier_ratio", fmt::format("{}", options.mapper.abs_pose_min_inlier_ratio)},
                         {"Mapper.init_min_tri_angle", fmt::format("{}", options.mapper.init_min_tri_angle_deg)}});
  clock->Done("colmap_mapper");
  fs::path model_dir;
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
                         (workspace / "logs" / "mapper.log").string());
  return model_dir;
}

// After the position-prior adjustment: centres alone leave the rotation about their
// line free (a straight walk), and the adjustment may turn the model about it. Then
// the pose similarity fixes it again, as before the adjustment; otherwise a
// centres-only similarity (a near-identity: the orientations, through their chordal
// mean, would tilt the whole map by their few tenths of a degree of error, 1 cm at
// the far end of the venue's loop).
void RealignAfterAdjustment(const std::vector<BuildImage>& images, const MapBuildOptions& options, ColmapModel* model) {
  std::vector<Rigid3d> adj_src, adj_dst;
  std::vector<Eigen::Vector3d> c_src, c_dst;
  for (const auto& [id, ci] : model->images) {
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
      collinear ? EstimateSim3FromPosesRansac(adj_src, adj_dst, options.alignment, options.alignment_max_rotation_deg)
                : EstimateSim3Ransac(c_src, c_dst, options.alignment);
  if (again.success) {
    for (auto& [id, ci] : model->images) ci.cam_from_world = again.sim3.TransformPose(ci.cam_from_world);
    for (auto& [pid, p] : model->points3D) p.point_in_world = again.sim3 * p.point_in_world;
  }
}

struct AlignmentCheck {
  int checked = 0, inliers = 0;
  double rms_m = 0;
};

// An adjustment's options with the build's thread count (0 = every core).
PriorBundleAdjustmentOptions WithBuildThreads(PriorBundleAdjustmentOptions adjustment, const MapBuildOptions& options) {
  adjustment.threads =
      options.threads > 0 ? options.threads : std::max(1, static_cast<int>(std::thread::hardware_concurrency()));
  return adjustment;
}

// Each camera of the adjusted model against its known pose; those that disagree are
// marked in `rejected`.
AlignmentCheck CheckAgainstKnownPoses(const std::vector<BuildImage>& images, const MapBuildOptions& options,
                                      const ColmapModel& model, std::vector<char>* rejected, MapBuildReport* report) {
  AlignmentCheck check;
  double sum2 = 0;
  const double max_rot = options.alignment_max_rotation_deg * M_PI / 180.0;
  for (const auto& [id, ci] : model.images) {
    const size_t i = id - 1;
    if (i >= images.size() || !images[i].has_pose) continue;
    ++check.checked;
    const double e = (CameraCenterInWorld(ci.cam_from_world) - CameraCenterInWorld(images[i].cam_from_world)).norm();
    const double r = ci.cam_from_world.rotation.angularDistance(images[i].cam_from_world.rotation);
    if (e <= options.alignment.max_error_m && r <= max_rot) {
      ++check.inliers;
      sum2 += e * e;
    } else {
      (*rejected)[i] = 1;
    }
  }
  check.rms_m = check.inliers ? std::sqrt(sum2 / check.inliers) : 0.0;
  int n_rejected = 0;
  for (char r : *rejected) n_rejected += r;
  if (n_rejected > 0)
    report->notes.push_back(fmt::format("{} registered cameras left out: farther than {} m or {} deg from their "
                                        "known pose after the adjustment",
                                        n_rejected, options.alignment.max_error_m, options.alignment_max_rotation_deg));
  return check;
}

// --position-prior-ba: the model moved into the metric frame and adjusted with the
// known centres as priors; then each camera is checked against its known pose and
// those that disagree are marked in `rejected`.
AlignmentCheck AdjustWithKnownCentres(const std::vector<BuildImage>& images, const fs::path& kapture_dir,
                                      const MapBuildOptions& options, Sim3d* metric_from_colmap, ColmapModel* model,
                                      std::vector<char>* rejected, MapBuildReport* report, StageClock* clock) {
  for (auto& [id, ci] : model->images) ci.cam_from_world = metric_from_colmap->TransformPose(ci.cam_from_world);
  for (auto& [pid, p] : model->points3D) p.point_in_world = *metric_from_colmap * p.point_in_world;
  *metric_from_colmap = Sim3d();
  std::map<uint32_t, Eigen::Vector3d> known_centres;
  for (const auto& [id, ci] : model->images) {
    const size_t i = id - 1;
    if (i < images.size() && images[i].has_pose && (id % options.prior_ba.prior_stride) == 0)
      known_centres[id] = CameraCenterInWorld(images[i].cam_from_world);
  }
  if (known_centres.size() < 3)
    throw InputError(kapture_dir.string(), 0,
                     fmt::format("only {} registered cameras carry a known position for the position-prior "
                                 "adjustment (need 3; --prior-stride {} too large?)",
                                 known_centres.size(), options.prior_ba.prior_stride));
  const PriorBundleAdjustmentResult adjusted =
      AdjustWithPositionPriors(model, known_centres, WithBuildThreads(options.prior_ba.adjustment, options));
  report->notes.push_back("position-prior bundle adjustment: " + adjusted.Summary());
  RealignAfterAdjustment(images, options, model);
  clock->Done("prior_bundle_adjustment");
  return CheckAgainstKnownPoses(images, options, *model, rejected, report);
}

// --refine-known-poses: the model triangulated at the known poses, adjusted with every
// known pose as a prior (position and orientation: together they hold the gauge), then
// checked against them as above.
AlignmentCheck RefineKnownPoses(const std::vector<BuildImage>& images, const MapBuildOptions& options,
                                ColmapModel* model, std::vector<char>* rejected, MapBuildReport* report,
                                StageClock* clock) {
  std::map<uint32_t, Rigid3d> known_poses;
  for (const auto& [id, ci] : model->images) {
    const size_t i = id - 1;
    if (i < images.size() && images[i].has_pose) known_poses[id] = images[i].cam_from_world;
  }
  const PriorBundleAdjustmentResult adjusted =
      AdjustWithPosePriors(model, known_poses, WithBuildThreads(options.known_pose_refinement, options));
  report->notes.push_back("known poses refined with the points: " + adjusted.Summary());
  clock->Done("known_pose_refinement");
  return CheckAgainstKnownPoses(images, options, *model, rejected, report);
}

// --poses unknown: a similarity from COLMAP's frame to the known camera centres,
// then (position_prior_ba) a bundle adjustment with the known positions as priors.
// Returns metric_from_colmap; cameras refused by the check are marked in `rejected`.
Sim3d AlignToKnownPoses(const std::vector<BuildImage>& images, const fs::path& kapture_dir,
                        const MapBuildOptions& options, ColmapModel* model, std::vector<char>* rejected,
                        MapBuildReport* report, StageClock* clock) {
  std::vector<Rigid3d> src, dst;
  for (const auto& [id, ci] : model->images) {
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
                     "cannot align the unknown-pose reconstruction to the known camera positions (" + align.reason +
                         "); refusing to write an unscaled map");
  Sim3d metric_from_colmap = align.sim3;
  AlignmentCheck check{static_cast<int>(src.size()), align.num_inliers, align.rms_error_m};
  if (options.position_prior_ba)
    check = AdjustWithKnownCentres(images, kapture_dir, options, &metric_from_colmap, model, rejected, report, clock);
  const int needed = static_cast<int>(std::ceil(options.alignment_min_inlier_ratio * static_cast<double>(check.checked)));
  if (check.inliers < needed)
    throw InputError(kapture_dir.string(), 0,
                     fmt::format("the unknown-pose reconstruction disagrees with the known camera positions: only "
                                 "{} of {} registered cameras fit{} within {} m and {} deg (need {}); "
                                 "COLMAP's model is probably wrong (a near-planar or low-parallax scene: try fewer "
                                 "wide-baseline pairs, e.g. --retrieval-pairs 0, or --poses known); refusing "
                                 "to write a map that is wrong away from those cameras",
                                 check.inliers, check.checked,
                                 options.position_prior_ba ? " after the position-prior adjustment" : " one similarity",
                                 options.alignment.max_error_m, options.alignment_max_rotation_deg, needed));
  report->alignment_rms_m = check.rms_m;
  report->alignment_inliers = check.inliers;
  clock->Done("metric_alignment");
  return metric_from_colmap;
}

// The model's points (filtered by error and track length, in metres) and each
// registered image's keypoint-to-point ids.
SfmOutput PointsFromModel(const ColmapModel& model, const fs::path& model_dir, const std::vector<BuildImage>& images,
                          const std::vector<char>& rejected, bool known, bool model_poses,
                          const Sim3d& metric_from_colmap, const MapBuildOptions& options) {
  SfmOutput out;
  out.point_ids.resize(images.size());
  out.registered.assign(images.size(), 0);
  out.cam_from_world.resize(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    out.point_ids[i].assign(images[i].features.keypoints.size(), -1);
    out.cam_from_world[i] = images[i].cam_from_world;
  }
  std::map<uint64_t, int32_t> point_index;
  for (const auto& [pid, p] : model.points3D) {
    if (p.error > options.max_reprojection_error_px || static_cast<int>(p.track.size()) < options.min_track_length_sfm)
      continue;
    std::vector<std::pair<int, int>> obs;
    for (const ColmapTrackElement& t : p.track) {
      const size_t i = t.image_id - 1;
      if (i < images.size() && !rejected[i] && t.point2D_idx < images[i].features.keypoints.size())
        obs.push_back({static_cast<int>(i), static_cast<int>(t.point2D_idx)});
    }
    if (obs.empty() || static_cast<int>(obs.size()) < options.min_track_length_sfm) continue;
    const Eigen::Vector3d xyz = known ? p.point_in_world : metric_from_colmap * p.point_in_world;
    // The two-image angle test, for the two-view tracks COLMAP was told to keep (known poses).
    if (known && obs.size() == 2 && options.triangulation.keep_two_view_tracks &&
        options.triangulation.min_two_view_angle_deg > 0) {
      const std::vector<Eigen::Vector3d> centres = {CameraCenterInWorld(images[obs[0].first].cam_from_world),
                                                    CameraCenterInWorld(images[obs[1].first].cam_from_world)};
      if (TriangulationAngleDeg(xyz, centres) < options.triangulation.min_two_view_angle_deg) {
        ++out.two_view_dropped;
        continue;
      }
    }
    MapPoint mp;
    mp.point_in_world = xyz.cast<float>();
    mp.color = TrackColor(images, obs);
    mp.error = static_cast<float>(std::max(0.0, p.error));
    mp.track_length = static_cast<uint32_t>(obs.size());
    point_index[pid] = static_cast<int32_t>(out.points.size());
    out.points.push_back(mp);
  }
  for (const auto& [id, ci] : model.images) {
    const size_t i = id - 1;
    if (i >= images.size()) continue;
    // COLMAP writes an image that no verified match reached without its keypoints
    // (tiny seed 3 mapped from 20 frames: one of them): nothing of it was
    // triangulated, so it observes no point and stays out of the map.
    if (ci.point3D_ids.empty()) continue;
    if (ci.point3D_ids.size() != images[i].features.keypoints.size())
      throw InputError(model_dir.string(), 0,
                       fmt::format("COLMAP image {} has {} 2D points, dnd imported {}", ci.name, ci.point3D_ids.size(),
                                   images[i].features.keypoints.size()));
    if (rejected[i]) continue;
    out.registered[i] = 1;
    if (model_poses) out.cam_from_world[i] = metric_from_colmap.TransformPose(ci.cam_from_world);
    for (size_t k = 0; k < ci.point3D_ids.size(); ++k) {
      const auto it = point_index.find(ci.point3D_ids[k]);
      if (it != point_index.end()) out.point_ids[i][k] = it->second;
    }
  }
  return out;
}

}  // namespace

double TriangulationAngleDeg(const Eigen::Vector3d& point, const std::vector<Eigen::Vector3d>& centres) {
  double best = 0;
  for (size_t a = 0; a < centres.size(); ++a)
    for (size_t b = a + 1; b < centres.size(); ++b) {
      const Eigen::Vector3d ra = centres[a] - point, rb = centres[b] - point;
      const double na = ra.norm(), nb = rb.norm();
      if (na <= 0 || nb <= 0) continue;
      best = std::max(best, std::acos(std::clamp(ra.dot(rb) / (na * nb), -1.0, 1.0)));
    }
  return best * 180.0 / M_PI;
}

SfmOutput RunSfm(std::vector<BuildImage>& images, const Kapture& kapture, const fs::path& kapture_dir, bool known,
                 const std::vector<std::pair<int, int>>& pairs, const MapBuildOptions& options,
                 MapBuildReport* report, StageClock* clock) {
  Workspace ws(options.workspace);
  ColmapDriverOptions colmap_options = options.colmap;
  colmap_options.threads = options.threads;
  ColmapDriver colmap(colmap_options, ws.path());
  const ColmapImport import = ImportIntoColmap(images, kapture, pairs, ws.path(), &colmap);
  clock->Done("colmap_import");
  // The unknown-pose mapper keeps COLMAP's matching (not measured with these).
  const bool guided = known && options.sfm_guided_matching;
  const double max_error_px = known ? options.sfm_matching_max_error_px : 4.0;  // COLMAP's default
  colmap.Run("matches_importer", {{"database_path", import.database.string()},
                                  {"match_list_path", import.pairs_file.string()},
                                  {"match_type", "pairs"},
                                  {"SiftMatching.use_gpu", "0"},
                                  {"SiftMatching.guided_matching", guided ? "1" : "0"},
                                  {"SiftMatching.max_error", fmt::format("{}", max_error_px)},
                                  {"SiftMatching.num_threads", colmap.NumThreadsArg()}});
  clock->Done("colmap_matching");
  const fs::path model_dir = ReconstructWithColmap(import, images, known, kapture_dir, ws.path(), options, &colmap, clock);
  ColmapModel model = ReadColmapModel(model_dir);
  Sim3d metric_from_colmap;
  std::vector<char> rejected(images.size(), 0);  // registered by COLMAP, but refused here
  const bool refined = known && options.refine_known_poses;
  if (!known) metric_from_colmap = AlignToKnownPoses(images, kapture_dir, options, &model, &rejected, report, clock);
  if (refined) {
    const AlignmentCheck check = RefineKnownPoses(images, options, &model, &rejected, report, clock);
    report->notes.push_back(fmt::format("known poses refined: {} of {} cameras within {} m and {} deg of their "
                                        "recorded pose (rms {:.4f} m)",
                                        check.inliers, check.checked, options.alignment.max_error_m,
                                        options.alignment_max_rotation_deg, check.rms_m));
  }
  SfmOutput out =
      PointsFromModel(model, model_dir, images, rejected, known, !known || refined, metric_from_colmap, options);
  if (out.two_view_dropped > 0)
    report->notes.push_back(fmt::format("{} two-image points dropped: their rays meet at less than {} deg",
                                        out.two_view_dropped, options.triangulation.min_two_view_angle_deg));
  return out;
}

}  // namespace dnd::internal
