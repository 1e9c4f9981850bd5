#pragma once
// Depth evaluation (DESIGN.md §5 and §7): Eigen et al. (NIPS 2014) metrics between
// ground-truth depth and predicted depth, pixel-pooled over all frames.
//   valid pixel = GT finite and in [min_depth, max_depth] (GT > 0)
//   evaluated   = valid pixel whose prediction is finite and > 0
//   F+B         = every evaluated pixel; F = evaluated pixels inside the person
//                 masks (query_gt/masks/<image>.png, value > 0); F has pixels 0 when
//                 no mask exists.
//   coverage    = evaluated pixels / valid GT pixels (a dense method reaches 1.0;
//                 a frame without any prediction adds its valid pixels to the
//                 denominator only).
// The metrics are sums over all evaluated pixels of all frames divided by their
// count (each pixel weighs the same, whatever frame it is in), not a mean of
// per-frame means; per-frame rows are kept for the CSV.
// Metric, no scaling, unless `median_scale` (Monodepth-style, per frame: the
// prediction is multiplied by median(GT)/median(pred) over evaluated pixels), which
// exists for scale-free baselines and is reported in the JSON.
#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/fs.h"

namespace dnd {

struct DepthEvalOptions {
  double min_depth = 0.1;    // metres; GT below is ignored
  double max_depth = 10.0;   // metres; GT above is ignored (indoor default)
  bool median_scale = false;  // per-frame median scaling (scale-free baselines only)
  bool Check(std::string* why) const;
};

// Eigen metrics over a set of pixels. With pixels == 0 the error metrics are 0
// and ToJson() writes them as null.
struct DepthMetrics {
  double abs_rel = 0, sq_rel = 0, rmse = 0, rmse_log = 0;  // metres where applicable
  double d1 = 0, d2 = 0, d3 = 0;  // fraction with max(gt/pred, pred/gt) < 1.25^i
  // Fraction more than 25 % nearer than GT (pred < 0.75 gt): on the background (B)
  // of a sparse prior this is the ghost rate, map points of things no longer there.
  double near_25 = 0;
  int64_t pixels = 0;             // evaluated pixels
  int64_t valid_gt_pixels = 0;    // denominator of coverage
  double coverage = 0;            // pixels / valid_gt_pixels (0 when no valid GT)
  // {"abs_rel","sq_rel","rmse","rmse_log","d1","d2","d3","near_25","pixels","coverage"}
  nlohmann::json ToJson() const;
};

// Running sums for pixel-pooled metrics; Add() per pixel, Metrics() at the end.
class DepthMetricsAccumulator {
 public:
  void AddValidGt(int64_t n = 1) { valid_gt_ += n; }
  void Add(double gt, double pred);  // one evaluated pixel (both > 0, finite)
  void Merge(const DepthMetricsAccumulator& other);
  DepthMetrics Metrics() const;

 private:
  double sum_abs_rel_ = 0, sum_sq_rel_ = 0, sum_sq_ = 0, sum_sq_log_ = 0;
  int64_t n_ = 0, n_d1_ = 0, n_d2_ = 0, n_d3_ = 0, n_near_ = 0, valid_gt_ = 0;
};

struct DepthFrameRow {
  std::string image;          // image path (kapture record path) of the GT frame
  bool has_prediction = false;
  bool has_mask = false;
  double scale = 1.0;         // applied median scale (1 without --median-scale)
  DepthMetrics fb, f;
};

struct DepthEvalResult {
  DepthEvalOptions options;
  int frames = 0;              // GT frames evaluated (with or without a prediction)
  int frames_missing = 0;      // GT frames for which no prediction was found
  DepthMetrics fb, f;          // pooled over all frames
  DepthMetrics b;              // pooled, outside the person masks (the static background)
  std::vector<DepthFrameRow> rows;

  // {"frames": N, "F+B": {...}, "F": {...}, "B": {...}, "frames_missing": n,
  //  "median_scale": bool, "min_depth": m, "max_depth": m}
  nlohmann::json ToJson() const;
  std::string ToMarkdown() const;  // table for stdout / reports
  std::string ToCsv() const;       // one row per frame
};

// Evaluates one frame in memory and adds it to `result` (rows and pooled metrics).
// `gt` and `pred` are CV_32FC1 metres of the same size (a prediction of another
// size is an InputError naming `image`); `pred` may be empty (missing prediction);
// `mask` may be empty (no person mask) or CV_16U/CV_8U (value > 0 = person).
class DepthEvaluator {
 public:
  explicit DepthEvaluator(const DepthEvalOptions& options);
  void AddFrame(const std::string& image, const cv::Mat& gt, const cv::Mat& pred,
                const cv::Mat& mask);
  DepthEvalResult Result() const;

 private:
  DepthEvalOptions options_;
  DepthMetricsAccumulator fb_, f_, b_;  // b_: outside the person masks
  std::vector<DepthFrameRow> rows_;
  int missing_ = 0;
};

// Evaluates a prediction folder against query_gt. `gt_root` is a kapture with
// records_depth (and optionally masks/); `pred_root` is a kapture folder whose
// records_depth.txt lists the predicted .depth files. Predictions are matched to GT
// frames by image path (the GT depth's camera record path, or the depth path with
// its extension replaced), else by file stem, so any order works. The size of a
// predicted map comes from pred's sensors.txt when it has the depth sensor, else
// from GT. Throws InputError for missing folders, malformed files or .depth files
// of the wrong size.
DepthEvalResult EvaluateDepth(const fs::path& gt_root, const fs::path& pred_root,
                              const DepthEvalOptions& options);

}  // namespace dnd
