#pragma once
// Map points from a depth sensor (`dnd map --source depth`): each database image's
// keypoints are lifted to 3D with the registered sensor depth and the known pose,
// then merged across views into tracks, so the map has the same keypoint -> point
// structure as an SfM map. Merging uses guided matching: a lifted keypoint of view
// A is projected into a neighbour view B and matched to B's keypoints within a
// pixel radius whose descriptors are close AND whose lifted 3D points agree; mutual
// best matches are joined into tracks, best first, as long as the two tracks share
// no view and their mean points agree. A track's point is the mean of its lifted
// observations.
//
// Frames and units: depth is z-depth in metres registered pixel-for-pixel to the
// (possibly distorted) colour image; it may have another resolution, in which case
// pixels are scaled. Keypoints use the OpenCV pixel convention and are unprojected
// through the camera model (distortion included).
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct DepthLiftingOptions {
  double min_depth_m = 0.1;   // sensor readings outside [min, max] are ignored
  double max_depth_m = 10.0;
  // Depth edges: every reading in the (2r+1)^2 window around the keypoint must be
  // valid and within max_edge_jump (relative to the centre reading), else the
  // keypoint is skipped (it may sit on a silhouette where depth mixes surfaces).
  int edge_window_radius = 2;       // pixels of the depth map
  double max_edge_jump = 0.04;      // relative
  // Guided matching between neighbour views.
  double match_radius_px = 8.0;     // around the projected keypoint
  double max_descriptor_distance = 0.7;  // L2 between unit RootSIFT descriptors
  double max_point_distance_rel = 0.03;  // 3D agreement: |P_a - P_b| <= rel * depth + abs
  double max_point_distance_abs_m = 0.01;
  // Points seen by fewer views are dropped (1 keeps single-view lifted points: they
  // are metric already, and the localiser and the sparse prior can use them).
  int min_track_length = 1;
  bool Check(std::string* why) const;
};

struct LiftedKeypoints {
  // Per keypoint; `valid[i] == 0` means no 3D point (no depth, edge, out of range).
  std::vector<Eigen::Vector3d> points_in_world;
  std::vector<float> depths;  // z-depth in the view's camera, metres
  std::vector<Eigen::Matrix<uint8_t, 3, 1>> colors;  // RGB at the keypoint
  std::vector<char> valid;
  int num_no_depth = 0;  // no reading or out of range
  int num_on_edge = 0;
};

// Lifts one view's keypoints. `image` (BGR, for colours) may be empty (black).
// Throws InputError when `depth` is empty or not CV_32FC1.
LiftedKeypoints LiftKeypoints(const std::vector<cv::KeyPoint>& keypoints, const cv::Mat& image,
                              const cv::Mat& depth, const Camera& camera, const Rigid3d& cam_from_world,
                              const DepthLiftingOptions& options);

struct DepthTrackView {
  const Camera* camera = nullptr;
  Rigid3d cam_from_world;
  const std::vector<cv::KeyPoint>* keypoints = nullptr;
  const cv::Mat* descriptors = nullptr;  // N x 128 CV_8U RootSIFT
  const LiftedKeypoints* lifted = nullptr;
};

struct DepthTracksResult {
  std::vector<MapPoint> points;
  std::vector<std::vector<int32_t>> point_ids;  // per view, per keypoint (-1 = none)
  int64_t lifted_keypoints = 0;
  int64_t matches = 0;          // mutual guided matches joined
  int64_t split_observations = 0;  // matches not joined: their tracks disagreed or shared a view
  int64_t dropped_short_tracks = 0;
};

// Merges the lifted keypoints of all views over the given view pairs (indices into
// `views`) into tracks. Runs the pairs on the TBB pool; deterministic.
DepthTracksResult MergeDepthTracks(const std::vector<DepthTrackView>& views,
                                   const std::vector<std::pair<int, int>>& pairs,
                                   const DepthLiftingOptions& options);

}  // namespace dnd
