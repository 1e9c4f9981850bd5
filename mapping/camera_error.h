#pragma once
// How far a map's database cameras are from a reference trajectory (the mapping
// kapture's GT), for `--poses unknown` maps (issue "Mapping": camera centres within
// 2 cm of GT after the alignment). The bundle is metric already, so the errors are
// measured as stored; the rms after a further best similarity (Umeyama over all
// registered centres) is reported beside them, to tell a global offset from a bend.
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "datasets/kapture.h"
#include "mapping/map_bundle.h"

namespace dnd {

struct MapCameraError {
  std::string name;
  int capture_index = -1;     // position in the reference's capture order
  bool position_prior = false;  // the build used this camera's known position as a prior
  double centre_error_m = 0.0;
  double rotation_error_deg = 0.0;
};

struct MapCameraErrorSummary {
  int count = 0;
  double max_centre_m = 0.0, rms_centre_m = 0.0, max_rotation_deg = 0.0;
  nlohmann::json ToJson() const;
};

struct MapCameraEvaluation {
  int reference_images = 0;  // images of the reference with a pose
  std::vector<MapCameraError> cameras;  // map images found in the reference, capture order
  MapCameraErrorSummary all, with_prior, without_prior;
  double rms_after_similarity_m = 0.0;  // all cameras, after a further Umeyama fit
  nlohmann::json ToJson() const;
  std::string Summary() const;
};

// `prior_stride`: the map build's MapBuildOptions::prior_ba.prior_stride (images whose
// 1-based capture index is a multiple of it had a prior; 0 = none had one). Throws
// InputError when no map image is in the reference.
MapCameraEvaluation EvaluateMapCameras(const MapBundle& map, const Kapture& reference, int prior_stride);

}  // namespace dnd
