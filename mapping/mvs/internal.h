#pragma once
// Internals of mapping/mvs.h: the working views (undistorted, downscaled,
// grey-level), neighbour selection, the PatchMatch sweep and the geometric
// consistency filter. Not part of the public interface.
#include <cstdint>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "mapping/mvs.h"

namespace dnd::mvs_internal {

struct WorkingView {
  Camera camera;            // PINHOLE, working resolution
  Eigen::Matrix3d K, K_inv;
  Rigid3d cam_from_world;
  Eigen::Vector3d center_in_world;
  cv::Mat gray;             // CV_32FC1 in [0, 1]
  cv::Mat bgr;              // CV_8UC3 (colours of the fused points)
  double min_depth = 0, max_depth = 0;  // metres
};

// Undistorts into a PINHOLE camera with the same focal lengths and principal point,
// then downscales so that the longer side is <= max_image_size. Depth range from
// the view's own range, else its sparse points (2nd..98th percentile, widened),
// else the options' fallback.
WorkingView PrepareWorkingView(const MvsView& view, const MvsOptions& options);

// Per view, up to options.num_neighbors neighbour indices, best first: a greedy
// cover of the reference's sparse points (seen by a view when it shares the point's
// id or has a point of its own close by), each wanted in num_best_views neighbours,
// weighted by triangulation angle and by the angle to the neighbours already chosen
// (options.neighbor_diversity_deg). Without points: the same over frustum samples.
std::vector<std::vector<int>> SelectNeighbors(const std::vector<MvsView>& views,
                                              const std::vector<WorkingView>& working,
                                              const MvsOptions& options);

// Per-view maps produced by the sweep.
struct DepthNormalMap {
  cv::Mat depth;   // CV_32FC1
  cv::Mat normal;  // CV_32FC3, camera frame
  cv::Mat cost;    // CV_32FC1, aggregated 1 - NCC (+ geometric term), 2 = invalid
};

// Previous maps of the neighbours, for the geometric term; entries may be null.
struct GeometricPrior {
  std::vector<const DepthNormalMap*> neighbor_maps;  // same order as neighbours
  double weight = 0.0;
  double max_error_px = 3.0;
};

// PatchMatch on reference view `ref` against `neighbors`. When `init` is given the
// sweep starts from it (geometric pass), else from random hypotheses.
DepthNormalMap RunPatchMatch(const WorkingView& ref, const std::vector<const WorkingView*>& neighbors,
                             const MvsOptions& options, uint64_t seed, int num_iterations,
                             const DepthNormalMap* init, const GeometricPrior* geometric);

// Forward-backward check of `ref`'s depths against each neighbour's map; returns
// per pixel the number of consistent neighbours (CV_8UC1).
cv::Mat CountConsistentViews(const WorkingView& ref, const DepthNormalMap& ref_map,
                             const std::vector<const WorkingView*>& neighbors,
                             const std::vector<const DepthNormalMap*>& neighbor_maps,
                             double max_reproj_px, double max_rel_depth);

}  // namespace dnd::mvs_internal
