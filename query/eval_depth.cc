#include "query/eval_depth.h"

#include <algorithm>
#include <cmath>
#include <map>

#include <fmt/format.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "datasets/internal/text_parse.h"
#include "datasets/kapture.h"

namespace dnd {
namespace {

constexpr double kLog125 = 0.22314355131420976;  // ln 1.25

double MedianOf(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + mid));
  return m;
}

nlohmann::json OrNull(double value, bool present) { return present ? nlohmann::json(value) : nlohmann::json(); }

std::string Cell(double value, bool present, const char* format = "{:.4f}") {
  return present ? fmt::format(fmt::runtime(format), value) : std::string("-");
}

std::string StripExtension(const std::string& path) {
  return fs::path(path).replace_extension().generic_string();
}

std::string Stem(const std::string& path) { return fs::path(path).stem().string(); }

// The predictions of a folder: its depth records plus, when known, their sizes.
struct Prediction {
  KaptureRecord record;
  int width = 0, height = 0;  // 0 = take the GT size
};

std::vector<Prediction> ReadPredictions(const fs::path& pred_root) {
  if (!fs::is_directory(pred_root)) throw InputError(pred_root.string(), 0, "prediction folder not found");
  const fs::path records_txt = pred_root / "sensors" / "records_depth.txt";
  if (!fs::is_regular_file(records_txt)) {
    throw InputError(records_txt.string(), 0, "missing: the prediction folder has no depth records");
  }
  std::vector<Prediction> predictions;
  if (fs::is_regular_file(pred_root / "sensors" / "sensors.txt")) {
    const Kapture pred = ReadKapture(pred_root);
    for (const auto& r : pred.records_depth) {
      const Camera& cam = pred.Sensor(r.sensor_id).camera;
      predictions.push_back({r, cam.width, cam.height});
    }
    return predictions;
  }
  // No sensors.txt: records only; sizes come from GT.
  const std::string file = records_txt.string();
  for (const auto& line : internal::DataLines(ReadTextFile(records_txt))) {
    const auto f = internal::SplitComma(line.text);
    if (f.size() != 3) throw InputError(file, line.number, "expected 'timestamp, device_id, depth_map_path'");
    KaptureRecord r;
    r.timestamp = internal::ParseInt64(f[0], "timestamp", file, line.number);
    r.sensor_id = f[1];
    r.path = f[2];
    predictions.push_back({r, 0, 0});
  }
  return predictions;
}

// Finds predictions by image name: exact depth path, then path without
// extension, then file stem. A stem is used only when it names one prediction and
// one GT image: a recording of several runs (q00/000004, q01/000004) repeats stems,
// and a frame without a prediction must count as missing, not take another run's.
class PredictionIndex {
 public:
  PredictionIndex(const std::vector<Prediction>& predictions, const std::vector<std::string>& gt_images)
      : predictions_(predictions) {
    for (size_t i = 0; i < predictions.size(); ++i) {
      const std::string& path = predictions[i].record.path;
      by_path_.emplace(path, i);
      by_noext_.emplace(StripExtension(path), i);
      auto [it, inserted] = by_stem_.emplace(Stem(path), i);
      if (!inserted) it->second = kAmbiguous;
    }
    for (const std::string& image : gt_images) ++gt_stems_[Stem(image)];
  }
  const Prediction* Find(const std::string& image_path, const std::string& gt_depth_path) const {
    for (const std::string& key : {gt_depth_path, DepthPathForImage(image_path)}) {
      if (auto it = by_path_.find(key); it != by_path_.end()) return &predictions_[it->second];
    }
    for (const std::string& key : {StripExtension(image_path), StripExtension(gt_depth_path)}) {
      if (auto it = by_noext_.find(key); it != by_noext_.end()) return &predictions_[it->second];
    }
    if (auto gt = gt_stems_.find(Stem(image_path)); gt == gt_stems_.end() || gt->second != 1) return nullptr;
    for (const std::string& key : {Stem(image_path), Stem(gt_depth_path)}) {
      if (auto it = by_stem_.find(key); it != by_stem_.end() && it->second != kAmbiguous) {
        return &predictions_[it->second];
      }
    }
    return nullptr;
  }

 private:
  static constexpr size_t kAmbiguous = static_cast<size_t>(-1);
  const std::vector<Prediction>& predictions_;
  std::map<std::string, size_t> by_path_, by_noext_, by_stem_;
  std::map<std::string, int> gt_stems_;  // GT images per stem
};

}  // namespace

bool DepthEvalOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (!(min_depth > 0) || !std::isfinite(min_depth)) return fail("--min-depth must be > 0 m");
  if (!(max_depth > min_depth) || !std::isfinite(max_depth)) return fail("--max-depth must be > --min-depth");
  return true;
}

nlohmann::json DepthMetrics::ToJson() const {
  const bool p = pixels > 0;
  return {{"abs_rel", OrNull(abs_rel, p)}, {"sq_rel", OrNull(sq_rel, p)}, {"rmse", OrNull(rmse, p)},
          {"rmse_log", OrNull(rmse_log, p)}, {"d1", OrNull(d1, p)},         {"d2", OrNull(d2, p)},
          {"d3", OrNull(d3, p)},           {"near_25", OrNull(near_25, p)}, {"pixels", pixels},
          {"coverage", coverage}};
}

void DepthMetricsAccumulator::Add(double gt, double pred) {
  const double diff = gt - pred;
  sum_abs_rel_ += std::abs(diff) / gt;
  sum_sq_rel_ += diff * diff / gt;
  sum_sq_ += diff * diff;
  const double log_diff = std::log(gt) - std::log(pred);
  sum_sq_log_ += log_diff * log_diff;
  // max(gt/pred, pred/gt) < 1.25^i  <=>  |ln gt - ln pred| < i ln 1.25
  const double a = std::abs(log_diff);
  n_d1_ += a < kLog125;
  n_d2_ += a < 2 * kLog125;
  n_d3_ += a < 3 * kLog125;
  n_near_ += pred < 0.75 * gt;
  ++n_;
}

void DepthMetricsAccumulator::Merge(const DepthMetricsAccumulator& o) {
  sum_abs_rel_ += o.sum_abs_rel_;
  sum_sq_rel_ += o.sum_sq_rel_;
  sum_sq_ += o.sum_sq_;
  sum_sq_log_ += o.sum_sq_log_;
  n_ += o.n_;
  n_d1_ += o.n_d1_;
  n_d2_ += o.n_d2_;
  n_d3_ += o.n_d3_;
  n_near_ += o.n_near_;
  valid_gt_ += o.valid_gt_;
}

DepthMetrics DepthMetricsAccumulator::Metrics() const {
  DepthMetrics m;
  m.pixels = n_;
  m.valid_gt_pixels = valid_gt_;
  m.coverage = valid_gt_ > 0 ? static_cast<double>(n_) / valid_gt_ : 0.0;
  if (n_ == 0) return m;
  const double n = static_cast<double>(n_);
  m.abs_rel = sum_abs_rel_ / n;
  m.sq_rel = sum_sq_rel_ / n;
  m.rmse = std::sqrt(sum_sq_ / n);
  m.rmse_log = std::sqrt(sum_sq_log_ / n);
  m.d1 = n_d1_ / n;
  m.d2 = n_d2_ / n;
  m.d3 = n_d3_ / n;
  m.near_25 = n_near_ / n;
  return m;
}

DepthEvaluator::DepthEvaluator(const DepthEvalOptions& options) : options_(options) {
  std::string why;
  if (!options_.Check(&why)) throw InputError(why);
}

void DepthEvaluator::AddFrame(const std::string& image, const cv::Mat& gt, const cv::Mat& pred,
                              const cv::Mat& mask) {
  if (gt.type() != CV_32FC1) throw InternalError("DepthEvaluator: GT depth must be CV_32FC1 (" + image + ")");
  if (!pred.empty() && pred.type() != CV_32FC1) {
    throw InternalError("DepthEvaluator: predicted depth must be CV_32FC1 (" + image + ")");
  }
  if (!pred.empty() && pred.size() != gt.size()) {
    throw InputError(image, 0, fmt::format("prediction is {}x{} but GT is {}x{}", pred.cols, pred.rows,
                                           gt.cols, gt.rows));
  }
  if (!mask.empty() && mask.size() != gt.size()) {
    throw InputError(image, 0, fmt::format("person mask is {}x{} but GT is {}x{}", mask.cols, mask.rows,
                                           gt.cols, gt.rows));
  }
  cv::Mat mask16;
  if (!mask.empty()) mask.convertTo(mask16, CV_16U);

  auto gt_valid = [&](float g) { return std::isfinite(g) && g >= options_.min_depth && g <= options_.max_depth; };
  auto pred_valid = [](float p) { return std::isfinite(p) && p > 0.f; };

  DepthFrameRow row;
  row.image = image;
  row.has_prediction = !pred.empty();
  row.has_mask = !mask.empty();

  if (!pred.empty() && options_.median_scale) {
    std::vector<double> g, p;
    for (int y = 0; y < gt.rows; ++y) {
      const float* gr = gt.ptr<float>(y);
      const float* pr = pred.ptr<float>(y);
      for (int x = 0; x < gt.cols; ++x) {
        if (gt_valid(gr[x]) && pred_valid(pr[x])) {
          g.push_back(gr[x]);
          p.push_back(pr[x]);
        }
      }
    }
    const double mp = MedianOf(p);
    if (mp > 0) row.scale = MedianOf(g) / mp;
  }

  DepthMetricsAccumulator fb, f, b;
  for (int y = 0; y < gt.rows; ++y) {
    const float* gr = gt.ptr<float>(y);
    const float* pr = pred.empty() ? nullptr : pred.ptr<float>(y);
    const uint16_t* mr = mask16.empty() ? nullptr : mask16.ptr<uint16_t>(y);
    for (int x = 0; x < gt.cols; ++x) {
      if (!gt_valid(gr[x])) continue;
      const bool person = mr && mr[x] > 0;
      fb.AddValidGt();
      (person ? f : b).AddValidGt();
      if (!pr || !pred_valid(pr[x])) continue;
      const double p = row.scale * pr[x];
      fb.Add(gr[x], p);
      (person ? f : b).Add(gr[x], p);
    }
  }
  row.fb = fb.Metrics();
  row.f = f.Metrics();
  fb_.Merge(fb);
  f_.Merge(f);
  b_.Merge(b);
  if (pred.empty()) ++missing_;
  rows_.push_back(std::move(row));
}

DepthEvalResult DepthEvaluator::Result() const {
  DepthEvalResult r;
  r.options = options_;
  r.frames = static_cast<int>(rows_.size());
  r.frames_missing = missing_;
  r.fb = fb_.Metrics();
  r.f = f_.Metrics();
  r.b = b_.Metrics();
  r.rows = rows_;
  return r;
}

nlohmann::json DepthEvalResult::ToJson() const {
  return {{"frames", frames},
          {"F+B", fb.ToJson()},
          {"F", f.ToJson()},
          {"B", b.ToJson()},
          {"frames_missing", frames_missing},
          {"median_scale", options.median_scale},
          {"min_depth", options.min_depth},
          {"max_depth", options.max_depth}};
}

std::string DepthEvalResult::ToMarkdown() const {
  std::string md = fmt::format(
      "Depth evaluation: {} frames ({} without prediction), GT in [{:g}, {:g}] m, {}\n\n", frames,
      frames_missing, options.min_depth, options.max_depth,
      options.median_scale ? "MEDIAN-SCALED (not metric)" : "metric (no scaling)");
  md += "| pixels | count | coverage | AbsRel | SqRel | RMSE (m) | RMSElog | d<1.25 | d<1.25^2 | d<1.25^3 |\n";
  md += "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& [name, m] : {std::pair<const char*, const DepthMetrics&>{"F+B", fb},
                                std::pair<const char*, const DepthMetrics&>{"F", f}}) {
    const bool p = m.pixels > 0;
    md += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", name, m.pixels,
                      Cell(m.coverage, m.valid_gt_pixels > 0, "{:.3f}"), Cell(m.abs_rel, p), Cell(m.sq_rel, p),
                      Cell(m.rmse, p), Cell(m.rmse_log, p), Cell(m.d1, p, "{:.3f}"), Cell(m.d2, p, "{:.3f}"),
                      Cell(m.d3, p, "{:.3f}"));
  }
  if (f.valid_gt_pixels == 0) md += "\nF (people): no person pixels in query_gt/masks, so F is empty.\n";
  return md;
}

std::string DepthEvalResult::ToCsv() const {
  std::string csv = "image,has_prediction,has_mask,scale";
  for (const char* set : {"fb", "f"}) {
    for (const char* k : {"pixels", "coverage", "abs_rel", "sq_rel", "rmse", "rmse_log", "d1", "d2", "d3"}) {
      csv += fmt::format(",{}_{}", set, k);
    }
  }
  csv += "\n";
  for (const auto& row : rows) {
    csv += fmt::format("{},{},{},{}", row.image, row.has_prediction ? 1 : 0, row.has_mask ? 1 : 0, row.scale);
    for (const DepthMetrics* m : {&row.fb, &row.f}) {
      const bool p = m->pixels > 0;
      auto v = [&](double x) { return p ? fmt::format("{}", x) : std::string(); };
      csv += fmt::format(",{},{},{},{},{},{},{},{},{}", m->pixels, m->coverage, v(m->abs_rel), v(m->sq_rel),
                         v(m->rmse), v(m->rmse_log), v(m->d1), v(m->d2), v(m->d3));
    }
    csv += "\n";
  }
  return csv;
}

DepthEvalResult EvaluateDepth(const fs::path& gt_root, const fs::path& pred_root,
                              const DepthEvalOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError(why);
  const Kapture gt = ReadKapture(gt_root);
  if (!gt.HasDepth()) {
    throw InputError((gt_root / "sensors" / "records_depth.txt").string(), 0,
                     "no GT depth records (is this a query_gt folder?)");
  }
  const std::vector<Prediction> predictions = ReadPredictions(pred_root);

  // Image path of each GT depth record, through its camera record.
  std::map<const KaptureRecord*, std::string> image_of_depth;
  for (const auto& cam : gt.records_camera) {
    if (const KaptureRecord* d = gt.DepthRecordFor(cam)) image_of_depth[d] = cam.path;
  }
  // Without a camera record, the depth path stands in for the image name.
  auto image_name = [&](const KaptureRecord& depth_record) {
    auto it = image_of_depth.find(&depth_record);
    return it != image_of_depth.end() ? it->second : depth_record.path;
  };
  std::vector<std::string> gt_images;
  for (const auto& record : gt.records_depth) gt_images.push_back(image_name(record));
  const PredictionIndex index(predictions, gt_images);

  DepthEvaluator evaluator(options);
  ProgressBar progress("eval depth", gt.records_depth.size());
  for (const auto& record : gt.records_depth) {
    const Camera& gt_cam = gt.Sensor(record.sensor_id).camera;
    const std::string image = image_name(record);
    const cv::Mat gt_depth = ReadKaptureDepth(RecordPath(gt_root, record).string(), gt_cam.width, gt_cam.height);
    cv::Mat pred_depth;
    if (const Prediction* p = index.Find(image, record.path)) {
      const int w = p->width > 0 ? p->width : gt_cam.width;
      const int h = p->height > 0 ? p->height : gt_cam.height;
      const fs::path pred_file = RecordPath(pred_root, p->record);
      if (w != gt_cam.width || h != gt_cam.height) {
        throw InputError(pred_file.string(), 0,
                         fmt::format("prediction is {}x{} but GT is {}x{}", w, h, gt_cam.width, gt_cam.height));
      }
      pred_depth = ReadKaptureDepth(pred_file.string(), w, h);
    }
    const fs::path mask_path = MaskPath(gt_root, image);
    const cv::Mat mask = fs::is_regular_file(mask_path) ? ReadMask16(mask_path.string()) : cv::Mat();
    evaluator.AddFrame(image, gt_depth, pred_depth, mask);
    progress.Tick();
  }
  progress.Finish();
  return evaluator.Result();
}

}  // namespace dnd
