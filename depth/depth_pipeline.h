#pragma once
// The per-frame depth pipeline that `dnd depth`, `dnd query`, the server, the demo
// and the robustness studies share: project the map at a pose (sparse prior),
// optionally thin it to a point budget, remove occluded points, complete to dense
// metric depth. One object holds the map reference, the
// completion method and the optional person detector or segmenter, so a service loads them
// once and calls Run() per frame.
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "depth/completion.h"
#include "depth/people/occluder_filter.h"
#include "depth/people/person_detector.h"
#include "depth/people/person_segmenter.h"
#include "depth/people/second_opinion.h"
#include "depth/reproject_map.h"
#include "depth/venue_bounds.h"
#include "mapping/map_bundle.h"

namespace dnd {

// The sparse-point-budget study (paper Fig. 6a): the projected prior is uniformly
// subsampled to `max_points` distinct map points before the occluder filter.
struct PriorBudget {
  int max_points = 0;  // > 0: keep at most this many map points; 0 = keep all
  uint64_t seed = 0;   // of the subset
};

struct DepthPipelineOptions {
  ReprojectOptions reproject;
  PriorBudget prior_budget;             // default: every projected point
  // The learned segmenter by default (docs/depth_baselines.md compares the sources);
  // source kDetector needs detector.model_dir. Its learned masks' verification and
  // growth are completion.people's (PeopleOptions), the painting's too.
  OccluderFilterOptions occluders{OccluderMaskSource::kLearned};
  PersonDetectorOptions detector;
  PersonSegmenterOptions segmenter;     // for source kLearned (empty model_path = shipped)
  // For source kLearned: a second segmenter whose people join the first's where the
  // map confirms them (depth/people/second_opinion.h): "auto" (the shipped one beside any
  // other first segmenter), "none", or a .pt.
  SecondOpinionOptions second_opinion;
  CompletionOptions completion;
  // Lower the completed depth to the map's ceiling plane where a pixel's ray meets
  // it first (depth/venue_bounds.h); maps without a ceiling are unaffected.
  // (Tiny seeds 7 / 1 / 3 / 4 / 5 / 2 / 6 / 8, dnd query, F+B 0.094 / 0.122 / 0.071 /
  // 0.086 / 0.147 / 0.093 / 0.093 / 0.112 -> 0.091 / 0.105 / 0.070 / 0.082 / 0.130 /
  // 0.083 / 0.084 / 0.102; F within 0.001.)
  bool ceiling_bound = true;
  // The same at the map's floor plane, over the cells where the map shows the floor
  // (depth/venue_bounds.h FloorSupport; the tracks beside a platform are not floor).
  bool floor_bound = true;
  FloorSupportOptions floor_support;
  bool Check(std::string* why) const;
};

// Person masks for the occluder filter, from the configured source. They depend on
// the image alone, not on the pose, so a caller may find them while the frame is
// still being localised (QueryPipeline does).
struct OccluderMasks {
  cv::Mat mask;        // CV_16U instances or CV_8U (> 0 = person); empty = none
  cv::Mat head_width;  // CV_32F pixels, learned source with a scale output only
  cv::Mat probability; // CV_32F person probability, learned source only (mask growth)
  // The second opinion's people (DepthPipelineOptions::second_opinion), learned
  // source only; empty without one. Run admits those the map confirms.
  PersonProbabilities second;
  cv::Mat second_instances;  // CV_16U
  int detections = 0;  // person boxes (detector source only)
  double ms = 0;       // time taken to find them
};

struct DepthFrame {
  SparsePrior prior;               // the map as projected, within the point budget
                                   // (before occluder removal)
  OccluderFilterResult filtered;   // prior without occluded points, occluder mask
  cv::Mat depth;                   // CV_32F metres from the completion method (within the ceiling bound)
  int detections = 0;              // person boxes (detector source only)
  int ceiling_lowered_pixels = 0;  // pixels the ceiling bound lowered
  int floor_lowered_pixels = 0;    // pixels the floor bound lowered
  std::vector<PersonDepth> people;  // how each occluder instance got its depth (painting methods)
  SecondOpinionStats second_opinion;  // what the second segmenter proposed and the map confirmed
  double reproject_ms = 0, filter_ms = 0, complete_ms = 0;
  // {"prior_points", "prior_pixels", "removed_pixels", "detections", "ceiling_lowered_pixels",
  //  "floor_lowered_pixels",
  //  "people": [PersonDepthJson...], "second_opinion": {"asked", "outside_share", "proposals",
  //  "confirmed", "added_pixels"}, "timing_ms": {...}}
  nlohmann::json Summary() const;
};

// {"instance", "pixels", "depth_m", "source"}.
nlohmann::json PersonDepthJson(const PersonDepth& person);

class DepthPipeline {
 public:
  // Keeps a reference to `map`, which must outlive the pipeline and not change
  // while it is used, and prepares it for reprojection (a MapReprojector: its dense
  // block index and visibility model, built here). Creates the
  // completer (loading the model for kNetwork) and the detector; throws InputError
  // for invalid options or a model that cannot be loaded. The floor plane is taken
  // from the map (MapBundle::floor_in_world), else estimated from its points with the up
  // of its cameras (mapping/floor_plane.h), else none (the ground-contact model then
  // estimates one per frame from the prior); the ceiling from the map
  // (MapBundle::ceiling_in_world) only.
  DepthPipeline(const MapBundle& map, const DepthPipelineOptions& options);
  // The same over a map already prepared (reprojector->map()), shared with the other
  // pipelines of that map (a pool of them serving one map builds its derived data
  // once). Throws InputError when `reprojector` is null.
  DepthPipeline(std::shared_ptr<const MapReprojector> reprojector, const DepthPipelineOptions& options);
  ~DepthPipeline();

  // `image`: CV_8UC3 BGR of the camera's size. `given_mask`: the GT person mask
  // (CV_16U or CV_8U) for occluder source kGt, ignored otherwise. Safe to call
  // from several threads. Throws InputError on inconsistent input.
  DepthFrame Run(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                 const cv::Mat& given_mask = {}) const;
  // The same with `budget` in place of options().prior_budget (max_points <= 0 keeps
  // all), for studies that draw a subset per frame, each with its own seed.
  DepthFrame Run(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                 const cv::Mat& given_mask, const PriorBudget& budget) const;
  // The two halves of Run: the person masks (the image alone; `given_mask` as in
  // Run), then everything that needs the pose. Run(a, b, c, m, budget) is
  // Run(a, b, c, FindOccluders(a, m), budget); frame.filter_ms includes masks.ms.
  OccluderMasks FindOccluders(const cv::Mat& image, const cv::Mat& given_mask = {}) const;
  DepthFrame Run(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                 const OccluderMasks& masks, const PriorBudget& budget) const;

  const std::optional<Plane3d>& floor_plane_in_world() const { return floor_plane_in_world_; }
  const std::string& floor_source() const { return floor_source_; }  // "map", "estimated", "none"
  // The map's ceiling (normal pointing down), if it has one.
  const std::optional<Plane3d>& ceiling_plane_in_world() const { return ceiling_plane_in_world_; }
  // Where the floor bound holds (no cell without a floor plane or with floor_bound off).
  const FloorSupport& floor_support() const;
  const DepthPipelineOptions& options() const { return options_; }

 private:
  // `masks` with masks.second's people that the map confirms at this prior (deep
  // copies; `masks` itself is left as it is).
  // `inconsistent` gets the appearance test of `prior` made for it, for the occluder
  // filter to reuse.
  OccluderMasks WithSecondOpinion(const SparsePrior& prior, const cv::Mat& image, const OccluderMasks& masks,
                                  SecondOpinionStats* stats, cv::Mat* inconsistent) const;

  DepthPipelineOptions options_;
  std::shared_ptr<const MapReprojector> reprojector_;  // holds the map; never null
  std::unique_ptr<DepthCompleter> completer_;
  std::unique_ptr<PersonDetector> detector_;
  std::unique_ptr<PersonSegmenter> segmenter_;
  std::unique_ptr<PersonSegmenter> second_segmenter_;
  std::optional<Plane3d> floor_plane_in_world_;
  std::string floor_source_;
  std::optional<Plane3d> ceiling_plane_in_world_;
  // The reprojector's, shared with the other pipelines of the map; null: no floor bound.
  std::shared_ptr<const FloorSupport> floor_support_;
  bool serialize_completion_ = false;  // the network backend is not re-entrant
  mutable std::mutex completion_mutex_;
};

// A completion method's input for one frame from the map's prior and the people
// found in the image: the occluder filter's result goes to `filtered`; the input gets
// the filtered prior, the occluder instances, the people's head widths and the map
// behind them (the prior points the filter removed), with the camera and pose (the
// floor is the caller's). DepthPipeline::Run and the network's training data
// (depth/network/train_data.h) both make their inputs here. `occluders` and `people`
// configure the filter (`people`: PeopleOptions' verification and growth);
// `inconsistent`: the appearance test of `prior` when the caller made one
// (FilterOccluders). Throws InputError on inconsistent input.
CompletionInput PrepareCompletionInput(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                                       const SparsePrior& prior, const OccluderMasks& people,
                                       const OccluderFilterOptions& occluders, const PeopleOptions& options,
                                       OccluderFilterResult* filtered, const cv::Mat& inconsistent = {});

// Uniformly subsamples the points of a sparse prior to at most `max_points` distinct
// map points (all pixels of a kept point stay), seeded. Dense-cloud pixels
// (point id -2) count one point each. Returns the number of points kept.
int SubsamplePrior(SparsePrior* prior, int max_points, uint64_t seed);

}  // namespace dnd
