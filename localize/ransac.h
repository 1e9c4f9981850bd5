#pragma once
// Options and report of LO-RANSAC (Chum, Matas, Kittler, "Locally Optimized
// RANSAC", DAGM 2003; Lebeda, Matas, Chum, "Fixing the Locally Optimized RANSAC",
// BMVC 2012), shared by every robust estimator in localize/. The template itself
// lives in localize/internal/loransac.h and is instantiated in the estimators'
// .cc files.
#include <cstdint>
#include <string>
#include <vector>

namespace dnd {

struct RansacOptions {
  double max_error = 6.0;        // inlier threshold on the residual (pixels for PnP)
  double confidence = 0.9999;    // adaptive stopping: P(an all-inlier sample was drawn)
  int min_iterations = 20;       // samples drawn at least
  int max_iterations = 10000;    // samples drawn at most
  int local_optimization_steps = 5;   // inner LO iterations when a best model is found
  double local_optimization_threshold_factor = 2.0;  // LO gathers inliers at factor*max_error, then tightens
  int max_alternatives = 0;      // runner-up models (distinct hypotheses) reported besides the best
  uint64_t seed = 0;             // sampler seed (same seed -> same result)
  bool Check(std::string* why) const;
};

// What the estimator returns: the model plus the inlier set that defines it.
template <typename Model>
struct RansacReport {
  bool success = false;
  Model model{};
  std::vector<char> inlier_mask;  // per datum, 1 = inlier (residual <= max_error)
  int num_inliers = 0;
  int num_trials = 0;             // samples drawn
  int num_local_optimizations = 0;
  double score = 0.0;             // MSAC cost of the model (lower is better)
  std::vector<Model> alternatives;  // runner-up hypotheses, cheapest first (max_alternatives)
};

}  // namespace dnd
