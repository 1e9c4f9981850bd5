#pragma once
// TUM RGB-D (Sturm et al., IROS 2012) -> dnd dataset layout (DESIGN.md §4).
// Input folder: rgb.txt, depth.txt ("timestamp path" lines), optional
// associations.txt ("t_rgb rgb_path t_depth depth_path"), groundtruth.txt
// ("timestamp tx ty tz qx qy qz qw", world_from_cam, 100 Hz), camera.txt (one COLMAP
// model line; TUM's calibration, used as dnd/OpenCV pixel convention).
// Output folder:
//   mapping/   kapture: sensors cam0 + cam0_depth, trajectories, records_camera,
//              records_depth, images (copied byte for byte), .depth (metres)
//   query/     kapture: sensors (cam0), records_camera, images; no poses, no depth
//   query_gt/  kapture: the queries' sensors, trajectories, records_camera,
//              records_depth, .depth
// Kapture timestamps are TUM's RGB timestamps in microseconds; a frame's pose is
// groundtruth.txt interpolated (SLERP on the rotation, linear on the centre) at its
// RGB timestamp minus TumImportOptions::image_delay_s. TUM's depth and colour
// frames are not simultaneous (fr1/rpy: 0-16 ms apart, 0.45 deg of rotation at the
// median); align_depth warps each depth frame to its RGB frame's instant. Image
// paths keep TUM's relative paths ("rgb/<t>.jpg"); depth paths are DepthPathForImage
// of them.
// Frame i (0-based, in RGB time order, after dropping frames without ground
// truth) is a query when query_every > 0 and i % query_every == query_every / 2,
// so that every query has mapping frames on both sides (N = 5: frames 2, 7, 12, ...);
// query_every = 1 sends every frame to the query side (a query-only recording
// whose map comes from another one).
#include <string>

#include "core/fs.h"

namespace dnd {

struct TumImportOptions {
  fs::path camera_file;            // empty = <in>/camera.txt
  int query_every = 0;             // 0 = no queries, 1 = every frame a query, else >= 2
  // Optional person masks, <masks_dir>/<rgb path with .png>, 16-bit instances: copied
  // to the side's masks/ (query_gt/masks/ for queries, mapping/masks/ otherwise).
  fs::path masks_dir;
  double max_association_s = 0.02; // seconds; RGB-depth pairing without associations.txt
  double max_groundtruth_gap_s = 0.1;  // seconds; frames whose bracketing GT samples are
                                        // further apart (or outside GT) are dropped
  double depth_scale = 5000.0;     // TUM: metres = png value / 5000
  // Seconds by which a frame's timestamp trails the instant its image shows: the
  // pose of a frame stamped t is the ground truth at t - image_delay_s (depth frames
  // likewise). TUM stamps a Kinect frame when it reaches the computer, after the
  // exposure, and at fr1/rpy's 54 deg/s (median) every 10 ms is 0.5 deg of
  // rotation. 0 keeps the timestamps as recorded. On fr1/rpy dev 0.020 is where the
  // localiser's rotation errors stop following the ground truth's angular velocity
  // (docs/localize.md, "Timing of the TUM frames"). 0 stays the default: on Bonn crowd
  // positive delays only cost (recall 1.000 at 0, 0.964 at 0.02), and the images'
  // own reprojection between neighbouring frames puts the delay at ~5 ms on TUM and
  // ~0 on Bonn; TUM's 15-20 ms absorbs an inconsistency between distant moments of
  // its ground truth (docs/localize.md, "The default, from both recordings").
  double image_delay_s = 0.0;
  // Warp each depth frame to the instant of its RGB frame with the two interpolated
  // ground-truth poses (forward projection through the camera model, nearest depth
  // kept), so that depth pixel (u, v) is what RGB pixel (u, v) sees. Off by default:
  // on fr1/rpy dev (delay 0.02) it makes neighbouring frames' depth agree better
  // (pixels > 3 % apart 4.3 -> 3.7 % on average) but localisation against the map
  // lifted from it lost 3-4 queries at (0.1 m, 1 deg), which is not understood; so the
  // depth frame is kept as recorded, labelled with the RGB timestamp.
  bool align_depth = false;
  bool Check(std::string* why) const;
};

struct TumImportReport {
  int frames = 0;          // frames written (mapping + query)
  int mapping_frames = 0;
  int query_frames = 0;
  int dropped_no_groundtruth = 0;  // RGB-D pairs outside / in gaps of groundtruth.txt
  int unpaired_rgb = 0;            // RGB frames without a depth partner (no associations file)
  int masks = 0;                   // person masks copied
  int depth_aligned = 0;           // depth frames warped to their RGB instant
  std::string Summary() const;     // one line
};

// Converts `in` to the layout above at `out`, atomically (built in a staging
// folder, renamed into place; `out` is replaced if it exists). Throws InputError
// naming the file (and line) on missing or malformed input; nothing is left at
// `out` on failure.
TumImportReport ImportTum(const fs::path& in, const fs::path& out, const TumImportOptions& options);

}  // namespace dnd
