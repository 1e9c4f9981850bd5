#pragma once
// The per-frame depth pipeline that `dnd depth`, `dnd query`, the server and the
// demo share: project the map at a pose (sparse prior), remove occluded points,
// complete to dense metric depth. One object holds the map reference, the
// completion method and the optional person detector, so a service loads them
// once and calls Run() per frame.
#include <memory>
#include <mutex>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "depth/completion.h"
#include "depth/occluder_filter.h"
#include "depth/person_detector.h"
#include "depth/reproject_map.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct DepthPipelineOptions {
  ReprojectOptions reproject;
  OccluderFilterOptions occluders;      // source kDetector needs detector.model_dir
  PersonDetectorOptions detector;
  CompletionOptions completion;
  bool Check(std::string* why) const;
};

struct DepthFrame {
  SparsePrior prior;               // the map as projected (before occluder removal)
  OccluderFilterResult filtered;   // prior without occluded points, occluder mask
  cv::Mat depth;                   // CV_32F metres from the completion method
  int detections = 0;              // person boxes (detector source only)
  double reproject_ms = 0, filter_ms = 0, complete_ms = 0;
  // {"prior_points", "prior_pixels", "removed_pixels", "detections", "timing_ms": {...}}
  nlohmann::json Summary() const;
};

class DepthPipeline {
 public:
  // Keeps a reference to `map`, which must outlive the pipeline. Creates the
  // completer (loading the model for kNetwork) and the detector; throws InputError
  // for invalid options or a model that cannot be loaded. The floor plane is taken
  // from the map's info ("floor_plane"), else estimated from its points, else z = 0.
  DepthPipeline(const MapBundle& map, const DepthPipelineOptions& options);
  ~DepthPipeline();

  // `image`: CV_8UC3 BGR of the camera's size. `given_mask`: the GT person mask
  // (CV_16U or CV_8U) for occluder source kGt, ignored otherwise. Safe to call
  // from several threads. Throws InputError on inconsistent input.
  DepthFrame Run(const cv::Mat& image, const Camera& camera, const Rigid3d& cam_from_world,
                 const cv::Mat& given_mask = {}) const;

  const Eigen::Vector4d& floor_plane_in_world() const { return floor_plane_in_world_; }
  const std::string& floor_source() const { return floor_source_; }  // "map", "estimated", "default"
  const DepthPipelineOptions& options() const { return options_; }

 private:
  const MapBundle& map_;
  DepthPipelineOptions options_;
  std::unique_ptr<DepthCompleter> completer_;
  std::unique_ptr<PersonDetector> detector_;
  Eigen::Vector4d floor_plane_in_world_;
  std::string floor_source_;
  bool serialize_completion_ = false;  // the network backend is not re-entrant
  mutable std::mutex completion_mutex_;
};

}  // namespace dnd
