#pragma once
// The per-frame product path (DESIGN.md §1.2): one object holds a loaded map bundle,
// the localiser and the depth completer, and answers "where is this camera and how
// far is every pixel" for one image:
//   localise -> MapReprojector (sparse prior) -> occluder filter -> complete.
// `dnd query`, `dnd serve`, `dnd demo` and the robustness study all drive it, so the
// numbers they report come from one code path.
//
// Thread safety: Query() and DepthAtPose() are const and may be called from many
// threads at once. The localiser is thread-safe by contract; the depth stage
// (depth/depth_pipeline.h) serialises the network inside one object, so a small
// pool of depth pipelines (created on first use) lets completions run in parallel.
#include <map>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/fs.h"
#include "core/rigid3.h"
#include "depth/completion.h"
#include "depth/depth_pipeline.h"
#include "depth/reproject_map.h"
#include "localize/localizer.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct QueryPipelineOptions {
  LocalizerOptions localizer;
  // Prior, occluder filter (the learned segmenter by default; gt uses the mask given
  // to DepthAtPose) and completion method/model: depth/depth_pipeline.h.
  DepthPipelineOptions depth;
  int parallel_completions = 2;  // depth pipelines kept for concurrent queries (>= 1)
  // At load: build every depth pipeline of the pool and run one grey frame per map
  // camera through the localiser and each of them, so that the first requests do
  // not pay for loading models, the map's visibility index and the libraries'
  // first-call allocations (`dnd serve` turns it on; a one-shot `dnd query` does not
  // need it).
  bool warm_up = false;
  // Query() with depth finds the person masks (they need the image alone) on a side
  // thread while the caller localises, so the segmenter is off the critical path.
  // The answer is the same either way; off runs the stages one after the other.
  bool overlap_occluders = true;
  // A map built from images alone (manifest "source": "sfm") has no venue segmenter:
  // dnd map trains one only from a depth test's mover masks. There the shipped
  // segmenter's people are kept only where the map's colours disagree with the
  // image over at least this share of their prior pixels
  // (PersonVerificationOptions::min_inconsistent; WithVenueModels applies it when the
  // segmenter is the shipped one): it marks furniture in real rooms. TUM fr1 dev's
  // image-only map F+B 0.2275 -> 0.2033, the Bonn crowd's 0.3071 -> 0.2998; tiny
  // seeds 1 / 7 / 11 +0.001 each (docs/mapping.md, "False people on image-only maps").
  // Negative: off (a caller's own --verify-masks).
  double image_only_verify_masks = 0.1;
  bool Check(std::string* why) const;
};

struct QueryResult {
  LocalizationResult localization;  // for DepthAtPose: registered, the given pose
  int prior_points = 0;             // distinct map points in the projected prior
  int removed_pixels = 0;           // prior pixels the occluder filter removed
  cv::Mat prior;                    // CV_32F metres after the occluder filter, 0 = none;
                                    // empty when no depth was made
  cv::Mat occluder_mask;            // CV_16U occluder instances found (may be empty)
  cv::Mat depth;                    // CV_32F metres; empty unless depth was asked and registered
  std::vector<PersonDepth> people;  // how each person found got its depth (with depth only)
  int ceiling_lowered_pixels = 0;   // pixels the map's ceiling bound lowered
  int floor_lowered_pixels = 0;     // pixels the map's floor bound lowered
  // Milliseconds per stage: the localiser's own stages prefixed "localize.", then
  // "localize", "reproject", "occluders" (masks + filter; with overlap_occluders the
  // masks were found during "localize"), "occluders.masks", "complete", "total".
  std::map<std::string, double> timing_ms;

  bool registered() const { return localization.registered; }
  // {"registered", "reason", "pose": {"qw","qx","qy","qz","tx","ty","tz"} | null,
  //  "inliers", "matches", "inlier_ratio", "reprojection_error_px", "prior_points",
  //  "removed_pixels", "ceiling_lowered_pixels", "floor_lowered_pixels", "people": [{"instance", "pixels", "depth_m",
  //  "source"}...], "timing_ms": {...}} (no depth; the service adds it).
  nlohmann::json ToJson() const;
};

class QueryPipeline {
 public:
  virtual ~QueryPipeline() = default;

  // Localises `image` (8-bit BGR at the camera's resolution) and, when `want_depth`
  // and registered, returns the dense metric depth. An unlocalisable frame is a
  // result with registered = false and a reason. Throws InputError on an empty image
  // or one whose size differs from the camera.
  virtual QueryResult Query(const cv::Mat& image, const Camera& camera, bool want_depth) const = 0;

  // Prior and completion at a given pose (no localisation): the studies' path at GT or
  // perturbed poses. `person_mask` (optional, CV_16U/CV_8U, > 0 = person) feeds the
  // occluder filter. `max_prior_points` > 0 keeps a uniform random subset of the
  // prior's points (seeded by `seed`), for the point-budget study; 0 uses
  // options.depth.prior_budget, as Query() does (default: all points).
  virtual QueryResult DepthAtPose(const cv::Mat& image, const Camera& camera,
                                  const Rigid3d& cam_from_world, const cv::Mat& person_mask,
                                  int max_prior_points = 0, uint64_t seed = 0) const = 0;

  // Cameras known to the map (sensor id -> intrinsics).
  virtual std::map<std::string, Camera> Cameras() const = 0;
  // {"points", "dense_points", "images", "method", "model", "occluders", "segmenter",
  // "floor", "localizer": {"seed", "max_features", "query_first_octave", "min_inliers",
  // "min_tentative_inliers", "max_error_px", "top_k", "min_confidence", "rival",
  // "rival_slide_m", "doubled_octave_retry"}} for health answers, run logs and reports.
  virtual nlohmann::json Describe() const = 0;

  // Builds the localiser and the first completer (so a bad model fails here, not on
  // the first request). Throws InputError for bad options, a map without a retrieval
  // index, or a model that cannot be loaded.
  static std::unique_ptr<QueryPipeline> Create(std::shared_ptr<const MapBundle> map,
                                               const QueryPipelineOptions& options);
  // The same over a map already prepared for reprojection, shared with other users of
  // it (the demo's baselines), so that the map's derived data is built once.
  // `reprojector` must have been built over `*map`; throws InputError when it is null
  // or over another map.
  static std::unique_ptr<QueryPipeline> Create(std::shared_ptr<const MapBundle> map,
                                               std::shared_ptr<const MapReprojector> reprojector,
                                               const QueryPipelineOptions& options);
  // Loads the bundle at `map_dir` (MapBundle::Load) and calls Create with
  // WithVenueModels(options, map, map_dir).
  static std::unique_ptr<QueryPipeline> Load(const fs::path& map_dir,
                                             const QueryPipelineOptions& options);
};

// `options` with the map's own segmenter and completion model (trained on its venue
// by dnd map, MAP/person_segmenter.pt and MAP/completion_net.pt) where none is given,
// and on a map from images alone with the shipped segmenter, image_only_verify_masks
// (above) as the masks' verification.
QueryPipelineOptions WithVenueModels(QueryPipelineOptions options, const MapBundle& map, const fs::path& map_dir);
// Its depth pipeline's part, for `dnd depth` (depth at given poses): the same models and,
// with image_only_verify_masks >= 0, the same verification on maps from images alone.
DepthPipelineOptions WithVenueModels(DepthPipelineOptions options, const MapBundle& map, const fs::path& map_dir,
                                     double image_only_verify_masks);

}  // namespace dnd
