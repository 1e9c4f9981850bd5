#pragma once
// The map bundle (DESIGN.md §4): everything the localiser and the depth stage need
// from a mapped venue, independent of how it was made (SfM or depth sensors).
// On disk, a directory:
//   manifest.json   {"format": "dnd-map", "version": kMapBundleVersion, "points": N,
//                    "images": M, "cameras": {...}, "source": "sfm|depth", "options": {...},
//                    "timings_s": {...}}
//   points.ply      the cloud for viewers (binary little-endian, xyz + rgb)
//   points.bin      per-point xyz, rgb, reprojection error, track length
//   images.bin      database images: name, camera id, cam_from_world, keypoints,
//                   RootSIFT descriptors (uint8), keypoint -> point id (-1 = none)
//   dense.bin       optional dense cloud (xyz, normal, rgb, observing image indices)
//                   from MVS / depth fusion, in block order when dense_blocks.bin exists
//   dense_blocks.bin  optional spatial index of dense.bin (mapping/dense_blocks.h);
//                   bundles without it get one built at load
//   retrieval.bin   optional retrieval index written by localize/ (opaque here)
//   masks/<image>.png  optional: the recording's movers found by the transient test
//                   (16-bit instances, the kapture mask layout)
// Written to a staging dir and renamed on success (core/fs.h).
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/features.h"
#include "core/fs.h"
#include "core/plane3d.h"
#include "core/rigid3.h"
#include "mapping/dense_blocks.h"

namespace dnd {

// 2: dense points carry their observing images (DensePoint::views).
inline constexpr int kMapBundleVersion = 2;

struct MapPoint {
  Eigen::Vector3f point_in_world = Eigen::Vector3f::Zero();
  Eigen::Matrix<uint8_t, 3, 1> color = Eigen::Matrix<uint8_t, 3, 1>::Zero();  // RGB
  float error = 0.f;      // mean reprojection error, pixels (0 for depth-lifted points)
  uint32_t track_length = 0;
};

struct MapImage {
  std::string name;       // image path as in the mapping kapture
  std::string camera_id;  // key into MapBundle::cameras
  Rigid3d cam_from_world;
  std::vector<cv::KeyPoint> keypoints;  // OpenCV pixel convention
  cv::Mat descriptors;                  // N x 128, CV_8U (RootSIFT scaled to 0..255)
  std::vector<int32_t> point_ids;       // per keypoint: index into points, -1 = none
};

struct DensePoint {
  Eigen::Vector3f point_in_world;
  Eigen::Vector3f normal;
  Eigen::Matrix<uint8_t, 3, 1> color;
  // Indices into MapBundle::images (ascending) of the images whose depth maps see
  // this point (FusedPoint::views), the dense counterpart of a sparse point's
  // keypoint observations: the depth prior's visibility tests need them to keep a
  // point observed from one side of a surface from showing through it on the
  // other. Empty when unknown (sensor depth fusion does not record them).
  std::vector<uint32_t> views;
};

struct MapBundle {
  std::map<std::string, Camera> cameras;
  std::vector<MapPoint> points;
  std::vector<MapImage> images;
  std::vector<DensePoint> dense;        // may be empty
  // The spatial index of `dense` (mapping/dense_blocks.h), which the depth prior
  // culls and subsamples by. BuildMap sorts `dense` into block order and sets it;
  // Load reads dense_blocks.bin, or builds one when the bundle has none (older
  // bundles; the points keep their stored order). Save writes it when `dense` is in
  // its block order. Null: none (a MapReprojector builds its own). Code that
  // changes `dense` must rebuild or reset it; an index of another point count is
  // ignored.
  std::shared_ptr<const DenseBlockIndex> dense_blocks;
  std::vector<uint8_t> retrieval_blob;  // serialized retrieval index (localize/), may be empty
  nlohmann::json info;                  // source, options, timings (goes into manifest)
  // The venue's floor and ceiling where the map shows them (mapping/floor_plane.h),
  // normals into the venue; the manifest's "floor_plane" and "ceiling_plane"
  // ([nx, ny, nz, d]), which Load reads (and checks) here and never into `info`.
  std::optional<Plane3d> floor_in_world, ceiling_in_world;
  // The recording's movers as the map build found them (transient test), per image
  // name: CV_16UC1 instances (0 = static, k = region k). Saved as
  // masks/<image name>.png in the bundle, the kapture mask layout, so that
  // ReadMaskIfPresent(bundle_dir, name) reads them; Load leaves this empty.
  std::vector<std::pair<std::string, cv::Mat>> mover_masks;

  // Writes atomically to `dir` (staging + rename).
  void Save(const fs::path& dir) const;
  // Throws InputError naming the file when the bundle is missing, damaged or of
  // another format version.
  static MapBundle Load(const fs::path& dir);
};

// The SIFT octave choice the bundle's database features were extracted with
// (FeatureOptions::first_octave and double_below_long_side), from
// info.options.features, for reports: queries need not share it (the localiser
// extracts them with LocalizerOptions::features whatever the map's). A bundle that
// records its feature options without first_octave was made before the option
// existed, when OpenCV's doubled first octave was the only one (-1);
// double_below_long_side, when not recorded, is 0. Returns false, leaving `features`
// as it is, when the bundle records no feature options (bundles assembled in code).
// Throws InputError for recorded values the extractor does not support.
bool RecordedOctaves(const MapBundle& map, FeatureOptions* features);

// The feature options a map records (info.options.features), as written by
// FeatureOptionsToJson: every field of FeatureOptions.
nlohmann::json FeatureOptionsToJson(const FeatureOptions& features);

// The detection settings a map's queries must share with its database images,
// read back from info.options.features: contrast_threshold, edge_threshold,
// octave_layers and the adaptive detection (target_features,
// min_contrast_threshold, full_contrast_spread and soft_target_features). The octave choice (first_octave, double_below_long_side)
// and max_features stay as `features` has them: queries pick their own octave (see
// RecordedOctaves). A bundle without target_features was built without adaptive
// detection, and its queries get none (target_features 0); one without
// full_contrast_spread was detected with absolute thresholds and without a soft target
// (both 0). Returns false, leaving
// `features` as it is, when the bundle records no feature options. Throws InputError
// naming manifest.json for a recorded value of the wrong type or out of range.
bool RecordedFeatureOptions(const MapBundle& map, FeatureOptions* features);

}  // namespace dnd
