#include "tools/map_cli.h"

#include <optional>

#include "core/error.h"
#include "core/fs.h"
#include "query/map_bundle_build.h"

namespace dnd {

MapBuildOptions MapBuildOptionsFrom(const MapFlags& flags) {
  MapBuildOptions options;
  options.source = MapSourceFromString(flags.source);
  options.poses = MapPosesFromString(flags.poses);
  options.mvs = flags.mvs;
  options.dense = flags.dense;
  options.person_masks = !flags.keep_people;
  options.remove_transients = !flags.keep_transients;
  options.threads = flags.threads;
  options.features.max_features = flags.max_features;
  options.features.first_octave = flags.first_octave;
  options.features.target_features = flags.target_features;
  options.features.soft_target_features = flags.soft_target_features;
  options.pairs.sequential_overlap = flags.sequential_overlap;
  options.pairs.pose_neighbors = flags.pose_neighbors;
  options.pairs.retrieval_neighbors = flags.retrieval_pairs;
  options.colmap.binary = flags.colmap;
  options.workspace = flags.workspace;
  options.position_prior_ba = !flags.no_prior_ba;
  options.refine_known_poses = flags.refine_known_poses;
  options.known_pose_refinement.position_sigma_m = flags.refine_position_sigma;
  options.known_pose_refinement.orientation_sigma_deg = flags.refine_orientation_sigma;
  options.prior_ba.adjustment.position_sigma_m = flags.prior_sigma;
  options.prior_ba.prior_stride = flags.prior_stride;
  options.pairs.exhaustive_up_to = flags.exhaustive_up_to;
  options.mapper.abs_pose_min_num_inliers = flags.abs_pose_min_inliers;
  options.mapper.abs_pose_min_inlier_ratio = flags.abs_pose_min_inlier_ratio;
  options.mapper.init_min_tri_angle_deg = flags.init_min_tri_angle;
  options.triangulation.keep_two_view_tracks = flags.sfm_two_view_tracks == "keep";
  options.triangulation.min_angle_deg = flags.sfm_min_angle;
  options.triangulation.min_two_view_angle_deg = flags.sfm_min_two_view_angle;
  options.triangulation.complete_max_reproj_error_px = flags.sfm_complete_max_error;
  options.triangulation.merge_max_reproj_error_px = flags.sfm_merge_max_error;
  options.sfm_guided_matching = flags.sfm_guided_matching;
  options.sfm_matching_max_error_px = flags.sfm_matching_max_error;
  std::string why;
  if (!options.Check(&why)) throw InputError("dnd map: " + why);
  if (flags.refine_known_poses && (flags.source == "depth" || flags.poses == "unknown"))
    throw InputError("dnd map: --refine-known-poses refines the known poses of a --source sfm map; got --source " +
                     flags.source + " --poses " + flags.poses);
  return options;
}

VenueTrainingOptions VenueTrainingOptionsFrom(const MapFlags& flags) {
  VenueTrainingOptions venue;
  venue.input = flags.input;
  venue.out = flags.out;
  venue.no_venue_segmenter = flags.no_venue_segmenter;
  venue.venue_segmenter_steps = flags.venue_segmenter_steps;
  venue.venue_segmenter_threshold = flags.venue_segmenter_threshold;
  venue.keep_shipped_segmenter_iou = flags.keep_shipped_segmenter_iou;
  venue.no_venue_network = flags.no_venue_network;
  venue.venue_network_steps = flags.venue_network_steps;
  venue.threads = flags.threads;
  return venue;
}

MapBuildReport BuildAndSaveMap(const MapFlags& flags, const MapBuildOptions& options, const fs::path& out,
                               const VenueTrainingOptions* venue, const nlohmann::json& partition) {
  MapBuildReport report;
  // A recording without depth teaches the venue network with the MVS depth maps,
  // written for it beside the build and removed after it.
  std::optional<ScopedTempDir> mvs_depth;
  MapBuildOptions build = options;
  if (venue && !venue->no_venue_network && options.source == MapSource::kSfm && options.mvs) {
    mvs_depth.emplace("dnd_map_mvs_depth");
    build.mvs_depth_out = mvs_depth->path();
  }
  MapBundle map = BuildMapBundle(flags.input, build, &report);
  if (!partition.is_null()) map.info["partition"] = partition;
  // The venue's models train on the staged bundle, so a failure or a kill at any
  // point leaves no (or the old) bundle at --out.
  StagedBundleStep train_venue;
  if (venue)
    train_venue = [venue, &build](const fs::path& bundle, MapBuildReport* r) {
      TrainVenueSegmenter(*venue, bundle, r);
      TrainVenueNetwork(*venue, bundle, r, build.mvs_depth_out);
    };
  SaveMapBundle(map, out, &report, train_venue);
  return report;
}

}  // namespace dnd
