#pragma once
// `dnd map`'s flags and the build they run (tools/cmd_map.cc), shared with `dnd demo`,
// which builds its map in process exactly as `dnd map` would.
#include <string>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "mapping/build_map.h"
#include "tools/venue_training.h"

namespace dnd {

struct MapFlags {
  std::string input, out, source = "auto", poses = "auto", workspace, json;
  bool mvs = false, dense = false, keep_people = false, keep_transients = false, no_venue_segmenter = false;
  bool no_venue_network = false;
  int venue_segmenter_steps = VenueTrainingOptions{}.venue_segmenter_steps;
  double venue_segmenter_threshold = VenueTrainingOptions{}.venue_segmenter_threshold;
  double keep_shipped_segmenter_iou = VenueTrainingOptions{}.keep_shipped_segmenter_iou;
  int venue_network_steps = VenueTrainingOptions{}.venue_network_steps;
  int threads = 0;
  int max_features = FeatureOptions{}.max_features;
  int first_octave = MapBuildOptions{}.features.first_octave;
  int target_features = MapBuildOptions{}.features.target_features;
  int soft_target_features = MapBuildOptions{}.features.soft_target_features;
  int sequential_overlap = PairSelectionOptions{}.sequential_overlap;
  int pose_neighbors = PairSelectionOptions{}.pose_neighbors;
  int retrieval_pairs = PairSelectionOptions{}.retrieval_neighbors;
  std::string colmap = "colmap";
  bool no_prior_ba = false;
  bool refine_known_poses = MapBuildOptions{}.refine_known_poses;
  double refine_position_sigma = MapBuildOptions{}.known_pose_refinement.position_sigma_m;
  double refine_orientation_sigma = MapBuildOptions{}.known_pose_refinement.orientation_sigma_deg;
  double prior_sigma = PriorBundleAdjustmentOptions{}.position_sigma_m;
  int prior_stride = 1;
  int exhaustive_up_to = MapBuildOptions{}.pairs.exhaustive_up_to;
  int abs_pose_min_inliers = MapBuildOptions{}.mapper.abs_pose_min_num_inliers;
  double abs_pose_min_inlier_ratio = MapBuildOptions{}.mapper.abs_pose_min_inlier_ratio;
  double init_min_tri_angle = MapBuildOptions{}.mapper.init_min_tri_angle_deg;
  std::string sfm_two_view_tracks = MapBuildOptions{}.triangulation.keep_two_view_tracks ? "keep" : "ignore";
  double sfm_min_angle = MapBuildOptions{}.triangulation.min_angle_deg;
  double sfm_min_two_view_angle = MapBuildOptions{}.triangulation.min_two_view_angle_deg;
  double sfm_complete_max_error = MapBuildOptions{}.triangulation.complete_max_reproj_error_px;
  double sfm_merge_max_error = MapBuildOptions{}.triangulation.merge_max_reproj_error_px;
  bool sfm_guided_matching = MapBuildOptions{}.sfm_guided_matching;
  double sfm_matching_max_error = MapBuildOptions{}.sfm_matching_max_error_px;
};
// What a partition plan stores for its jobs: every part is built with the same flags.
NLOHMANN_DEFINE_TYPE_NON_INTRUSIVE_WITH_DEFAULT(MapFlags, input, out, source, poses, workspace, json, mvs, dense,
                                                keep_people, keep_transients, no_venue_segmenter, no_venue_network,
                                                venue_segmenter_steps, venue_segmenter_threshold, keep_shipped_segmenter_iou,
                                                venue_network_steps,
                                                threads, max_features, first_octave, target_features, soft_target_features,
                                                sequential_overlap, pose_neighbors, retrieval_pairs, colmap,
                                                no_prior_ba, refine_known_poses, refine_position_sigma,
                                                refine_orientation_sigma, prior_sigma, prior_stride, exhaustive_up_to,
                                                abs_pose_min_inliers, abs_pose_min_inlier_ratio, init_min_tri_angle,
                                                sfm_two_view_tracks, sfm_min_angle, sfm_min_two_view_angle,
                                                sfm_complete_max_error, sfm_merge_max_error, sfm_guided_matching,
                                                sfm_matching_max_error)

// The build options `flags` ask for; throws InputError naming the bad value.
MapBuildOptions MapBuildOptionsFrom(const MapFlags& flags);
// The venue's models' training that `flags` ask for (input, out and threads too).
VenueTrainingOptions VenueTrainingOptionsFrom(const MapFlags& flags);

// Builds the bundle of flags.input with its retrieval index (query/map_bundle_build.h),
// records `partition` (when not null) in its manifest, and saves it to `out`; the
// venue's models train on the staged bundle when `venue` is given.
MapBuildReport BuildAndSaveMap(const MapFlags& flags, const MapBuildOptions& options, const fs::path& out,
                               const VenueTrainingOptions* venue, const nlohmann::json& partition);

}  // namespace dnd
