#include "query/query_pipeline.h"

#include <algorithm>
#include <condition_variable>
#include <functional>
#include <future>
#include <mutex>
#include <optional>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/task_threads.h"
#include "core/timer.h"
#include "depth/people/person_segmenter.h"

namespace dnd {

bool QueryPipelineOptions::Check(std::string* why) const {
  std::string inner;
  if (!localizer.Check(&inner)) {
    if (why) *why = "localizer: " + inner;
    return false;
  }
  if (!depth.Check(&inner)) {
    if (why) *why = "depth: " + inner;
    return false;
  }
  if (parallel_completions < 1) {
    if (why) *why = "parallel_completions must be >= 1";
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
  // The pose verification's confidence in [0, 1] (a refused pose's too; its reason
  // then says which check failed).
  j["confidence"] = localization.confidence;
  j["inliers"] = localization.num_inliers;
  j["matches"] = localization.num_matches;
  j["inlier_ratio"] = localization.inlier_ratio;
  j["reprojection_error_px"] = localization.reprojection_error_px;
  j["prior_points"] = prior_points;
  j["removed_pixels"] = removed_pixels;
  j["ceiling_lowered_pixels"] = ceiling_lowered_pixels;
  j["floor_lowered_pixels"] = floor_lowered_pixels;
  j["people"] = nlohmann::json::array();
  for (const PersonDepth& person : people) j["people"].push_back(PersonDepthJson(person));
  j["timing_ms"] = timing_ms;
  return j;
}

namespace {

// The localiser settings the commands take as flags (tools/localizer_cli.h), so that
// a health answer or a run's output says which setting gave its poses.
nlohmann::json LocalizerSettingsJson(const LocalizerOptions& o) {
  return {{"seed", o.pose.ransac.seed},
          {"max_features", o.features.max_features},
          {"query_first_octave", o.features.first_octave},
          {"min_inliers", o.min_inliers},
          {"min_tentative_inliers", o.min_tentative_inliers},
          {"max_error_px", o.pose.ransac.max_error},
          {"top_k", o.retrieval.top_k},
          {"min_confidence", o.verification.min_confidence},
          {"rival", o.verification.find_rival},
          {"rival_slide_m", o.verification.rival_slide_m},
          {"doubled_octave_retry", o.doubled_octave_retry}};
}

// Objects made on demand (at most `capacity`), one per concurrent user, reused.
template <typename T>
class Pool {
 public:
  Pool(std::function<std::unique_ptr<T>()> make, int capacity) : make_(std::move(make)), capacity_(capacity) {}

  class Lease {
   public:
    Lease(Pool* pool, std::unique_ptr<T> item) : pool_(pool), item_(std::move(item)) {}
    ~Lease() { pool_->Return(std::move(item_)); }
    T* operator->() { return item_.get(); }
    T& operator*() { return *item_; }
   private:
    Pool* pool_;
    std::unique_ptr<T> item_;
  };

  void Put(std::unique_ptr<T> item) {
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(std::move(item));
    ++created_;
  }

  // A lease on an idle object, or none when every made one is in use (never makes one).
  std::optional<Lease> TryAcquire() {
    std::lock_guard<std::mutex> lock(mutex_);
    if (free_.empty()) return std::nullopt;
    auto item = std::move(free_.back());
    free_.pop_back();
    return std::optional<Lease>(std::in_place, this, std::move(item));
  }

  Lease Acquire() {
    std::unique_lock<std::mutex> lock(mutex_);
    available_.wait(lock, [&] { return !free_.empty() || created_ < capacity_; });
    if (!free_.empty()) {
      auto item = std::move(free_.back());
      free_.pop_back();
      return Lease(this, std::move(item));
    }
    ++created_;
    lock.unlock();
    // Made outside the lock: loading a model takes a while.
    try {
      return Lease(this, make_());
    } catch (...) {
      std::lock_guard<std::mutex> relock(mutex_);
      --created_;
      available_.notify_one();
      throw;
    }
  }

 private:
  void Return(std::unique_ptr<T> item) {
    if (!item) return;
    std::lock_guard<std::mutex> lock(mutex_);
    free_.push_back(std::move(item));
    available_.notify_one();
  }
  std::function<std::unique_ptr<T>()> make_;
  int capacity_;
  int created_ = 0;
  std::mutex mutex_;
  std::condition_variable available_;
  std::vector<std::unique_ptr<T>> free_;
};

class QueryPipelineImpl : public QueryPipeline {
 public:
  QueryPipelineImpl(std::shared_ptr<const MapBundle> map, std::shared_ptr<const MapReprojector> reprojector,
                    const QueryPipelineOptions& options)
      : map_(std::move(map)), options_(options) {
    std::string why;
    if (!options_.Check(&why)) throw InputError("query options: " + why);
    if (!map_) throw InputError("query pipeline: no map");
    if (reprojector && &reprojector->map() != map_.get())
      throw InputError("query pipeline: the reprojector given was built over another map");
    localizer_ = Localizer::Create(map_, options_.localizer);
    // One prepared map (block index, visibility model) for every pooled pipeline.
    if (!reprojector) reprojector = std::make_shared<const MapReprojector>(*map_);
    const DepthPipelineOptions depth_options = options_.depth;
    depth_ = std::make_unique<Pool<DepthPipeline>>(
        [reprojector, depth_options] { return std::make_unique<DepthPipeline>(reprojector, depth_options); },
        options_.parallel_completions);
    // The first one now, so that a model that cannot load fails here.
    auto first = std::make_unique<DepthPipeline>(reprojector, options_.depth);
    floor_source_ = first->floor_source();
    std::vector<std::unique_ptr<DepthPipeline>> made;
    made.push_back(std::move(first));
    if (options_.warm_up) {
      while (static_cast<int>(made.size()) < options_.parallel_completions)
        made.push_back(std::make_unique<DepthPipeline>(reprojector, options_.depth));
      WarmUp(made);
    }
    for (auto& pipeline : made) depth_->Put(std::move(pipeline));
    if (options_.overlap_occluders && options_.depth.occluders.source != OccluderMaskSource::kGt)
      side_ = std::make_unique<TaskThreads>(options_.parallel_completions);
  }

  QueryResult Query(const cv::Mat& image, const Camera& camera, bool want_depth) const override {
    CheckImage(image, camera);
    Timer total;
    QueryResult result;
    // None idle (more callers than pooled pipelines): one stage after the other.
    std::optional<Pool<DepthPipeline>::Lease> depth =
        want_depth && side_ ? depth_->TryAcquire() : std::optional<Pool<DepthPipeline>::Lease>();
    if (depth) {
      std::future<OccluderMasks> masks = side_->Run([&] { return (*depth)->FindOccluders(image); });
      try {
        Localize(image, camera, &result);
      } catch (...) {
        masks.wait();  // the task reads `image` and the leased pipeline
        throw;
      }
      const OccluderMasks found = masks.get();
      if (result.localization.registered)
        MakeDepth(**depth, image, camera, result.localization.cam_from_world, found, options_.depth.prior_budget,
                  &result);
    } else {
      Localize(image, camera, &result);
      if (want_depth && result.localization.registered)
        MakeDepth(image, camera, result.localization.cam_from_world, cv::Mat(), options_.depth.prior_budget, &result);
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
    PriorBudget budget = options_.depth.prior_budget;
    if (max_prior_points > 0) budget = {max_prior_points, seed};
    MakeDepth(image, camera, cam_from_world, person_mask, budget, &result);
    result.timing_ms["total"] = total.ElapsedMs();
    return result;
  }

  std::map<std::string, Camera> Cameras() const override { return map_->cameras; }

  nlohmann::json Describe() const override {
    const auto& c = options_.depth.completion;
    return {
        {"points", map_->points.size()},
        {"dense_points", map_->dense.size()},
        {"images", map_->images.size()},
        {"method", CompletionMethodToString(c.method)},
        {"model", c.model_path.empty() ? "default" : c.model_path},
        {"occluders", OccluderMaskSourceToString(options_.depth.occluders.source)},
        {"segmenter", options_.depth.segmenter.model_path.empty() ? "default" : options_.depth.segmenter.model_path},
        {"verify_masks", c.people.verification.min_inconsistent},
        {"floor", floor_source_},
        {"localizer", LocalizerSettingsJson(options_.localizer)}};
  }

 private:
  void WarmUp(const std::vector<std::unique_ptr<DepthPipeline>>& pipelines) const {
    if (map_->images.empty()) return;
    const Rigid3d& cam_from_world = map_->images.front().cam_from_world;
    for (const auto& [id, camera] : map_->cameras) {
      const cv::Mat grey(camera.height, camera.width, CV_8UC3, cv::Scalar(128, 128, 128));
      localizer_->Localize(grey, camera);  // no features: returns at once, after SIFT's first call
      for (const auto& pipeline : pipelines) pipeline->Run(grey, camera, cam_from_world, cv::Mat());
    }
  }

  static void CheckImage(const cv::Mat& image, const Camera& camera) {
    if (image.empty()) throw InputError("query image is empty");
    if (image.cols != camera.width || image.rows != camera.height)
      throw InputError("query image is " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                       " but the camera is " + std::to_string(camera.width) + "x" +
                       std::to_string(camera.height));
    if (image.type() != CV_8UC3) throw InputError("query image must be 8-bit BGR");
  }

  void Localize(const cv::Mat& image, const Camera& camera, QueryResult* result) const {
    Timer timer;
    result->localization = localizer_->Localize(image, camera);
    result->timing_ms["localize"] = timer.ElapsedMs();
    for (const auto& [stage, ms] : result->localization.timing_ms) result->timing_ms["localize." + stage] = ms;
  }

  void MakeDepth(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                 const cv::Mat& person_mask, const PriorBudget& budget, QueryResult* result) const {
    auto depth = depth_->Acquire();
    MakeDepth(*depth, image, camera, cam_from_world, depth->FindOccluders(image, person_mask), budget,
              result);
  }

  static void MakeDepth(const DepthPipeline& depth, const cv::Mat& image, const Camera& camera,
                        const Rigid3d& cam_from_world, const OccluderMasks& masks, const PriorBudget& budget,
                        QueryResult* result) {
    const DepthFrame frame = depth.Run(image, camera, cam_from_world, masks, budget);
    result->prior_points = frame.prior.num_points;
    result->removed_pixels = frame.filtered.removed_pixels;
    result->prior = frame.filtered.depth;
    result->occluder_mask = frame.filtered.person_mask;
    result->depth = frame.depth;
    result->people = frame.people;
    result->ceiling_lowered_pixels = frame.ceiling_lowered_pixels;
    result->floor_lowered_pixels = frame.floor_lowered_pixels;
    result->timing_ms["reproject"] = frame.reproject_ms;
    result->timing_ms["occluders"] = frame.filter_ms;
    result->timing_ms["occluders.masks"] = masks.ms;
    result->timing_ms["complete"] = frame.complete_ms;
  }

  std::shared_ptr<const MapBundle> map_;
  QueryPipelineOptions options_;
  std::unique_ptr<Localizer> localizer_;
  std::unique_ptr<Pool<DepthPipeline>> depth_;
  std::string floor_source_;
  std::unique_ptr<TaskThreads> side_;  // for overlap_occluders; declared last, so joined first
};

}  // namespace

std::unique_ptr<QueryPipeline> QueryPipeline::Create(std::shared_ptr<const MapBundle> map,
                                                     const QueryPipelineOptions& options) {
  return std::make_unique<QueryPipelineImpl>(std::move(map), nullptr, options);
}

std::unique_ptr<QueryPipeline> QueryPipeline::Create(std::shared_ptr<const MapBundle> map,
                                                     std::shared_ptr<const MapReprojector> reprojector,
                                                     const QueryPipelineOptions& options) {
  if (!reprojector) throw InputError("query pipeline: no reprojector");
  return std::make_unique<QueryPipelineImpl>(std::move(map), std::move(reprojector), options);
}

std::unique_ptr<QueryPipeline> QueryPipeline::Load(const fs::path& map_dir,
                                                   const QueryPipelineOptions& options) {
  auto map = std::make_shared<const MapBundle>(MapBundle::Load(map_dir));
  const QueryPipelineOptions with_venue = WithVenueModels(options, *map, map_dir);
  return Create(std::move(map), with_venue);
}

QueryPipelineOptions WithVenueModels(QueryPipelineOptions options, const MapBundle& map, const fs::path& map_dir) {
  options.depth = WithVenueModels(options.depth, map, map_dir, options.image_only_verify_masks);
  return options;
}

DepthPipelineOptions WithVenueModels(DepthPipelineOptions options, const MapBundle& map, const fs::path& map_dir,
                                     double image_only_verify_masks) {
  const bool shipped_segmenter = options.segmenter.model_path.empty() && VenueSegmenterPath(map_dir).empty();
  if (options.segmenter.model_path.empty()) options.segmenter.model_path = VenueSegmenterPath(map_dir);
  if (options.completion.model_path.empty()) options.completion.model_path = VenueModelPath(map_dir);
  PersonVerificationOptions& verification = options.completion.people.verification;
  const bool image_only = map.info.is_object() && map.info.value("source", std::string()) == "sfm";
  if (image_only_verify_masks >= 0 && shipped_segmenter && image_only)
    verification.min_inconsistent = std::max(verification.min_inconsistent, image_only_verify_masks);
  return options;
}

}  // namespace dnd
