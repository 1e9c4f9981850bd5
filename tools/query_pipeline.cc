#include "tools/query_pipeline.h"

#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <numeric>
#include <random>
#include <set>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/timer.h"
#include "depth/baselines/floor_plane.h"

namespace dnd {

std::string OccluderFilterToString(OccluderFilter filter) {
  switch (filter) {
    case OccluderFilter::kNone: return "none";
    case OccluderFilter::kMask: return "mask";
  }
  return "none";
}

OccluderFilter OccluderFilterFromString(const std::string& name) {
  if (name == "none") return OccluderFilter::kNone;
  if (name == "mask") return OccluderFilter::kMask;
  throw InputError("unknown occluder filter '" + name + "' (expected none or mask)");
}

bool QueryPipelineOptions::Check(std::string* why) const {
  std::string inner;
  if (!localizer.Check(&inner)) {
    if (why) *why = "localizer: " + inner;
    return false;
  }
  if (!reproject.Check(&inner)) {
    if (why) *why = "reproject: " + inner;
    return false;
  }
  if (!completion.Check(&inner)) {
    if (why) *why = "completion: " + inner;
    return false;
  }
  return true;
}

nlohmann::json QueryResult::ToJson() const {
  nlohmann::json j;
  j["registered"] = localization.registered;
  if (!localization.reason.empty()) j["reason"] = localization.reason;
  if (localization.registered) {
    const auto& q = localization.cam_from_world.rotation;
    const auto& t = localization.cam_from_world.translation;
    j["pose"] = {{"qw", q.w()}, {"qx", q.x()}, {"qy", q.y()}, {"qz", q.z()},
                 {"tx", t.x()}, {"ty", t.y()}, {"tz", t.z()}};
  } else {
    j["pose"] = nullptr;
  }
  j["inliers"] = localization.num_inliers;
  j["matches"] = localization.num_matches;
  j["inlier_ratio"] = localization.inlier_ratio;
  j["reprojection_error_px"] = localization.reprojection_error_px;
  j["prior_points"] = prior_points;
  j["timing_ms"] = timing_ms;
  return j;
}

int RemovePriorInsideMask(SparsePrior* prior, const cv::Mat& person_mask) {
  if (person_mask.empty() || prior->depth.empty()) return prior->num_points;
  if (person_mask.size() != prior->depth.size())
    throw InputError("person mask is " + std::to_string(person_mask.cols) + "x" +
                     std::to_string(person_mask.rows) + ", image is " + std::to_string(prior->depth.cols) +
                     "x" + std::to_string(prior->depth.rows));
  cv::Mat mask32;
  person_mask.convertTo(mask32, CV_32F);
  std::set<int> kept;
  int dense_pixels = 0;
  for (int v = 0; v < prior->depth.rows; ++v) {
    for (int u = 0; u < prior->depth.cols; ++u) {
      if (prior->depth.at<float>(v, u) <= 0) continue;
      const int id = prior->point_id.empty() ? -2 : prior->point_id.at<int32_t>(v, u);
      if (mask32.at<float>(v, u) > 0) {
        prior->depth.at<float>(v, u) = 0;
        if (!prior->mask.empty()) prior->mask.at<uint8_t>(v, u) = 0;
        if (!prior->point_id.empty()) prior->point_id.at<int32_t>(v, u) = -1;
        continue;
      }
      if (id >= 0) kept.insert(id); else ++dense_pixels;
    }
  }
  prior->num_points = static_cast<int>(kept.size()) + dense_pixels;
  return prior->num_points;
}

int SubsamplePrior(SparsePrior* prior, int max_points, uint64_t seed) {
  if (max_points <= 0 || prior->depth.empty()) return prior->num_points;
  // Group pixels by map point; a dense-cloud pixel is its own point.
  std::unordered_map<int64_t, std::vector<int>> pixels_of;
  std::vector<int64_t> order;
  for (int i = 0; i < prior->depth.rows * prior->depth.cols; ++i) {
    if (prior->depth.at<float>(i) <= 0) continue;
    const int id = prior->point_id.empty() ? -2 : prior->point_id.at<int32_t>(i);
    const int64_t key = id >= 0 ? id : -1 - static_cast<int64_t>(i);
    auto& list = pixels_of[key];
    if (list.empty()) order.push_back(key);
    list.push_back(i);
  }
  if (static_cast<int>(order.size()) <= max_points) return prior->num_points = static_cast<int>(order.size());
  // Pixel order, not hash order, so that the same seed gives the same subset.
  std::mt19937_64 rng(seed);
  std::shuffle(order.begin(), order.end(), rng);
  for (size_t k = max_points; k < order.size(); ++k) {
    for (int i : pixels_of[order[k]]) {
      prior->depth.at<float>(i) = 0;
      if (!prior->mask.empty()) prior->mask.at<uint8_t>(i) = 0;
      if (!prior->point_id.empty()) prior->point_id.at<int32_t>(i) = -1;
    }
  }
  return prior->num_points = max_points;
}

namespace {

// Completers made on demand, one per concurrent user, reused afterwards.
class CompleterPool {
 public:
  explicit CompleterPool(CompletionOptions options) : options_(std::move(options)) {
    free_.push_back(DepthCompleter::Create(options_));
    name_ = free_.back()->Name();
  }
  const std::string& name() const { return name_; }

  class Lease {
   public:
    Lease(CompleterPool* pool, std::unique_ptr<DepthCompleter> c) : pool_(pool), c_(std::move(c)) {}
    ~Lease() { pool_->Return(std::move(c_)); }
    DepthCompleter& operator*() { return *c_; }
   private:
    CompleterPool* pool_;
    std::unique_ptr<DepthCompleter> c_;
  };

  Lease Acquire() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!free_.empty()) {
        auto c = std::move(free_.back());
        free_.pop_back();
        return Lease(this, std::move(c));
      }
    }
    // Created outside the lock: loading a model takes a while.
    return Lease(this, DepthCompleter::Create(options_));
  }

 private:
  void Return(std::unique_ptr<DepthCompleter> c) {
    if (!c) return;
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(std::move(c));
  }
  CompletionOptions options_;
  std::string name_;
  std::mutex mutex_;
  std::vector<std::unique_ptr<DepthCompleter>> free_;
};

class QueryPipelineImpl : public QueryPipeline {
 public:
  QueryPipelineImpl(std::shared_ptr<const MapBundle> map, const QueryPipelineOptions& options)
      : map_(std::move(map)), options_(options) {
    std::string why;
    if (!options_.Check(&why)) throw InputError("query options: " + why);
    if (!map_) throw InputError("query pipeline: no map");
    localizer_ = Localizer::Create(map_, options_.localizer);
    completers_ = std::make_unique<CompleterPool>(options_.completion);
    floor_plane_ = FloorPlaneFromJson(map_->info);
  }

  QueryResult Query(const cv::Mat& image, const Camera& camera, bool want_depth) const override {
    CheckImage(image, camera);
    Timer total;
    QueryResult result;
    Timer timer;
    result.localization = localizer_->Localize(image, camera);
    result.timing_ms["localize"] = timer.ElapsedMs();
    for (const auto& [stage, ms] : result.localization.timing_ms) result.timing_ms["localize." + stage] = ms;
    if (want_depth && result.localization.registered) {
      MakeDepth(image, camera, result.localization.cam_from_world, cv::Mat(), 0, 0, &result);
    }
    result.timing_ms["total"] = total.ElapsedMs();
    return result;
  }

  QueryResult DepthAtPose(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                          const cv::Mat& person_mask, int max_prior_points, uint64_t seed) const override {
    CheckImage(image, camera);
    Timer total;
    QueryResult result;
    result.localization.registered = true;
    result.localization.cam_from_world = cam_from_world;
    MakeDepth(image, camera, cam_from_world, person_mask, max_prior_points, seed, &result);
    result.timing_ms["total"] = total.ElapsedMs();
    return result;
  }

  std::map<std::string, Camera> Cameras() const override { return map_->cameras; }

  nlohmann::json Describe() const override {
    return {{"points", map_->points.size()},
            {"dense_points", map_->dense.size()},
            {"images", map_->images.size()},
            {"method", CompletionMethodToString(options_.completion.method)},
            {"completer", completers_->name()},
            {"model", options_.completion.model_path.empty() ? "default" : options_.completion.model_path},
            {"occluders", OccluderFilterToString(options_.occluders)}};
  }

 private:
  static void CheckImage(const cv::Mat& image, const Camera& camera) {
    if (image.empty()) throw InputError("query image is empty");
    if (image.cols != camera.width || image.rows != camera.height)
      throw InputError("query image is " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                       " but the camera is " + std::to_string(camera.width) + "x" +
                       std::to_string(camera.height));
    if (image.type() != CV_8UC3) throw InputError("query image must be 8-bit BGR");
  }

  void MakeDepth(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                 const cv::Mat& person_mask, int max_prior_points, uint64_t seed,
                 QueryResult* result) const {
    Timer timer;
    SparsePrior prior = ReprojectMap(*map_, camera, cam_from_world, options_.reproject);
    result->timing_ms["reproject"] = timer.ElapsedMs();
    timer.Restart();
    if (options_.occluders == OccluderFilter::kMask) RemovePriorInsideMask(&prior, person_mask);
    if (max_prior_points > 0) SubsamplePrior(&prior, max_prior_points, seed);
    result->timing_ms["occluders"] = timer.ElapsedMs();
    result->prior_points = prior.num_points;
    result->prior = prior.depth;

    timer.Restart();
    CompletionInput input;
    input.image = image;
    input.sparse_depth = prior.depth;
    if (options_.occluders == OccluderFilter::kMask) input.person_mask = person_mask;
    input.camera = camera;
    input.cam_from_world = cam_from_world;
    input.floor_plane_in_world = floor_plane_;
    auto lease = completers_->Acquire();
    result->depth = (*lease).Complete(input);
    result->timing_ms["complete"] = timer.ElapsedMs();
  }

  std::shared_ptr<const MapBundle> map_;
  QueryPipelineOptions options_;
  std::unique_ptr<Localizer> localizer_;
  std::unique_ptr<CompleterPool> completers_;
  std::optional<Eigen::Vector4d> floor_plane_;
};

}  // namespace

std::unique_ptr<QueryPipeline> QueryPipeline::Create(std::shared_ptr<const MapBundle> map,
                                                     const QueryPipelineOptions& options) {
  return std::make_unique<QueryPipelineImpl>(std::move(map), options);
}

std::unique_ptr<QueryPipeline> QueryPipeline::Load(const fs::path& map_dir,
                                                   const QueryPipelineOptions& options) {
  auto map = std::make_shared<const MapBundle>(MapBundle::Load(map_dir));
  return Create(std::move(map), options);
}

}  // namespace dnd
