#pragma once
// RANSAC (Fischler & Bolles 1981) and LO-RANSAC (Chum, Matas, Kittler, "Locally
// Optimized RANSAC", DAGM 2003; Lebeda, Matas, Chum, "Fixing the Locally Optimized
// RANSAC", BMVC 2012) over an estimator concept (STYLE.md §5), shared by every
// robust estimator: PnP (localize/absolute_pose.cc), the similarity to a metric
// frame (mapping/metric_alignment.cc), the floor (mapping/floor_plane.cc).
// An Estimator provides
//   using Model = ...;
//   static constexpr int kMinSampleSize;
//   int NumData() const;
//   // Zero or more models from a minimal sample (indices into the data); a sample
//   // whose model breaks a constraint of the estimator gives none.
//   void EstimateMinimal(const int* sample, std::vector<Model>* models) const;
//   // Refines `model` (in: the current one) on a non-minimal set of data; false on failure.
//   bool EstimateNonMinimal(const std::vector<int>& indices, Model* model) const;
//   // Squared residual of every datum under `model`.
//   void SquaredResiduals(const Model& model, std::vector<double>* squared) const;
//   // Whether two models are different hypotheses (only used for alternatives).
//   bool Distinct(const Model& a, const Model& b) const;
// The support measure ranks models by a cost summed over the data, lower is better:
// MsacSupport (Torr & Zisserman 2000: sum of min(r^2, T^2), which ranks models
// better than an inlier count) or InlierCountSupport (the outliers, plain RANSAC).
// Local optimisation (Lebeda et al.'s "LO+"): on a new best model, re-estimate from
// its inliers gathered at a looser threshold, tightening towards max_error, and keep
// the result when it scores better; local_optimization_steps = 0 is plain RANSAC.
// Stopping is adaptive on the best inlier ratio, after at least min_iterations.
//
// With options.max_alternatives > 0 the runner-up models are kept too: the
// cheapest models distinct from the best (and from each other), locally optimised
// at the end. Data that two models explain almost equally well (a small, far patch
// of points seen through a narrow field of view admits a second, flipped pose) then
// keeps both for a later, independent check; MSAC alone prefers whichever got the
// local optimisation first.
//
// Samples come from RansacSampler: a seeded std::mt19937_64 (whose output the C++
// standard fixes) reduced by our own arithmetic, never std::uniform_int_distribution
// or std::shuffle, whose draws differ between standard libraries: the same seed
// gives the same samples, hence the same bytes, with any of them.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <utility>
#include <vector>

namespace dnd {

struct RansacOptions {
  double max_error = 6.0;            // inlier threshold on the residual (pixels for PnP, metres for 3-D fits)
  double confidence = 0.9999;        // adaptive stopping: P(an all-inlier sample was drawn)
  int min_iterations = 20;           // samples drawn at least
  int max_iterations = 10000;        // samples drawn at most
  int local_optimization_steps = 5;  // inner LO iterations when a best model is found (0 = plain RANSAC)
  double local_optimization_threshold_factor = 2.0;  // LO gathers inliers at factor*max_error, then tightens
  int max_alternatives = 0;                          // runner-up models (distinct hypotheses) reported besides the best
  uint64_t seed = 0;                                 // sampler seed (same seed -> same result)
  bool Check(std::string* why) const;
};

// What the estimator returns: the model plus the inlier set that defines it.
template <typename Model>
struct RansacReport {
  bool success = false;  // a model explained at least a minimal sample
  Model model{};
  std::vector<char> inlier_mask;  // per datum, 1 = inlier (residual <= max_error)
  int num_inliers = 0;
  int num_trials = 0;  // samples drawn
  int num_local_optimizations = 0;
  double score = 0.0;               // the support measure's cost of the model (lower is better)
  std::vector<Model> alternatives;  // runner-up hypotheses, cheapest first (max_alternatives)
};

// Uniform sampling without replacement, seeded; the same draws on every platform.
class RansacSampler {
 public:
  explicit RansacSampler(uint64_t seed) : rng_(seed) {}
  // One of [0, num_data), num_data > 0. The modulo's bias is below num_data / 2^64.
  int Draw(int num_data) { return static_cast<int>(rng_() % static_cast<uint64_t>(num_data)); }
  // `sample_size` distinct indices of [0, num_data) into `out` (sample_size <= num_data).
  void Sample(int num_data, int sample_size, int* out) {
    for (int i = 0; i < sample_size; ++i) {
      while (true) {
        const int k = Draw(num_data);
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
inline int RequiredIterations(double inlier_ratio, int sample_size, double confidence, int max_iterations) {
  if (inlier_ratio <= 0) return max_iterations;
  if (inlier_ratio >= 1) return 1;
  const double all_inliers = std::pow(inlier_ratio, sample_size);
  if (all_inliers <= std::numeric_limits<double>::min()) return max_iterations;
  const double n = std::log(1.0 - confidence) / std::log1p(-all_inliers);
  if (!std::isfinite(n) || n > max_iterations) return max_iterations;
  return std::max(1, static_cast<int>(std::ceil(n)));
}

// MSAC: an inlier costs its squared residual, an outlier the squared threshold.
struct MsacSupport {
  static double Cost(double squared, double squared_threshold) {
    return squared <= squared_threshold ? squared : squared_threshold;
  }
};

// Plain RANSAC: the number of outliers, so that the most inliers win (ties: the first).
struct InlierCountSupport {
  static double Cost(double squared, double squared_threshold) { return squared <= squared_threshold ? 0.0 : 1.0; }
};

template <typename Estimator, typename Support = MsacSupport>
class LoRansac {
 public:
  using Model = typename Estimator::Model;

  LoRansac(const Estimator& estimator, const RansacOptions& options) : estimator_(estimator), options_(options) {}

  RansacReport<Model> Estimate() const {
    RansacReport<Model> report;
    const int n = estimator_.NumData();
    constexpr int kS = Estimator::kMinSampleSize;
    if (n < kS) return report;

    const double t2 = options_.max_error * options_.max_error;
    RansacSampler sampler(options_.seed);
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
        if (LocalOptimize(&lo_model, &lo_cost, &lo_inliers, &report.num_local_optimizations) && lo_cost < best_cost) {
          best_cost = lo_cost;
          best_model = lo_model;
          best_inliers = lo_inliers;
          if (keep > 0) {
            runners_up.erase(std::remove_if(runners_up.begin(), runners_up.end(),
                                            [&](const auto& r) { return !estimator_.Distinct(r.second, lo_model); }),
                             runners_up.end());
          }
        }
        needed =
            RequiredIterations(static_cast<double>(best_inliers) / n, kS, options_.confidence, options_.max_iterations);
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
      cost += Support::Cost(r2, t2);
      if (r2 <= t2) ++count;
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

}  // namespace dnd
