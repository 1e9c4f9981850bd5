#include "query/robustness.h"

#include <cmath>

#include <fmt/format.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "datasets/kapture.h"

namespace dnd {

bool RobustnessOptions::Check(std::string* why) const {
  for (double a : noise_deg) {
    if (!(a >= 0 && a <= 180)) {
      if (why) *why = "noise levels must be in [0, 180] degrees";
      return false;
    }
  }
  for (int n : points) {
    if (n <= 0) {
      if (why) *why = "point budgets must be positive";
      return false;
    }
  }
  return eval.Check(why);
}

Rigid3d RotateAboutCenter(const Rigid3d& cam_from_world, const Eigen::Vector3d& axis_in_cam,
                          double angle_deg) {
  const Eigen::Quaterniond delta(Eigen::AngleAxisd(angle_deg * M_PI / 180.0, axis_in_cam.normalized()));
  // x' = D (R x + t): the centre -R^T t maps to 0 in both, so it stays put.
  return Rigid3d(delta * cam_from_world.rotation, delta * cam_from_world.translation);
}

Eigen::Vector3d RandomAxis(std::mt19937_64& rng) {
  // Uniform on the sphere: z uniform in [-1, 1], longitude uniform. Drawn from raw
  // 64-bit outputs so that the bytes do not depend on the standard library's
  // distribution implementations.
  const double u = (rng() >> 11) * (1.0 / 9007199254740992.0);
  const double v = (rng() >> 11) * (1.0 / 9007199254740992.0);
  const double z = 2 * u - 1, phi = 2 * M_PI * v, r = std::sqrt(std::max(0.0, 1 - z * z));
  return Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z);
}

namespace {

struct Frame {
  KaptureRecord image;
  KaptureRecord depth;
  Camera camera;
  Camera depth_camera;
  Rigid3d cam_from_world;
};

uint64_t FrameSeed(uint64_t seed, size_t index) {
  // splitmix64 of (seed, index): nearby seeds give unrelated streams.
  uint64_t z = seed + 0x9E3779B97F4A7C15ull * (index + 1);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
  return z ^ (z >> 31);
}

RobustnessEntry RunLevel(const QueryPipeline& pipeline, const fs::path& query_root,
                         const fs::path& gt_root, const std::vector<Frame>& frames,
                         const RobustnessOptions& options, double noise_deg, int points,
                         const std::string& label) {
  DepthEvaluator evaluator(options.eval);
  ProgressBar progress(label, frames.size());
  double prior_points = 0;
  for (size_t i = 0; i < frames.size(); ++i) {
    const Frame& f = frames[i];
    std::mt19937_64 rng(FrameSeed(options.seed, i));
    const Eigen::Vector3d axis = RandomAxis(rng);
    const Rigid3d pose = noise_deg > 0 ? RotateAboutCenter(f.cam_from_world, axis, noise_deg) : f.cam_from_world;
    const cv::Mat image = ReadImage(RecordPath(query_root, f.image).string());
    const cv::Mat gt = ReadKaptureDepth(RecordPath(gt_root, f.depth).string(), f.depth_camera.width,
                                        f.depth_camera.height);
    const cv::Mat mask = ReadMaskIfPresent(gt_root, f.image.path);
    const QueryResult r = pipeline.DepthAtPose(image, f.camera, pose, options.use_gt_masks ? mask : cv::Mat(),
                                               points, rng());
    prior_points += r.prior_points;
    evaluator.AddFrame(f.image.path, gt, r.depth, mask);
    progress.Tick();
  }
  RobustnessEntry entry;
  entry.noise_deg = noise_deg;
  entry.points = points;
  entry.mean_prior_points = frames.empty() ? 0 : prior_points / frames.size();
  entry.eval = evaluator.Result();
  return entry;
}

std::string Cell(const DepthEvalResult& e, double DepthMetrics::*field) {
  const std::string fb = e.fb.pixels > 0 ? fmt::format("{:.3f}", e.fb.*field) : "-";
  const std::string f = e.f.pixels > 0 ? fmt::format("{:.3f}", e.f.*field) : "-";
  return fb + " / " + f;
}

std::string Table(const std::vector<RobustnessEntry>& entries, bool budget) {
  std::string md = budget ? "| points | prior points |" : "| noise | prior points |";
  md += " AbsRel | SqRel | RMSE | RMSElog | d<1.25 | d<1.25^2 | d<1.25^3 |\n";
  md += "|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& e : entries) {
    md += budget ? fmt::format("| {} | {:.0f} |", e.points, e.mean_prior_points)
                 : fmt::format("| {:g} deg | {:.0f} |", e.noise_deg, e.mean_prior_points);
    for (auto field : {&DepthMetrics::abs_rel, &DepthMetrics::sq_rel, &DepthMetrics::rmse,
                       &DepthMetrics::rmse_log, &DepthMetrics::d1, &DepthMetrics::d2, &DepthMetrics::d3})
      md += " " + Cell(e.eval, field) + " |";
    md += "\n";
  }
  return md;
}

}  // namespace

nlohmann::json RobustnessResult::ToJson() const {
  nlohmann::json j;
  j["method"] = method;
  j["seed"] = seed;
  j["frames"] = frames;
  j["frames_skipped"] = frames_skipped;
  j["noise"] = nlohmann::json::array();
  for (const auto& e : noise)
    j["noise"].push_back({{"noise_deg", e.noise_deg}, {"mean_prior_points", e.mean_prior_points}, {"eval", e.eval.ToJson()}});
  j["points"] = nlohmann::json::array();
  for (const auto& e : budget)
    j["points"].push_back({{"points", e.points}, {"mean_prior_points", e.mean_prior_points}, {"eval", e.eval.ToJson()}});
  return j;
}

std::string RobustnessResult::ToMarkdown() const {
  std::string md = fmt::format("Orientation noise ({}; cells F+B / F; seed {})\n\n", method, seed);
  md += Table(noise, false);
  if (!budget.empty()) {
    md += fmt::format("\nSparse point budget at GT poses ({}; cells F+B / F)\n\n", method);
    md += Table(budget, true);
  }
  return md;
}

RobustnessResult RunRobustness(const QueryPipeline& pipeline, const fs::path& query_root,
                               const fs::path& gt_root, const RobustnessOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("robustness: " + why);
  const Kapture query = ReadKapture(query_root);
  const Kapture gt = ReadKapture(gt_root);
  std::vector<Frame> frames;
  int skipped = 0;
  for (const auto& record : query.records_camera) {
    const auto pose = gt.CamFromWorld(record);
    const KaptureRecord* depth = gt.DepthRecordFor(record);
    if (!pose || !depth) {
      ++skipped;
      continue;
    }
    Frame f;
    f.image = record;
    f.depth = *depth;
    f.camera = query.Sensor(record.sensor_id).camera;
    f.depth_camera = gt.sensors.count(depth->sensor_id) ? gt.Sensor(depth->sensor_id).camera : f.camera;
    if (f.depth_camera.width <= 0) f.depth_camera = f.camera;
    f.cam_from_world = *pose;
    frames.push_back(f);
  }
  if (frames.empty())
    throw InputError(gt_root.string(), 0, "no query frame has both a GT pose and GT depth");

  RobustnessResult result;
  result.method = pipeline.Describe().value("method", "");
  result.seed = options.seed;
  result.frames = static_cast<int>(frames.size());
  result.frames_skipped = skipped;
  std::vector<double> levels = {0.0};
  for (double a : options.noise_deg)
    if (a > 0) levels.push_back(a);
  for (double a : levels)
    result.noise.push_back(RunLevel(pipeline, query_root, gt_root, frames, options, a, 0,
                                    fmt::format("noise {:g} deg", a)));
  for (int n : options.points)
    result.budget.push_back(RunLevel(pipeline, query_root, gt_root, frames, options, 0, n,
                                     fmt::format("{} points", n)));
  return result;
}

}  // namespace dnd
