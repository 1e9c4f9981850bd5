#pragma once
// Dense metric depth from an RGB image and a sparse depth prior: the interface
// every method implements (the network and the classical baselines), so that
// `dnd depth`, `dnd query`, the server, the demo and the studies drive one object
// (STYLE.md §8). No libtorch type appears here.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/fs.h"
#include "core/plane3d.h"
#include "core/rigid3.h"
#include "depth/people/people_options.h"

namespace dnd {

enum class CompletionMethod { kNetwork, kPrior, kNearest, kIpBasic, kBilateral, kGroundContact };
std::string CompletionMethodToString(CompletionMethod method);   // "network", "prior", ...
CompletionMethod CompletionMethodFromString(const std::string& name);  // throws InputError

// Everything a method may use for one frame.
struct CompletionInput {
  cv::Mat image;          // CV_8UC3 BGR, camera resolution
  cv::Mat sparse_depth;   // CV_32F metres, 0 = no prior point (from MapReprojector::Reproject)
  cv::Mat person_mask;    // optional CV_16U instance mask or CV_8U (non-zero = person); may be empty
  // Optional CV_32F of the image's size: per person pixel, the head width in pixels
  // of the person it shows, from the person segmenter's scale output (empty = none).
  cv::Mat person_head_width;
  // Optional CV_32F of the image's size: the prior points that the occluder filter
  // removed (the map behind the person mask), 0 elsewhere.
  cv::Mat occluded_depth;
  Camera camera;
  Rigid3d cam_from_world;
  // The venue's floor, normal up (for ground-contact models); from the map
  // (mapping/floor_plane.h estimates it) — optional.
  std::optional<Plane3d> floor_plane_in_world;
};

struct CompletionOptions {
  CompletionMethod method = CompletionMethod::kNetwork;
  std::string model_path;    // network: .pt file (+ .json beside it); empty = shipped default
  // Who is a person and what depth a person gets (verification, mask growth,
  // contact, head, painting), for every method; the depth pipeline's occluder
  // filter reads its verification and growth.
  PeopleOptions people;
  // Network only: before people are painted, the prediction is fused with the metric
  // prior (fusion/prior_fusion.h, no scale step, 3 px spread): prior pixels that agree
  // with it within this relative difference pull it onto the map; 0 = no fusion.
  // (Tiny seeds 7 / 1 / 3 at GT poses, F+B 0.106 / 0.129 / 0.095 -> 0.100 / 0.124 /
  // 0.091, F 0.191 / 0.254 / 0.204 -> 0.193 / 0.263 / 0.208; 0.3 gives F+B 0.097 /
  // 0.121 / 0.090 but F 0.196 / 0.270 / 0.210.)
  double fuse_max_disagreement = 0.15;
  double min_depth = 0.1;    // metres
  double max_depth = 20.0;   // metres
  int threads = 0;           // 0 = library default
  bool Check(std::string* why) const;
};

// The shipped completion model: $DND_MODEL, else models/dnd_small.pt in the source
// tree or next to (or above) the executable.
fs::path DefaultModelPath();
// A map bundle's own completion model, fine-tuned by dnd map on its recording (the
// recording's sensor depth supervising the shipped model): <map>/completion_net.pt
// (+ .json). Query paths use it for that map when no model is given.
inline constexpr const char* kVenueModelFile = "completion_net.pt";
// <map_dir>/kVenueModelFile when it exists, else empty.
std::string VenueModelPath(const fs::path& map_dir);

// The depth one person of CompletionInput::person_mask was given, and why: what a
// user needs to see to trust (or doubt) the people in a depth map.
struct PersonDepth {
  int instance = 0;      // its value in the person mask (connected-component index for 8-bit masks)
  int pixels = 0;
  double depth_m = 0;    // z at the person's anchor (its ground contact or head); 0 = none painted
  // PersonDepthSourceToString: "contact" (feet on the floor), "learned head" / "head" (the
  // head's width), "contact (upper bound)", "background" (too small or no cue: left to the
  // completion) or "refuted" (the map it would hide lies in front of it: no person).
  std::string source;
};

class DepthCompleter {
 public:
  virtual ~DepthCompleter() = default;
  // Returns CV_32F metres, same size as input.image; dense methods fill every pixel
  // (kPrior returns the prior as it is). With `people`, it is set to how each person
  // of input.person_mask got its depth (empty for methods that paint no people).
  // Throws InputError on inconsistent input.
  cv::Mat Complete(const CompletionInput& input, std::vector<PersonDepth>* people = nullptr) {
    if (people) people->clear();
    return Run(input, people);
  }
  virtual std::string Name() const = 0;
  // Throws InputError when the model cannot be loaded.
  static std::unique_ptr<DepthCompleter> Create(const CompletionOptions& options);

 protected:
  // `people` (may be null) arrives empty.
  virtual cv::Mat Run(const CompletionInput& input, std::vector<PersonDepth>* people) = 0;
};

}  // namespace dnd
