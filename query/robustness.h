#pragma once
// The paper's robustness studies (Jung, Choi et al., ICCV 2021, Table 3 and Fig. 6a):
//   orientation noise: each GT pose's rotation is perturbed by alpha degrees about a
//     random axis (through the camera centre, so the position stays), then the map is
//     projected, completed and evaluated; one entry per level, 0 degrees included;
//   point budget: the prior at the GT pose is uniformly subsampled to N map points.
// Randomness: the axis and the subset of each frame come from (seed, frame index), so
// a level's numbers do not depend on which other levels run, and the same seed gives
// the same numbers.
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "core/rigid3.h"
#include "query/eval_depth.h"
#include "query/query_pipeline.h"

namespace dnd {

struct RobustnessOptions {
  std::vector<double> noise_deg = {2, 5, 10};  // degrees; 0 is always evaluated first
  std::vector<int> points;                     // point budgets (empty: no budget study)
  uint64_t seed = 0;
  DepthEvalOptions eval;                       // depth range of the evaluation
  bool use_gt_masks = true;  // feed query_gt/masks to the occluder filter, as the paper fed
                             // its Mask R-CNN masks (no effect without masks)
  bool Check(std::string* why) const;
};

struct RobustnessEntry {
  double noise_deg = 0;      // rotation noise of this entry
  int points = 0;            // point budget (0 = all points)
  double mean_prior_points = 0;  // map points in the prior, mean over frames
  DepthEvalResult eval;
};

struct RobustnessResult {
  std::string method;
  uint64_t seed = 0;
  int frames = 0;          // query frames evaluated
  int frames_skipped = 0;  // query frames without GT pose or GT depth
  std::vector<RobustnessEntry> noise;   // 0 first, then the levels in the given order
  std::vector<RobustnessEntry> budget;  // one per point budget
  // {"method", "seed", "frames", "frames_skipped", "noise": [{"noise_deg", "mean_prior_points", "eval": {eval depth}}],
  //  "points": [{"points", "mean_prior_points", "eval": {...}}]}
  nlohmann::json ToJson() const;
  // The paper's Table 3 layout: one row per level, each cell "F+B / F".
  std::string ToMarkdown() const;
};

// cam_from_world rotated by `angle_deg` about `axis_in_cam` (unit, camera frame)
// through the camera centre: the centre stays, the orientation changes by exactly
// the angle.
Rigid3d RotateAboutCenter(const Rigid3d& cam_from_world, const Eigen::Vector3d& axis_in_cam,
                          double angle_deg);
// A uniformly distributed unit axis drawn from `rng`.
Eigen::Vector3d RandomAxis(std::mt19937_64& rng);

// Runs both studies on the query frames of `query_root` (images) with GT from
// `gt_root` (poses, depth, optional masks). Frames without a GT pose or GT depth are
// skipped with a count in the result's eval. Throws InputError for missing folders.
RobustnessResult RunRobustness(const QueryPipeline& pipeline, const fs::path& query_root,
                               const fs::path& gt_root, const RobustnessOptions& options);

}  // namespace dnd
