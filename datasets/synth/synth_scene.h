#pragma once
// Everything a synthetic dataset is made of, built deterministically from the
// resolved options: the hall, the crowd, the camera and the runs. The generator,
// the tests and the benchmark share it, so a test can rebuild the exact people of
// any frame.
#include <vector>

#include "core/camera.h"
#include "datasets/synth/camera_runs.h"
#include "datasets/synth/people.h"
#include "datasets/synth/venue.h"
#include "datasets/synth_venue.h"

namespace dnd::synth {

struct SynthScene {
  SynthOptions options;  // resolved
  Venue venue;
  std::vector<PersonSpec> crowd;
  Camera camera;
  std::vector<CameraFrame> mapping, query;
  std::vector<std::vector<CameraFrame>> train;
};

// `options` must be resolved (SynthOptions::Resolved()) and pass Check().
SynthScene BuildSynthScene(const SynthOptions& options);

// The people posed at `time_s`: the first `active` of the crowd, minus anyone
// within 0.6 m (horizontally) of `camera_center` (they would enclose the camera).
std::vector<PersonState> PeopleAt(const SynthScene& scene, double time_s, int active,
                                  const Eigen::Vector3d& camera_center);

}  // namespace dnd::synth
