#pragma once
// Fusion of posed depth maps into one point cloud (MVS output, RGB-D or LiDAR
// depth). A pixel becomes a point only when its 3D point is confirmed by at least
// `min_consistent_views` views (itself included): projected into another view, it
// must land on a depth within a relative tolerance (and, when normals are given,
// on a normal within an angle). The fused point is the mean of the agreeing
// measurements. This is the consistency test of COLMAP's StereoFusion
// (Schoenberger et al., "Pixelwise View Selection for Unstructured Multi-View
// Stereo", ECCV 2016), run per pixel in parallel, deterministic.
//
// Frames: depth maps are z-depth in metres in each view's camera (0 = invalid),
// normals (optional) are unit vectors in that camera's frame, pointing towards the
// camera. Output points and normals are in the world frame. Colours are RGB.
// Cameras may be any core/camera.h model; pixels are unprojected and projected
// through the model (distortion included).
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"

namespace dnd {

struct FusedPoint {
  Eigen::Vector3f point_in_world = Eigen::Vector3f::Zero();
  Eigen::Vector3f normal = Eigen::Vector3f::Zero();  // world frame, unit; zero = unknown
  Eigen::Matrix<uint8_t, 3, 1> color = Eigen::Matrix<uint8_t, 3, 1>::Zero();  // RGB
  float confidence = 0.f;  // mean confidence of the agreeing measurements, [0, 1]
  int num_views = 0;       // views that agree on this point (the source view included)
  // Indices of the views that see this point (fusion/observing_views.h); empty when
  // not computed. FuseDepthMaps and the filters leave it empty.
  std::vector<int> views;
};

struct FusionView {
  Camera camera;           // depth/normal/image are camera.width x camera.height
  Rigid3d cam_from_world;
  cv::Mat depth;           // CV_32FC1, z-depth metres, 0 = invalid. Required.
  cv::Mat normal;          // optional CV_32FC3, unit normal in camera frame
  cv::Mat confidence;      // optional CV_32FC1 in [0, 1]; empty = 1 everywhere
  cv::Mat image;           // optional CV_8UC3 BGR (or CV_8UC1) for point colours
  // Optional: the views this one is checked against (indices into the input).
  // Empty = chosen automatically by frustum overlap (see max_neighbors).
  std::vector<int> neighbors;
};

struct DepthFusionOptions {
  // k: a point is kept when at least this many views agree (the source view counts).
  // 1 keeps every valid pixel (single-view lifting).
  int min_consistent_views = 3;
  // Depth agreement: |d_proj - d_other| <= max_relative_depth_error * d_other.
  double max_relative_depth_error = 0.01;
  // Normal agreement, degrees; only used when both views carry normals.
  double max_normal_angle_deg = 20.0;
  // Pixels whose confidence is below this are ignored (as sources and as witnesses).
  double min_confidence = 0.0;
  // Depths outside [min_depth, max_depth] metres are ignored; max_depth 0 = no limit.
  double min_depth = 0.05;
  double max_depth = 0.0;
  // Use every pixel_step-th pixel of each source view (1 = all). Witness lookups
  // always use the full maps.
  int pixel_step = 1;
  // Automatic neighbour choice (when FusionView::neighbors is empty): the views
  // into which the largest fraction of this view's points project, at most this many,
  // and only those with at least min_overlap of the sampled points inside.
  int max_neighbors = 8;
  double min_overlap = 0.05;
  // Duplicate suppression: a pixel of view i whose witness in a view j < i is
  // itself a consistent source pixel of j is left to j (which emits the same
  // surface point), so each surface point is emitted about once. Costs a second
  // pass; deterministic (no shared mutable state across threads).
  bool deduplicate = true;

  bool Check(std::string* why) const;
};

struct DepthFusionResult {
  std::vector<FusedPoint> points;
  int64_t candidate_pixels = 0;   // valid source pixels considered
  int64_t inconsistent_pixels = 0;  // rejected: fewer than k agreeing views
  int64_t duplicate_pixels = 0;   // left to an earlier view (deduplicate)
  std::vector<std::vector<int>> neighbors;  // per view, the neighbours actually used
  double seconds = 0.0;
  std::string Summary() const;  // one line
};

// Fuses the views (runs on the TBB pool; same input -> same output, bitwise).
// Throws InputError when a view's maps do not match its camera size or type, or a
// neighbour index is out of range. Fewer than k views gives an empty cloud, not an
// error.
DepthFusionResult FuseDepthMaps(const std::vector<FusionView>& views,
                                const DepthFusionOptions& options);

}  // namespace dnd
