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
#include "mapping/internal/build_dense.h"
#include "mapping/internal/build_features.h"
#include "mapping/internal/build_image.h"
#include "mapping/internal/build_sfm.h"
#include "mapping/internal/build_transients.h"

namespace dnd {
namespace {

using internal::BuildImage;
using internal::ExtractFeatures;
using internal::FindMovers;
using internal::FuseSensorDepth;
using internal::MoverInstances;
using internal::RemoveTransientDense;
using internal::RemoveTransientPoints;
using internal::RunMvs;
using internal::RunSfm;
using internal::SfmOutput;
using internal::StageClock;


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
  if (!triangulation.Check(&sub)) return fail("triangulation: " + sub);
  if (!(sfm_matching_max_error_px > 0)) return fail("sfm_matching_max_error_px must be > 0");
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
  if (venue_segmenter.trained)
    j["venue_segmenter"] = {{"trained", *venue_segmenter.trained},
                            {"shipped_iou", venue_segmenter.shipped_iou},
                            {"frames_scored", venue_segmenter.frames_scored}};
  nlohmann::json stages = nlohmann::json::object();
  for (const auto& [name, sec] : stage_seconds) stages[name] = sec;
  j["timings_s"] = stages;
  j["notes"] = notes;
  return j;
}

namespace {

struct BuildPlan {
  MapSource source = MapSource::kAuto;
  MapPoses poses = MapPoses::kAuto;
  bool known = false;  // poses == kKnown
};

// The source and the poses the recording allows (auto resolved), or a thrown
// InputError naming what is missing.
BuildPlan PlanBuild(const Kapture& kapture, const fs::path& kapture_dir, const MapBuildOptions& options,
                    MapBuildReport* report) {
  BuildPlan plan;
  plan.source =
      options.source != MapSource::kAuto ? options.source : (kapture.HasDepth() ? MapSource::kDepth : MapSource::kSfm);
  plan.poses = options.poses != MapPoses::kAuto ? options.poses
                                                : (kapture.HasTrajectories() ? MapPoses::kKnown : MapPoses::kUnknown);
  report->source = MapSourceToString(plan.source);
  report->poses = MapPosesToString(plan.poses);
  const std::string trajectories_file = (kapture_dir / "sensors" / "trajectories.txt").string();
  if (!kapture.HasTrajectories())
    throw InputError(trajectories_file, 0,
                     plan.poses == MapPoses::kKnown
                         ? "--poses known needs trajectories, and the mapping kapture has none"
                         : "the mapping kapture has no trajectories: an unknown-pose reconstruction has no metric "
                           "reference (known camera positions) to be scaled by, and dnd will not emit an unscaled "
                           "map as if it were metric");
  if (plan.source == MapSource::kDepth && !kapture.HasDepth())
    throw InputError((kapture_dir / "sensors" / "records_depth.txt").string(), 0,
                     "--source depth needs depth records, and the mapping kapture has none");
  if (plan.source == MapSource::kDepth && plan.poses == MapPoses::kUnknown)
    throw InputError("--source depth needs known poses (use --source sfm for --poses unknown)");
  if (options.dense && plan.source != MapSource::kDepth)
    throw InputError("--dense fuses sensor depth and needs --source depth (use --mvs for an image-only dense map)");
  plan.known = plan.poses == MapPoses::kKnown;
  return plan;
}

// The database images, in capture order (sequential pairs rely on it).
std::vector<BuildImage> CollectImages(const Kapture& kapture, const fs::path& kapture_dir, const BuildPlan& plan,
                                      const MapBuildOptions& options, MapBuildReport* report) {
  const std::string records_file = (kapture_dir / "sensors" / "records_camera.txt").string();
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
    ++report->images_total;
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
    if (plan.known && !pose) {
      ++skipped_unposed;
      continue;
    }
    if (plan.source == MapSource::kDepth) {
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
    report->notes.push_back(fmt::format("{} images without a pose were skipped", skipped_unposed));
  if (skipped_no_depth > 0)
    report->notes.push_back(fmt::format("{} images without a depth record were skipped", skipped_no_depth));
  if (static_cast<int>(images.size()) < std::max(2, options.min_registered_images))
    throw InputError(records_file, 0,
                     fmt::format("{} usable images (need at least {})", images.size(),
                                 std::max(2, options.min_registered_images)));
  return images;
}

std::vector<std::pair<int, int>> SelectPairs(const std::vector<BuildImage>& images, bool known,
                                             const MapBuildOptions& options) {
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
  return SelectImagePairs(static_cast<int>(images.size()), pair_poses, pair_descriptors, pair_options);
}

// --source depth: the lifted keypoints joined into tracks along the pairs' matches.
void TracksFromDepth(const std::vector<BuildImage>& images, const Kapture& kapture,
                     const std::vector<std::pair<int, int>>& pairs, const MapBuildOptions& options,
                     std::vector<MapPoint>* points, std::vector<std::vector<int32_t>>* point_ids,
                     MapBuildReport* report) {
  std::vector<DepthTrackView> views(images.size());
  for (size_t i = 0; i < images.size(); ++i) {
    views[i].camera = &kapture.Sensor(images[i].camera_id).camera;
    views[i].cam_from_world = images[i].cam_from_world;
    views[i].keypoints = &images[i].features.keypoints;
    views[i].descriptors = &images[i].features.descriptors;
    views[i].lifted = &images[i].lifted;
  }
  DepthTracksResult tracks = MergeDepthTracks(views, pairs, options.depth);
  *points = std::move(tracks.points);
  *point_ids = std::move(tracks.point_ids);
  int64_t no_depth = 0, edge = 0, total = 0;
  for (const BuildImage& im : images) {
    no_depth += im.lifted.num_no_depth;
    edge += im.lifted.num_on_edge;
    total += static_cast<int64_t>(im.features.keypoints.size());
  }
  report->notes.push_back(fmt::format(
      "{} of {} keypoints lifted ({} without depth, {} on depth edges), {} matches joined, {} matches refused "
      "(tracks disagreed or shared a view)",
      tracks.lifted_keypoints, total, no_depth, edge, tracks.matches, tracks.split_observations));
}

// The bundle's cameras and images (those in `in_bundle`) with their observations;
// `bundle_index` maps each build image to its bundle image (-1 = not in it).
MapBundle AssembleBundle(const std::vector<BuildImage>& images, const std::vector<char>& in_bundle,
                         const std::vector<std::vector<int32_t>>& point_ids, const Kapture& kapture,
                         std::vector<int>* bundle_index) {
  MapBundle map;
  bundle_index->assign(images.size(), -1);
  for (size_t i = 0; i < images.size(); ++i) {
    if (!in_bundle[i]) continue;
    const BuildImage& im = images[i];
    if (!map.cameras.count(im.camera_id)) map.cameras[im.camera_id] = kapture.Sensor(im.camera_id).camera;
    MapImage mi;
    mi.name = im.record->path;
    mi.camera_id = im.camera_id;
    mi.cam_from_world = im.cam_from_world;
    mi.keypoints = im.features.keypoints;
    mi.descriptors = im.features.descriptors;
    mi.point_ids = point_ids[i];
    (*bundle_index)[i] = static_cast<int>(map.images.size());
    map.images.push_back(std::move(mi));
  }
  return map;
}

// The floor and the ceiling: from the dense cloud when there is one (more samples),
// else the sparse points. Then the bundle stores the cloud in block order with its
// index, for the depth prior's culling (after the fit, whose samples keep the
// fusion's order).
void FitPlanesAndBlocks(MapBundle* map, MapBuildReport* report, StageClock* clock) {
  std::vector<Rigid3d> cams;
  for (const MapImage& mi : map->images) cams.push_back(mi.cam_from_world);
  std::vector<Eigen::Vector3d> pts;
  if (!map->dense.empty())
    for (const DensePoint& p : map->dense) pts.push_back(p.point_in_world.cast<double>());
  else
    for (const MapPoint& p : map->points) pts.push_back(p.point_in_world.cast<double>());
  const VenuePlanes planes = FitVenuePlanes(pts, cams);
  report->floor = planes.floor;
  report->ceiling = planes.ceiling;
  SetVenuePlanes(planes, map);
  clock->Done("floor_plane");
  if (!map->dense.empty()) {
    map->dense_blocks = std::make_shared<const DenseBlockIndex>(SortDenseIntoBlocks(&map->dense));
    clock->Done("dense_blocks");
  }
}

// The manifest's info: source, poses, the options that shaped the map, the build
// report and its timings, the input folder.
nlohmann::json BuildInfo(const MapBuildReport& report, const MapBuildOptions& options, MapPoses poses,
                         const fs::path& kapture_dir) {
  nlohmann::json info = nlohmann::json::object();
  info["source"] = report.source;
  info["poses"] = report.poses;
  info["options"] = {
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
  if (report.source == "sfm")
    info["options"]["sfm"] = {{"keep_two_view_tracks", options.triangulation.keep_two_view_tracks},
                              {"min_angle_deg", options.triangulation.min_angle_deg},
                              {"min_two_view_angle_deg", options.triangulation.min_two_view_angle_deg},
                              {"complete_max_reproj_error_px", options.triangulation.complete_max_reproj_error_px},
                              {"merge_max_reproj_error_px", options.triangulation.merge_max_reproj_error_px},
                              {"guided_matching", options.sfm_guided_matching},
                              {"matching_max_error_px", options.sfm_matching_max_error_px}};
  if (poses == MapPoses::kUnknown)
    info["options"]["prior_ba"] = {{"enabled", options.position_prior_ba},
                                   {"prior_stride", options.position_prior_ba ? options.prior_ba.prior_stride : 0},
                                   {"position_sigma_m", options.prior_ba.adjustment.position_sigma_m}};
  info["build"] = report.ToJson();
  nlohmann::json timings = nlohmann::json::object();
  for (const auto& [name, sec] : report.stage_seconds) timings[name] = sec;
  info["timings_s"] = timings;
  info["input"] = fs::absolute(kapture_dir).lexically_normal().string();
  return info;
}

}  // namespace

MapBundle BuildMap(const fs::path& kapture_dir, const MapBuildOptions& options, MapBuildReport* report_out) {
  std::string why;
  if (!options.Check(&why)) throw InputError("map options: " + why);
  MapBuildReport report;
  StageClock clock(&report.stage_seconds);

  if (!fs::is_directory(kapture_dir)) throw InputError(kapture_dir.string(), 0, "mapping folder does not exist");
  if (!fs::is_directory(kapture_dir / "sensors"))
    throw InputError(kapture_dir.string(), 0, "not a kapture folder (no sensors/ inside; expected DATASET/mapping)");
  const Kapture kapture = ReadKapture(kapture_dir);
  const BuildPlan plan = PlanBuild(kapture, kapture_dir, options, &report);
  const MapSource source = plan.source;
  std::vector<BuildImage> images = CollectImages(kapture, kapture_dir, plan, options, &report);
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

  const auto pairs = SelectPairs(images, plan.known, options);
  report.pairs = static_cast<int>(pairs.size());
  clock.Done("pairs");

  std::vector<MapPoint> points;
  std::vector<std::vector<int32_t>> point_ids;
  std::vector<char> in_bundle(images.size(), 1);
  if (source == MapSource::kDepth) {
    TracksFromDepth(images, kapture, pairs, options, &points, &point_ids, &report);
    clock.Done("tracks");
    // The points the recording saw through, timed apart from the track merge: the two
    // grow differently with the run (docs/mapping.md, "Scaling with the mapping run").
    if (transient_test) {
      Timer transient_timer;
      report.transients.sparse_removed =
          RemoveTransientPoints(transient_views, options.transients, &points, &point_ids);
      report.transients.seconds += transient_timer.ElapsedMs() / 1000.0;
      clock.Done("transient_points");
    }
  } else {
    SfmOutput sfm = RunSfm(images, kapture, kapture_dir, plan.known, pairs, options, &report, &clock);
    points = std::move(sfm.points);
    point_ids = std::move(sfm.point_ids);
    for (size_t i = 0; i < images.size(); ++i) {
      in_bundle[i] = sfm.registered[i];
      images[i].cam_from_world = sfm.cam_from_world[i];
    }
  }

  std::vector<int> bundle_index;
  MapBundle map = AssembleBundle(images, in_bundle, point_ids, kapture, &bundle_index);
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
    std::vector<DensePoint> mvs = RunMvs(&map, images, bundle_index, kapture, kapture_dir, options,
                                         mvs_votes ? &report.transients : nullptr);
    map.dense.insert(map.dense.end(), mvs.begin(), mvs.end());
    if (mvs_votes) CountPoints(map, &report);  // its depth maps removed sparse points
    clock.Done("mvs");
  }
  report.dense_points = map.dense.size();
  FitPlanesAndBlocks(&map, &report, &clock);
  map.info = BuildInfo(report, options, plan.poses, kapture_dir);
  if (report_out) *report_out = report;
  return map;
}

}  // namespace dnd
