#pragma once
// Dense multi-view stereo on the CPU (COLMAP's patch_match_stereo needs CUDA).
// PatchMatch stereo in the style of Galliani et al. ("Massively Parallel Multiview
// Stereopsis by Surface Normal Diffusion", ICCV 2015) and Schoenberger et al.
// ("Pixelwise View Selection for Unstructured Multi-View Stereo", ECCV 2016):
// per pixel a plane hypothesis (depth, normal); random initialisation inside the
// view's depth range; red-black (checkerboard) propagation so that half the pixels
// update in parallel from the other half; random refinement with shrinking
// perturbations; cost = 1 - bilateral-weighted NCC over a sparse window, warped
// into 3-8 neighbour views by the plane-induced homography, averaged over the best
// views per pixel. Then a geometric-consistency check between the views' depth
// maps (forward-backward reprojection) gives the confidence, and fusion/ turns the
// maps into one cloud (points consistent in >= k views), filtered with PCL.
//
// Cameras: any core/camera.h model. Images are undistorted (and downscaled to
// max_image_size) into a PINHOLE working camera per view; output maps live in that
// camera (MvsViewResult::camera). Poses are cam_from_world, metres.
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "fusion/depth_fusion.h"
#include "fusion/point_cloud_filter.h"

namespace dnd {

struct MvsView {
  std::string name;        // for messages
  cv::Mat image;           // CV_8UC3 BGR or CV_8UC1, camera.width x camera.height
  Camera camera;
  Rigid3d cam_from_world;
  // Optional sparse evidence (e.g. SfM points seen in this view): same length,
  // point_ids identify the same 3D point across views (any non-negative id).
  // Used for the depth range and for choosing neighbour views by shared points.
  std::vector<Eigen::Vector3d> points_in_world;
  std::vector<int64_t> point_ids;
  // Optional depth range, metres; 0 = derive from points, else MvsOptions.
  double min_depth = 0.0;
  double max_depth = 0.0;
};

struct MvsOptions {
  // Working resolution: images are downscaled so that the longer side is at most
  // this many pixels (0 = keep).
  int max_image_size = 320;
  // Neighbour views per reference view (3-8 is sensible). Chosen greedily so that
  // each of the reference's sparse points (or, without points, frustum samples) is
  // seen by num_best_views of them at a useful triangulation angle.
  int num_neighbors = 5;
  double min_triangulation_angle_deg = 2.0;  // pairs with less are poor neighbours
  // A candidate neighbour counts less at a point that a chosen one sees from within
  // this angle (the product of angle / this over the chosen ones, capped at 1), so
  // that the neighbours do not all lie along one baseline (0 = off).
  double neighbor_diversity_deg = 2.0;
  // Fallback depth range when a view has neither a range nor sparse points, metres.
  double min_depth = 0.2;
  double max_depth = 20.0;
  // Matching window: (2 * window_radius / window_step + 1)^2 samples.
  int window_radius = 4;   // pixels
  int window_step = 2;     // pixels between samples
  double sigma_color = 0.2;     // bilateral weight, intensity in [0, 1]
  double sigma_spatial = 4.0;   // bilateral weight, pixels
  // Texture gate: a pixel gets no depth when its window's intensity, after its
  // best affine fit (a shading ramp, which NCC cannot localise) is removed, varies
  // by less than this standard deviation (intensity in [0, 1]; 0.004 is about one
  // grey level). Plain walls then stay empty instead of taking random planes.
  double min_texture_std = 0.004;
  // The same test on the pixel's own 3 x 3 neighbourhood (0 = off): a window that
  // takes all its texture from another surface (the rim of a plain pillar in front
  // of a textured wall) would otherwise match that surface and claim its depth
  // through the pillar. Off by default: the synthetic venue's textures are smooth at
  // 3 x 3 pixels, and 0.004 cost its prior a third of its coverage on seed 7
  // (docs/mapping.md, "MVS accuracy and completeness").
  double min_center_texture_std = 0.0;
  int num_iterations = 3;       // red + black half-sweeps per iteration
  // Cost per pixel = mean over the best `num_best_views` neighbour costs.
  int num_best_views = 3;
  double max_cost = 0.6;        // hypotheses costing more are invalid (1 - NCC)
  // Geometric consistency: a depth is kept when it agrees (forward-backward
  // reprojection within geom_max_reproj_px and relative depth within
  // geom_max_rel_depth) with at least geom_min_views neighbour depth maps.
  // 3 px and 4 %, not 1.5 px and 2 %: a real recording's poses are a little off
  // (TUM fr1's motion capture on a camera turning at 60 deg/s), and at the tighter
  // bounds whole views whose photometric depth was good lost every pixel; fusion
  // still asks 3 views to agree within 1 %. TUM fr1 dev image-only `dnd query`
  // 0.213 -> 0.197, the Bonn crowd 0.291 -> 0.289, tiny unchanged (docs/mapping.md,
  // "Consistency bounds for real poses"). The post-geometric cost bound follows
  // geom_max_reproj_px (ComputeMvs).
  bool geometric_consistency = true;
  double geom_max_reproj_px = 3.0;
  double geom_max_rel_depth = 0.04;
  int geom_min_views = 1;
  // Geometric PatchMatch pass (Schoenberger et al. 2016): further iterations that
  // add geom_weight * min(forward-backward reprojection error, geom_max_error_px)
  // through the neighbours' photometric maps to each view's cost. 0 = off.
  int geom_iterations = 1;
  double geom_weight = 0.2;
  double geom_max_error_px = 3.0;
  // Window step of the geometric pass (0 = window_step): 1 samples the window
  // densely where the maps are polished (more precise depth and normals).
  int geom_window_step = 0;
  // Seed for the random initialisation and refinement; same seed -> same maps.
  uint64_t seed = 7;
  // Fusion into a cloud; skipped when fuse is false.
  bool fuse = true;
  // Its min_consistent_views is the k of the cloud (3; 2 helped the prior of tiny
  // seeds 1 and 7 but not held-out seed 11: docs/mapping.md, "MVS accuracy and
  // completeness"). PatchMatch normals are too noisy for a normal test (on the
  // synthetic venue a 20 degree test rejected 95 % of depth-consistent pixels), so
  // the MVS default checks depth only.
  DepthFusionOptions fusion = [] {
    DepthFusionOptions f;
    f.max_normal_angle_deg = 180.0;
    return f;
  }();
  PointCloudFilterOptions filter;
  // Free-space test on the fused cloud (fusion/observing_views.h): a point that
  // more than max_seen_through views looked through (their depth there farther by
  // seen_through_margin, relative) floats in front of a surface and is dropped:
  // mostly background pixels that took a foreground plane beside its edge. On the
  // synthetic venue (seeds 1 / 7) it drops 8 % of the points and lowers the prior's
  // AbsRel from 0.029 to 0.024 and 0.030 to 0.029 at 0-2 % less coverage. -1 = off.
  // The margin is 15 %, not 3 %: a real recording's poses put each view's depth a few
  // per cent off (TUM fr1: per-view medians 0.88-1.05 of the sensor's), and at 3 % the
  // test dropped the points that views nearer in that spread looked through, 70 % of
  // TUM's cloud, leaving it 6 % too far (docs/mapping.md, "The free-space margin").
  int max_seen_through = 0;
  double seen_through_margin = 0.15;

  bool Check(std::string* why) const;
};

struct MvsViewResult {
  Camera camera;           // PINHOLE working camera of the maps below
  Rigid3d cam_from_world;
  cv::Mat depth;           // CV_32FC1 z-depth metres, 0 = invalid
  cv::Mat normal;          // CV_32FC3 unit normal in camera frame (towards camera)
  cv::Mat confidence;      // CV_32FC1 in [0, 1]; 0 where depth is 0
  std::vector<int> neighbors;  // indices into the input views
  double valid_fraction = 0.0;  // share of pixels with depth
  double seconds = 0.0;
};

struct MvsResult {
  std::vector<MvsViewResult> views;  // one per input view, same order
  // Fused + filtered cloud (world frame); FusedPoint::views lists the input views
  // (indices) whose depth map sees each point.
  std::vector<FusedPoint> points;
  DepthFusionResult fusion;          // fusion statistics and the unfiltered fused points
  PointCloudFilterReport filter;
  size_t seen_through_removed = 0;   // points dropped by the free-space test
  double seconds_stereo = 0.0;
  double seconds_fusion = 0.0;
  std::string Summary() const;  // one line
};

// Runs stereo for every view (TBB; the pool size is the caller's, e.g. ApplyThreads)
// and, when options.fuse, the fusion. Fewer than 2 views, or a view without any
// neighbour, gives empty maps for that view, not an error. Throws InputError when
// a view's image is empty or does not match its camera, or options fail Check().
MvsResult ComputeMvs(const std::vector<MvsView>& views, const MvsOptions& options);

// cv::remap's maps that resample what camera `from` saw into camera `to` (same centre
// and axes, e.g. an undistorted working camera and the recording's own): for every
// pixel of `to`, where its ray falls in `from`'s image.
std::pair<cv::Mat, cv::Mat> RemapBetweenCameras(const Camera& to, const Camera& from);

}  // namespace dnd
