#include "depth/depth_pipeline.h"

#include <random>
#include <unordered_map>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/timer.h"
#include "depth/venue_bounds.h"
#include "mapping/floor_plane.h"

namespace dnd {

bool DepthPipelineOptions::Check(std::string* why) const {
  if (!reproject.Check(why) || !occluders.Check(why) || !completion.Check(why)) return false;
  if (prior_budget.max_points < 0) {
    if (why) *why = "prior_budget.max_points must be >= 0 (0 = all points)";
    return false;
  }
  if (occluders.source == OccluderMaskSource::kDetector && !detector.Check(why)) return false;
  if (occluders.source == OccluderMaskSource::kLearned && !segmenter.Check(why)) return false;
  if (!second_opinion.Check(why)) return false;
  if (!floor_support.Check(why)) return false;
  return true;
}

nlohmann::json PersonDepthJson(const PersonDepth& person) {
  return {{"instance", person.instance}, {"pixels", person.pixels}, {"depth_m", person.depth_m},
          {"source", person.source}};
}

nlohmann::json DepthFrame::Summary() const {
  nlohmann::json people_json = nlohmann::json::array();
  for (const PersonDepth& person : people) people_json.push_back(PersonDepthJson(person));
  return {{"prior_points", prior.num_points},
          {"prior_pixels", filtered.prior_pixels},
          {"removed_pixels", filtered.removed_pixels},
          {"detections", detections},
          {"ceiling_lowered_pixels", ceiling_lowered_pixels},
          {"floor_lowered_pixels", floor_lowered_pixels},
          {"people", people_json},
          {"second_opinion",
           {{"asked", second_opinion.asked},
            {"outside_share", second_opinion.outside_share},
            {"proposals", second_opinion.proposals},
            {"confirmed", second_opinion.confirmed},
            {"added_pixels", second_opinion.added_pixels}}},
          {"timing_ms", {{"reproject", reproject_ms}, {"filter", filter_ms}, {"complete", complete_ms}}}};
}

namespace {

const DepthPipelineOptions& Checked(const DepthPipelineOptions& options) {
  std::string why;
  if (!options.Check(&why)) throw InputError("depth options: " + why);
  return options;
}

// The options are checked before the map is prepared, which takes a while.
std::shared_ptr<const MapReprojector> PrepareMap(const MapBundle& map, const DepthPipelineOptions& options) {
  Checked(options);
  return std::make_shared<const MapReprojector>(map);
}

}  // namespace

DepthPipeline::DepthPipeline(const MapBundle& map, const DepthPipelineOptions& options)
    : DepthPipeline(PrepareMap(map, options), options) {}

DepthPipeline::DepthPipeline(std::shared_ptr<const MapReprojector> reprojector, const DepthPipelineOptions& options)
    : options_(Checked(options)), reprojector_(std::move(reprojector)) {
  if (!reprojector_) throw InputError("depth pipeline: no map (null MapReprojector)");
  const MapBundle& map = reprojector_->map();
  completer_ = DepthCompleter::Create(options.completion);
  serialize_completion_ = options.completion.method == CompletionMethod::kNetwork;
  if (options.occluders.source == OccluderMaskSource::kDetector)
    detector_ = std::make_unique<PersonDetector>(options.detector);
  if (options.occluders.source == OccluderMaskSource::kLearned) {
    segmenter_ = PersonSegmenter::Load(options.segmenter);
    std::string second_path = options.second_opinion.model_path;
    if (second_path == "auto") {
      const fs::path shipped = DefaultSegmenterPath();
      std::error_code ec;
      const bool first_is_shipped = fs::equivalent(segmenter_->model_path(), shipped, ec);
      second_path = first_is_shipped || ec ? "" : shipped.string();
    }
    if (!second_path.empty() && second_path != "none") {
      PersonSegmenterOptions second;
      second.model_path = second_path;
      second_segmenter_ = PersonSegmenter::Load(second);
    }
  }
  ceiling_plane_in_world_ = map.ceiling_in_world;
  floor_plane_in_world_ = map.floor_in_world;
  floor_source_ = "map";
  if (!floor_plane_in_world_) {
    // A map made before the manifest recorded its floor: the same estimate as dnd
    // map's, up from the map's cameras.
    std::vector<Eigen::Vector3d> points;
    points.reserve(map.points.size() + map.dense.size());
    for (const auto& p : map.points) points.push_back(p.point_in_world.cast<double>());
    for (const auto& p : map.dense) points.push_back(p.point_in_world.cast<double>());
    std::vector<Rigid3d> cam_from_world;
    for (const MapImage& image : map.images) cam_from_world.push_back(image.cam_from_world);
    const std::optional<Eigen::Vector3d> up = CameraUpDirection(cam_from_world);
    const std::optional<FloorPlane> estimated = up ? EstimateFloorPlane(points, *up) : std::nullopt;
    if (estimated) floor_plane_in_world_ = estimated->plane;
    floor_source_ = estimated ? "estimated" : "none";
  }
  if (options.floor_bound && floor_plane_in_world_)
    floor_support_ = reprojector_->FloorSupportFor(*floor_plane_in_world_, options.floor_support);
}

DepthPipeline::~DepthPipeline() = default;

DepthFrame DepthPipeline::Run(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                              const cv::Mat& given_mask) const {
  return Run(image, camera, cam_from_world, given_mask, options_.prior_budget);
}

DepthFrame DepthPipeline::Run(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                              const cv::Mat& given_mask, const PriorBudget& budget) const {
  return Run(image, camera, cam_from_world, FindOccluders(image, given_mask), budget);
}

OccluderMasks DepthPipeline::FindOccluders(const cv::Mat& image, const cv::Mat& given_mask) const {
  if (image.type() != CV_8UC3) throw InputError("depth pipeline: image is not CV_8UC3");
  Timer timer;
  OccluderMasks masks;
  if (options_.occluders.source == OccluderMaskSource::kGt) {
    masks.mask = given_mask;
  } else if (options_.occluders.source == OccluderMaskSource::kDetector) {
    const std::vector<PersonBox> boxes = detector_->Detect(image);
    masks.detections = static_cast<int>(boxes.size());
    masks.mask = BoxesToInstanceMask(boxes, image.size());
  } else if (options_.occluders.source == OccluderMaskSource::kLearned) {
    const PersonProbabilities people = segmenter_->Predict(image);
    masks.mask = InstancesFromProbabilities(people, segmenter_->options());
    masks.head_width = people.head_width;
    masks.probability = people.person;
    if (second_segmenter_ && !options_.second_opinion.only_when_decidable) {
      masks.second = second_segmenter_->Predict(image);
      masks.second_instances = InstancesFromProbabilities(masks.second, second_segmenter_->options());
    }
  }
  masks.ms = timer.ElapsedMs();
  return masks;
}

DepthFrame DepthPipeline::Run(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                              const OccluderMasks& masks, const PriorBudget& budget) const {
  if (image.type() != CV_8UC3 || image.cols != camera.width || image.rows != camera.height)
    throw InputError("depth pipeline: image is not CV_8UC3 of the camera's size (" +
                     std::to_string(camera.width) + "x" + std::to_string(camera.height) + ")");
  DepthFrame frame;
  Timer timer;
  frame.prior = reprojector_->Reproject(camera, cam_from_world, options_.reproject);
  // Thinned before the occluder filter, so that the filter sees the budgeted prior.
  SubsamplePrior(&frame.prior, budget.max_points, budget.seed);
  frame.reproject_ms = timer.ElapsedMs();

  timer.Restart();
  frame.detections = masks.detections;
  cv::Mat inconsistent;  // the second opinion's appearance test, which the occluder filter reuses
  const OccluderMasks people =
      second_segmenter_ ? WithSecondOpinion(frame.prior, image, masks, &frame.second_opinion, &inconsistent) : masks;
  CompletionInput input = PrepareCompletionInput(image, camera, cam_from_world, frame.prior, people, options_.occluders,
                                                 options_.completion.people, &frame.filtered, inconsistent);
  input.floor_plane_in_world = floor_plane_in_world_;
  frame.filter_ms = masks.ms + timer.ElapsedMs();

  timer.Restart();
  if (serialize_completion_) {
    std::lock_guard<std::mutex> lock(completion_mutex_);
    frame.depth = completer_->Complete(input, &frame.people);
  } else {
    frame.depth = completer_->Complete(input, &frame.people);
  }
  const bool ceiling = options_.ceiling_bound && ceiling_plane_in_world_;
  const bool floor = floor_support_ && floor_support_->NumCells() > 0;
  const cv::Mat rays = (ceiling || floor) && camera.HasDistortion() ? reprojector_->PixelRays(camera) : cv::Mat();
  if (ceiling)
    frame.ceiling_lowered_pixels =
        ClampDepthBelowCeiling(camera, cam_from_world, *ceiling_plane_in_world_, &frame.depth, rays);
  if (floor)
    frame.floor_lowered_pixels = ClampDepthAboveFloor(camera, cam_from_world, *floor_support_, &frame.depth, rays);
  frame.complete_ms = timer.ElapsedMs();
  return frame;
}

const FloorSupport& DepthPipeline::floor_support() const {
  static const FloorSupport kNone;
  return floor_support_ ? *floor_support_ : kNone;
}

OccluderMasks DepthPipeline::WithSecondOpinion(const SparsePrior& prior, const cv::Mat& image,
                                               const OccluderMasks& masks, SecondOpinionStats* stats,
                                               cv::Mat* inconsistent) const {
  OccluderMasks out = masks;
  *inconsistent = AppearanceInconsistency(prior, image, options_.occluders.appearance);
  stats->outside_share = InconsistentShareOutside(prior, *inconsistent, masks.mask);
  if (out.second_instances.empty()) {
    if (!SecondOpinionCanConfirm(stats->outside_share, options_.second_opinion)) return masks;
    out.second = second_segmenter_->Predict(image);
    out.second_instances = InstancesFromProbabilities(out.second, second_segmenter_->options());
  }
  stats->asked = true;
  out.mask = masks.mask.empty() ? cv::Mat(image.size(), CV_16U, cv::Scalar(0)) : masks.mask.clone();
  if (out.mask.type() != CV_16UC1) throw InputError("depth pipeline: learned masks must be CV_16U instances");
  out.probability = masks.probability.empty() ? cv::Mat(image.size(), CV_32F, cv::Scalar(0)) : masks.probability.clone();
  out.head_width = masks.head_width.clone();
  AddConfirmedPeople(prior, *inconsistent, stats->outside_share, out.second, out.second_instances,
                     options_.second_opinion, &out.mask, &out.probability, &out.head_width, stats);
  return out;
}

CompletionInput PrepareCompletionInput(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                                       const SparsePrior& prior, const OccluderMasks& people,
                                       const OccluderFilterOptions& occluders, const PeopleOptions& options,
                                       OccluderFilterResult* filtered, const cv::Mat& inconsistent) {
  *filtered = FilterOccluders(prior, image, people.mask, occluders, people.probability, options, inconsistent);
  CompletionInput input;
  input.image = image;
  input.sparse_depth = filtered->depth;
  input.person_mask = filtered->person_mask;
  input.person_head_width = people.head_width;
  if (!filtered->person_mask.empty()) {
    input.occluded_depth = prior.depth.clone();
    input.occluded_depth.setTo(0, filtered->removed == 0);
  }
  input.camera = camera;
  input.cam_from_world = cam_from_world;
  return input;
}

int SubsamplePrior(SparsePrior* prior, int max_points, uint64_t seed) {
  if (max_points <= 0 || prior->depth.empty()) return prior->num_points;
  // Group pixels by map point; a dense-cloud pixel is its own point. `order` is in
  // pixel order (not hash order), so the same seed gives the same subset.
  std::unordered_map<int64_t, std::vector<int>> pixels_of;
  std::vector<int64_t> order;
  const int n = prior->depth.rows * prior->depth.cols;
  for (int i = 0; i < n; ++i) {
    if (prior->depth.at<float>(i) <= 0) continue;
    const int id = prior->point_id.empty() ? -2 : prior->point_id.at<int32_t>(i);
    const int64_t key = id >= 0 ? id : -1 - static_cast<int64_t>(i);
    auto& list = pixels_of[key];
    if (list.empty()) order.push_back(key);
    list.push_back(i);
  }
  if (static_cast<int>(order.size()) <= max_points) return prior->num_points = static_cast<int>(order.size());
  std::mt19937_64 rng(seed);
  // Fisher-Yates on raw draws: std::shuffle's use of the engine is implementation-defined.
  for (size_t k = order.size() - 1; k > 0; --k) std::swap(order[k], order[rng() % (k + 1)]);
  for (size_t k = max_points; k < order.size(); ++k) {
    for (int i : pixels_of[order[k]]) {
      prior->depth.at<float>(i) = 0;
      if (!prior->mask.empty()) prior->mask.at<uint8_t>(i) = 0;
      if (!prior->point_id.empty()) prior->point_id.at<int32_t>(i) = -1;
    }
  }
  return prior->num_points = max_points;
}

}  // namespace dnd
