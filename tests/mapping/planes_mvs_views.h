#pragma once
// The synthetic planes scene (tests/fusion/synthetic_planes.h) as MVS input: each
// rendered view with a depth range (by default 1-8 m, which the scene spans). Shared by the MVS
// tests and bench/mvs_bench.
#include <string>
#include <vector>

#include "mapping/mvs.h"
#include "tests/fusion/synthetic_planes.h"

namespace dnd::test {

inline std::vector<MvsView> ToMvsViews(const std::vector<SynthView>& synth, double min_depth = 1.0,
                                       double max_depth = 8.0) {
  std::vector<MvsView> views;
  for (size_t i = 0; i < synth.size(); ++i) {
    MvsView v;
    v.name = "view" + std::to_string(i);
    v.image = synth[i].image;
    v.camera = synth[i].camera;
    v.cam_from_world = synth[i].cam_from_world;
    v.min_depth = min_depth;
    v.max_depth = max_depth;
    views.push_back(v);
  }
  return views;
}

}  // namespace dnd::test
