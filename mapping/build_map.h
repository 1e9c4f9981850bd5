#pragma once
// Building a metric venue map bundle from a mapping kapture (`dnd map`), from one of
// two sources of metric 3D (DESIGN.md §6, issue "Mapping"):
//  - sfm:   dnd's RootSIFT features imported into COLMAP, matched over selected pairs
//           (CPU), then `point_triangulator` with the known poses (metric by
//           construction; COLMAP keeps the poses fixed in its bundle adjustment), or,
//           with unknown poses, `mapper` followed by a similarity alignment to the
//           known camera positions (fails when there is no metric reference).
//           Distorted cameras are handled by undistorting the keypoints through the
//           camera model into a PINHOLE camera at the COLMAP boundary, so COLMAP never
//           sees a distortion model (Debian's COLMAP 3.8 aborts in bundle adjustment
//           with TUM's FULL_OPENCV calibration).
//  - depth: keypoints lifted with the registered sensor depth and merged into tracks
//           (mapping/depth_lifting.h).
// Both give the same bundle: database images with keypoints, uint8 RootSIFT
// descriptors and keypoint -> point ids, and the points. Optional dense clouds
// (sensor-depth fusion with --dense, CPU MVS with --mvs) go to MapBundle::dense.
// The retrieval index is added by the caller (localize/retrieval.h), which sits
// above this layer.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/features.h"
#include "core/fs.h"
#include "fusion/depth_fusion.h"
#include "fusion/point_cloud_filter.h"
#include "fusion/transient_removal.h"
#include "mapping/colmap_driver.h"
#include "mapping/depth_lifting.h"
#include "mapping/floor_plane.h"
#include "mapping/map_bundle.h"
#include "mapping/metric_alignment.h"
#include "mapping/mvs.h"
#include "mapping/pair_selection.h"
#include "mapping/prior_bundle_adjustment.h"
#include "mapping/track_transients.h"

namespace dnd {

enum class MapSource { kAuto, kSfm, kDepth };
enum class MapPoses { kAuto, kKnown, kUnknown };
std::string MapSourceToString(MapSource source);         // "auto" | "sfm" | "depth"
MapSource MapSourceFromString(const std::string& name);  // throws InputError
std::string MapPosesToString(MapPoses poses);            // "auto" | "known" | "unknown"
MapPoses MapPosesFromString(const std::string& name);    // throws InputError

// FeatureOptions with the doubled first octave: MapBuildOptions' default.
inline FeatureOptions MapFeatureOptions() {
  FeatureOptions features;
  features.first_octave = -1;
  return features;
}

struct MapBuildOptions {
  // auto: depth when the mapping kapture has depth records, else sfm.
  MapSource source = MapSource::kAuto;
  // auto: known when the mapping kapture has trajectories, else unknown (which then
  // fails: an unknown-pose map needs known positions as its metric reference).
  MapPoses poses = MapPoses::kAuto;
  bool mvs = false;    // CPU PatchMatch MVS (mapping/mvs.h) into MapBundle::dense
  bool dense = false;  // fuse the sensor depth maps (fusion/) into MapBundle::dense
  // --dense: sensor depth inside the recording's person masks
  // (<kapture>/masks/<image>.png, grown by person_mask_grow_px) is left out of the
  // fused cloud, so that people who walked through the mapping run leave no points
  // in front of the background (free-space carving at query time misses some).
  // Frames without a mask file are used whole. On the eight tiny eval venues F+B
  // 0.110 -> 0.102 (seed 6: 0.124 -> 0.093), F+B no worse on any. The keypoints keep
  // their depth: lifting them only where no mask is cost localisation (seed 7,
  // recall at 0.1 m / 1 deg 0.93 -> 0.67; seed 2 lost a frame).
  bool person_masks = true;
  int person_mask_grow_px = 2;
  // Transient removal without masks (fusion/transient_removal.h), --source depth: the
  // recording's own depth maps vote out what moved. Pixels found transient are left
  // out of the lifted keypoints and of the --dense fusion (as a person mask is), and
  // every map point (sparse and dense) that the recording saw through is removed.
  // The pixels become the bundle's mover masks (MapBundle::mover_masks). Real venue
  // recordings come without person masks; this is what keeps their people out of
  // the map (issue: on the Bonn crowd 76 % of the prior's static pixels were ghosts).
  // --source sfm (no depth maps): the test of mapping/track_transients.h instead,
  // on the triangulated points, before --mvs (which they seed): points that the
  // other views saw through, or that float in front of (or lie behind) everything
  // their own observers saw around them, are removed.
  bool remove_transients = true;
  TransientTestOptions transients;
  TrackTransientOptions track_transients;
  int threads = 0;     // COLMAP threads (0 = all); dnd's TBB pool is set by the caller
  bool progress = true;  // progress bars on stderr (when it is a terminal)

  // Database features: the doubled first octave (-1) at every size. At 640x480 it
  // finds ~2.3x the keypoints of octave 0 and the TUM depth map gets 21,435 points
  // instead of 8,728, so the map prior covers twice the pixels (coverage 0.108 against
  // 0.052 at the query poses). Queries use octave 0 (LocalizerOptions::features)
  // against either; max_features, the thresholds and octave_layers must match them.
  FeatureOptions features = MapFeatureOptions();
  // Pairs; with unknown poses all of them up to 60 images (exhaustive_up_to): on the
  // synthetic venue's 40-frame loop the selected pairs left 10 frames unregistered.
  PairSelectionOptions pairs = [] {
    PairSelectionOptions o;
    o.exhaustive_up_to = 60;
    return o;
  }();
  DepthLiftingOptions depth;
  ColmapDriverOptions colmap;
  double max_reprojection_error_px = 4.0;  // SfM points with a larger mean error are dropped
  int min_track_length_sfm = 2;            // SfM points seen by fewer images are dropped
  // --source sfm with known poses: COLMAP's point_triangulator (Mapper.tri_*).
  struct SfmTriangulation {
    // COLMAP ignores a keypoint matched in one other image only (its default,
    // Mapper.tri_ignore_two_view_tracks = 1): safe for an incremental model whose
    // poses are unsure, but at known poses those tracks are most of what a near
    // surface seen by two frames gives. Kept (with min_two_view_angle_deg and guided
    // matching), tiny seeds 1-8: 1,518 -> 2,286 points per map, registered 100-102 ->
    // 110-111 of 120, prior AbsRel 0.33 -> 0.18; off by default because they do not
    // remove the wrong poses: 0, 3, 4, 6 over four builds against main's 1-5 (COLMAP's
    // matching differs per run), and TUM fr1 dev gains nothing (docs/mapping.md,
    // "Rebuilt: the wrong poses are the build's draw").
    bool keep_two_view_tracks = false;
    // Mapper.tri_min_angle and Mapper.filter_min_tri_angle (COLMAP: 1.5 deg).
    double min_angle_deg = 1.5;
    // With keep_two_view_tracks: points seen by two images only, whose rays meet at a
    // smaller angle, are dropped after the model is read (COLMAP has one bound for
    // every track): depth error grows as 1 / angle and a second image cannot check the
    // first. 5 deg: about
    // 2 % depth error at 0.5 px on a 320x240 frame (f 260 px).
    double min_two_view_angle_deg = 5.0;
    double complete_max_reproj_error_px = 4.0;  // Mapper.tri_complete_max_reproj_error
    double merge_max_reproj_error_px = 4.0;     // Mapper.tri_merge_max_reproj_error
    bool Check(std::string* why) const {
      if (!(min_angle_deg >= 0 && min_angle_deg < 90 && min_two_view_angle_deg >= 0 && min_two_view_angle_deg < 90)) {
        if (why) *why = "triangulation angles must be in [0, 90) deg";
        return false;
      }
      if (!(complete_max_reproj_error_px > 0 && merge_max_reproj_error_px > 0)) {
        if (why) *why = "triangulation reprojection errors must be > 0";
        return false;
      }
      return true;
    }
  } triangulation;
  // --source sfm, known poses: COLMAP's guided matching (SiftMatching.guided_matching):
  // after the two-view geometry, the descriptors are matched again among the keypoints
  // it admits, so the ratio test no longer loses a match to a look-alike elsewhere.
  // The unknown-pose mapper keeps COLMAP's matching (not measured with it). Off: alone it
  // left 1, 4 and 5 wrong poses in three builds of tiny 1-8 (main 1-5), at 2 px 2-3.
  bool sfm_guided_matching = false;
  // The epipolar bound of the two-view geometry at known poses (SiftMatching.max_error,
  // px; the verification's and the guided matches'). COLMAP's 4 px lets guided matching pair
  // look-alikes along the epipolar line: on the analytic room (tests/mapping/mini_scene.h,
  // 320x240) the prior's AbsRel went 0.0073 -> 0.038 at 4 px, 0.012 at 2 px, 0.010 at 1 px.
  double sfm_matching_max_error_px = 4.0;
  Sim3RansacOptions alignment;             // --poses unknown: COLMAP frame -> metric
  double alignment_max_rotation_deg = 2.0; // ... inlier cameras agree in rotation within this
  // ... and at least this fraction of the registered posed cameras must be inliers:
  // fewer means COLMAP's model is internally consistent but wrong (e.g. a
  // homography-initialised near-planar pair resolved to the wrong decomposition),
  // and the build fails instead of writing a map that is right only near a few cameras.
  double alignment_min_inlier_ratio = 0.8;
  int min_registered_images = 3;           // fewer: the build fails
  // --poses unknown: after the similarity, a bundle adjustment of COLMAP's model with
  // the known camera positions as priors (mapping/prior_bundle_adjustment.h); the
  // similarity alone cannot undo the bends of an incremental model on a long loop.
  // Then every registered camera is checked against its known pose (alignment.max_error_m,
  // alignment_max_rotation_deg): those that disagree are left out of the bundle, and
  // fewer than alignment_min_inlier_ratio agreeing fails the build.
  // --poses unknown: COLMAP mapper options. COLMAP's defaults are 30, 0.25 and 16; with
  // 30 / 0.25 the venue's seed 7 registered 35-39 of 40 frames from run to run (COLMAP's
  // geometric verification is not repeatable), with 15 / 0.15 all 40 in four runs. A
  // wrong registration that this admits is caught by the check after the adjustment.
  struct Mapper {
    int abs_pose_min_num_inliers = 15;      // Mapper.abs_pose_min_num_inliers
    double abs_pose_min_inlier_ratio = 0.15;  // Mapper.abs_pose_min_inlier_ratio
    double init_min_tri_angle_deg = 16.0;   // Mapper.init_min_tri_angle
  } mapper;
  bool position_prior_ba = true;
  // --refine-known-poses (--source sfm at known poses): after COLMAP triangulates at the
  // known poses, a bundle adjustment with every known pose as a prior (position and
  // orientation) moves them to where the images agree; the adjusted poses are the map's.
  // For poses whose camera centres are a few millimetres off, which small baselines turn
  // into depth error: the Bonn crowd's marker-to-camera transform estimated from data
  // (its MVS prior 11 % too far, 1 % after; docs/mapping.md, "Known poses refined").
  // Off by default: on TUM fr1 it loses two weak queries (docs there).
  bool refine_known_poses = false;
  PriorBundleAdjustmentOptions known_pose_refinement = [] {
    PriorBundleAdjustmentOptions o;
    o.position_sigma_m = 0.002;  // 1 cm let the map shrink by a tenth on TUM fr1
    o.orientation_sigma_deg = 1.0;
    return o;
  }();
  struct PriorBa {
    PriorBundleAdjustmentOptions adjustment;
    // Priors on images whose COLMAP id (capture order, from 1) is a multiple of this:
    // 1 = all; 2 leaves every other camera free, to measure what the priors do not give.
    int prior_stride = 1;
  } prior_ba;

  // --dense: fusion of the sensor depth maps, then PCL filtering.
  DepthFusionOptions dense_fusion = [] {
    DepthFusionOptions o;
    o.min_consistent_views = 2;
    o.max_relative_depth_error = 0.02;
    o.pixel_step = 2;
    return o;
  }();
  PointCloudFilterOptions dense_filter;
  MvsOptions mvs_options;  // --mvs
  // With --mvs: each image's MVS depth is also written here as a kapture (sensors +
  // depth records at the image's resolution), for the venue network to learn from
  // (tools/venue_training.h); empty = not written. Not part of the map.
  fs::path mvs_depth_out;

  // COLMAP workspace; empty = a temporary folder removed after the run.
  fs::path workspace;
  // Only these mapping images (kapture image paths), when not empty: one partition of
  // a partitioned build (mapping/partition_recording.h). Everything else (pairs,
  // tracks, the transient test's views, the dense fusion) sees only them. A name the
  // recording does not have fails the build.
  std::vector<std::string> only_images;
  bool Check(std::string* why) const;
};

struct MapBuildReport {
  std::string source;  // resolved: "sfm" | "depth"
  std::string poses;   // resolved: "known" | "unknown"
  int images_total = 0;       // camera records considered
  int images_registered = 0;  // images in the bundle that observe at least one point
  size_t points = 0;
  size_t dense_points = 0;
  int64_t observations = 0;   // keypoints with a point id
  double mean_track_length = 0.0;
  double mean_reprojection_error_px = 0.0;
  int pairs = 0;              // image pairs matched
  // The transient test, what each part removed: --source depth (pixels, keypoints,
  // points); --source sfm (tracks_ran: the track test, then with --mvs the MVS depth
  // maps' votes; sparse_removed counts both, dense_removed the MVS points).
  struct Transients {
    bool ran = false;                               // the depth test (its mover masks train the venue segmenter)
    bool tracks_ran = false;                        // the SfM track test
    int64_t points_tested = 0;                      // the track test
    int64_t mvs_sparse_removed = 0;                 // --source sfm --mvs: sparse points the MVS depth maps saw through
    int64_t cells_tested = 0, cells_transient = 0;  // the per-pixel test
    int64_t keypoints_unlifted = 0;                 // keypoints on transient pixels
    int64_t sparse_removed = 0, dense_removed = 0;  // the point test
    int64_t mask_pixels = 0;                        // mover-mask pixels over all images
    int masked_images = 0;                          // images with a non-empty mover mask
    double seconds = 0.0;
  } transients;
  // --poses unknown: similarity alignment to the known camera positions.
  std::optional<double> alignment_rms_m;
  int alignment_inliers = 0;
  std::optional<FloorPlane> floor;
  std::optional<FloorPlane> ceiling;  // normal pointing down; only with a floor
  // The venue's own segmenter (tools/venue_training.h): how well the shipped one
  // agreed with the mover masks, and whether a venue model was trained for that.
  struct VenueSegmenter {
    std::optional<bool> trained;  // unset: not decided (no mover masks, or turned off)
    double shipped_iou = 0;
    int frames_scored = 0;
  } venue_segmenter;
  std::vector<std::pair<std::string, double>> stage_seconds;  // in run order
  std::vector<std::string> notes;  // non-fatal observations (skipped records, ...)

  std::string Summary() const;  // several lines, for the CLI
  nlohmann::json ToJson() const;
};

// Builds the map. `mapping_kapture_dir` holds sensors/ (DESIGN.md §4). Throws
// InputError on bad input (missing folder or images, no images, options that
// contradict the data, no metric reference for unknown poses, COLMAP failures with
// its log tail); nothing is written outside the (temporary) COLMAP workspace, so a
// failed build leaves no bundle. The report (optional) is filled on success.
MapBundle BuildMap(const fs::path& mapping_kapture_dir, const MapBuildOptions& options,
                   MapBuildReport* report = nullptr);

}  // namespace dnd
