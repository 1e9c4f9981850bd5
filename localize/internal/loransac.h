#pragma once
// LO-RANSAC over an estimator concept (STYLE.md §5). An Estimator provides
//   using Model = ...;
//   static constexpr int kMinSampleSize;
//   int NumData() const;
//   // Zero or more models from a minimal sample (indices into the data).
//   void EstimateMinimal(const int* sample, std::vector<Model>* models) const;
//   // Refines `model` on a (non-minimal) set of data; returns false on failure.
//   bool EstimateNonMinimal(const std::vector<int>& indices, Model* model) const;
//   // Squared residual of every datum under `model`.
//   void SquaredResiduals(const Model& model, std::vector<double>* squared) const;
//   // Whether two models are different hypotheses (only used for alternatives).
//   bool Distinct(const Model& a, const Model& b) const;
// Support is the MSAC cost (Torr & Zisserman 2000): sum of min(r^2, T^2), which
// ranks models better than an inlier count. Local optimisation (Lebeda et al. 2012,
// "LO+"): on a new best model, re-estimate from its inliers gathered at a looser
// threshold, tightening towards max_error, and keep the result when it scores
// better. Stopping is adaptive on the best inlier ratio.
//
// With options.max_alternatives > 0 the runner-up models are kept too: the
// cheapest models distinct from the best (and from each other), locally optimised
// at the end. Data that two models explain almost equally well (a small, far patch
// of points seen through a narrow field of view admits a second, flipped pose) then
// keeps both for a later, independent check; MSAC alone prefers whichever got the
// local optimisation first.
#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "localize/ransac.h"

namespace dnd::internal {

// Uniform sampling without replacement, seeded; deterministic across platforms
// (std::uniform_int_distribution is not, so the reduction is done by hand).
class RandomSampler {
 public:
  explicit RandomSampler(uint64_t seed) : rng_(seed) {}
  void Sample(int num_data, int sample_size, int* out) {
    for (int i = 0; i < sample_size; ++i) {
      while (true) {
        const int k = static_cast<int>(rng_() % static_cast<uint64_t>(num_data));
        bool dup = false;
        for (int j = 0; j < i; ++j) dup |= (out[j] == k);
        if (!dup) {
          out[i] = k;
          break;
        }
      }
    }
  }

 private:
  std::mt19937_64 rng_;
};

// Samples needed so that an all-inlier sample was drawn with `confidence`.
inline int RequiredIterations(double inlier_ratio, int sample_size, double confidence,
                              int max_iterations) {
  if (inlier_ratio <= 0) return max_iterations;
  if (inlier_ratio >= 1) return 1;
  const double all_inliers = std::pow(inlier_ratio, sample_size);
  if (all_inliers <= std::numeric_limits<double>::min()) return max_iterations;
  const double n = std::log(1.0 - confidence) / std::log1p(-all_inliers);
  if (!std::isfinite(n) || n > max_iterations) return max_iterations;
  return std::max(1, static_cast<int>(std::ceil(n)));
}

template <typename Estimator>
class LoRansac {
 public:
  using Model = typename Estimator::Model;

  LoRansac(const Estimator& estimator, const RansacOptions& options)
      : estimator_(estimator), options_(options) {}

  RansacReport<Model> Estimate() const {
    RansacReport<Model> report;
    const int n = estimator_.NumData();
    constexpr int kS = Estimator::kMinSampleSize;
    if (n < kS) return report;

    const double t2 = options_.max_error * options_.max_error;
    RandomSampler sampler(options_.seed);
    std::vector<Model> models;
    std::vector<double> squared;
    int sample[kS];

    double best_cost = std::numeric_limits<double>::infinity();
    Model best_model{};
    int best_inliers = 0;
    int needed = options_.max_iterations;
    // Runner-up models, cheapest first, each distinct from the best and the others.
    std::vector<std::pair<double, Model>> runners_up;
    const int keep = std::max(0, options_.max_alternatives);
    auto offer_runner_up = [&](double cost, const Model& model) {
      if (keep == 0 || !estimator_.Distinct(model, best_model)) return;
      for (auto& [c, m] : runners_up) {
        if (estimator_.Distinct(model, m)) continue;
        if (cost < c) {  // the same hypothesis, cheaper: replace it
          c = cost;
          m = model;
          std::sort(runners_up.begin(), runners_up.end(),
                    [](const auto& a, const auto& b) { return a.first < b.first; });
        }
        return;
      }
      if (static_cast<int>(runners_up.size()) == keep && cost >= runners_up.back().first) return;
      runners_up.emplace_back(cost, model);
      std::sort(runners_up.begin(), runners_up.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
      if (static_cast<int>(runners_up.size()) > keep) runners_up.pop_back();
    };

    int trial = 0;
    for (; trial < options_.max_iterations; ++trial) {
      if (trial >= options_.min_iterations && trial >= needed) break;
      sampler.Sample(n, kS, sample);
      models.clear();
      estimator_.EstimateMinimal(sample, &models);
      for (const Model& model : models) {
        int inliers = 0;
        const double cost = Score(model, t2, &squared, &inliers);
        if (cost >= best_cost) {
          offer_runner_up(cost, model);
          continue;
        }
        if (keep > 0 && best_inliers > 0) {
          // The old best becomes a runner-up unless it is the same hypothesis; runners-up
          // that are the new best's hypothesis go.
          const Model old_best = best_model;
          const double old_cost = best_cost;
          best_model = model;
          runners_up.erase(std::remove_if(runners_up.begin(), runners_up.end(),
                                          [&](const auto& r) { return !estimator_.Distinct(r.second, model); }),
                           runners_up.end());
          offer_runner_up(old_cost, old_best);
        }
        best_cost = cost;
        best_model = model;
        best_inliers = inliers;
        // Local optimisation of the new best model.
        Model lo_model = model;
        double lo_cost = cost;
        int lo_inliers = inliers;
        if (LocalOptimize(&lo_model, &lo_cost, &lo_inliers, &report.num_local_optimizations) &&
            lo_cost < best_cost) {
          best_cost = lo_cost;
          best_model = lo_model;
          best_inliers = lo_inliers;
          if (keep > 0) {
            runners_up.erase(std::remove_if(runners_up.begin(), runners_up.end(),
                                            [&](const auto& r) { return !estimator_.Distinct(r.second, lo_model); }),
                             runners_up.end());
          }
        }
        needed = RequiredIterations(static_cast<double>(best_inliers) / n, kS,
                                    options_.confidence, options_.max_iterations);
      }
    }
    report.num_trials = trial;
    if (best_inliers < kS) return report;

    report.success = true;
    report.model = best_model;
    report.score = best_cost;
    estimator_.SquaredResiduals(best_model, &squared);
    report.inlier_mask.assign(n, 0);
    report.num_inliers = 0;
    for (int i = 0; i < n; ++i) {
      if (squared[i] <= t2) {
        report.inlier_mask[i] = 1;
        ++report.num_inliers;
      }
    }
    for (auto& [cost, model] : runners_up) {
      double lo_cost = cost;
      int lo_inliers = 0;
      Score(model, t2, &squared, &lo_inliers);
      Model lo_model = model;
      if (LocalOptimize(&lo_model, &lo_cost, &lo_inliers, &report.num_local_optimizations) &&
          estimator_.Distinct(lo_model, best_model)) {
        model = lo_model;
      }
      report.alternatives.push_back(model);
    }
    return report;
  }

 private:
  double Score(const Model& model, double t2, std::vector<double>* squared, int* inliers) const {
    estimator_.SquaredResiduals(model, squared);
    double cost = 0.0;
    int count = 0;
    for (double r2 : *squared) {
      if (r2 <= t2) {
        cost += r2;
        ++count;
      } else {
        cost += t2;
      }
    }
    *inliers = count;
    return cost;
  }

  // Iteratively re-estimates on the inliers at a threshold shrinking from
  // factor*T to T (Lebeda et al.'s iterative LSq); keeps the best scoring model.
  bool LocalOptimize(Model* model, double* cost, int* inliers, int* counter) const {
    const int steps = options_.local_optimization_steps;
    if (steps <= 0) return false;
    const double t = options_.max_error;
    const double t2 = t * t;
    std::vector<double> squared;
    std::vector<int> indices;
    bool improved = false;
    Model current = *model;
    for (int step = 0; step < steps; ++step) {
      const double factor = options_.local_optimization_threshold_factor;
      const double scale = steps > 1 ? factor + (1.0 - factor) * step / (steps - 1) : 1.0;
      const double gather2 = (t * scale) * (t * scale);
      estimator_.SquaredResiduals(current, &squared);
      indices.clear();
      for (int i = 0; i < static_cast<int>(squared.size()); ++i) {
        if (squared[i] <= gather2) indices.push_back(i);
      }
      if (static_cast<int>(indices.size()) <= Estimator::kMinSampleSize) break;
      Model refined = current;
      if (!estimator_.EstimateNonMinimal(indices, &refined)) break;
      ++*counter;
      int refined_inliers = 0;
      const double refined_cost = Score(refined, t2, &squared, &refined_inliers);
      current = refined;
      if (refined_cost < *cost) {
        *cost = refined_cost;
        *model = refined;
        *inliers = refined_inliers;
        improved = true;
      }
    }
    return improved;
  }

  const Estimator& estimator_;
  RansacOptions options_;
};

}  // namespace dnd::internal
