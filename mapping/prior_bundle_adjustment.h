#pragma once
// Bundle adjustment of an SfM model (COLMAP `mapper` output, already brought into
// the metric frame by a similarity) with position priors on the camera centres:
// the known camera positions of the mapping run, as GNSS / total-station priors are
// used in SfM (e.g. COLMAP >= 3.10's pose priors). Used by `--poses unknown`, whose
// metric reference is exactly those positions (issue "Mapping"). The incremental
// mapper's model is locally right but, on a long loop of low-parallax frames, bent
// (chunks of the loop a few degrees apart); a similarity cannot undo a bend, a
// bundle adjustment that also sees the positions can. Orientations are not used there;
// AdjustWithPosePriors (below) also holds them, for --refine-known-poses.
//
// Residuals: the reprojection error of every observation (PINHOLE cameras with the
// known, fixed intrinsics; Cauchy loss) and, per camera with a known position,
// (centre - known) / position_sigma_m, 3-vector, squared (no robust loss). After
// each round, observations reprojecting worse than max_reprojection_error_px are
// removed and points left with fewer than 2 observations are deleted.
#include <cstdint>
#include <map>
#include <string>

#include <Eigen/Core>

#include "core/rigid3.h"
#include "datasets/colmap_model.h"

namespace dnd {

struct PriorBundleAdjustmentOptions {
  double position_sigma_m = 0.01;          // standard deviation of a known position
  // Of a known orientation (the rotation angle from it), where the caller gives them.
  double orientation_sigma_deg = 1.0;
  double loss_scale_px = 1.0;              // Cauchy scale of the reprojection residuals
  double max_reprojection_error_px = 4.0;  // observations above: removed after each round
  int rounds = 3;                          // solve + filter
  int max_iterations = 100;                // per round
  int threads = 1;
  bool Check(std::string* why) const;
};

struct PriorBundleAdjustmentResult {
  bool converged = false;          // the last round's solver reported convergence
  int rounds = 0;
  int iterations = 0;              // over all rounds
  int observations = 0;            // after filtering
  int observations_removed = 0;
  int points_removed = 0;
  double initial_rms_reprojection_px = 0.0;
  double final_rms_reprojection_px = 0.0;
  double initial_rms_prior_m = 0.0;  // centre vs known position, before and after
  double final_rms_prior_m = 0.0;
  std::string Summary() const;
};

// Adjusts the poses of model->images and model->points3D in place (point errors and
// tracks are updated). `known_centres` maps image ids to known camera centres in the
// model's (metric) frame; at least 3 non-collinear ones fix the gauge. Cameras must be
// PINHOLE (BuildMap gives COLMAP nothing else). Throws InputError on bad options or
// a non-pinhole camera.
PriorBundleAdjustmentResult AdjustWithPositionPriors(ColmapModel* model,
                                                     const std::map<uint32_t, Eigen::Vector3d>& known_centres,
                                                     const PriorBundleAdjustmentOptions& options = {});

// The same with orientation priors too (options.orientation_sigma_deg, on the rotation
// angle from the known cam_from_world rotation): for poses that are known but lag their
// images, where the priors on all cameras also hold the gauge, so no similarity
// is needed after it.
PriorBundleAdjustmentResult AdjustWithPosePriors(ColmapModel* model, const std::map<uint32_t, Rigid3d>& known_poses,
                                                 const PriorBundleAdjustmentOptions& options = {});

}  // namespace dnd
