#pragma once
// Procedural materials of the synthetic venue: albedo (linear RGB in [0, 1]) and
// emission of a surface point, band-limited to the pixel footprint. Textures are
// functions of world (static surfaces) or body-part (people) coordinates, so a
// static surface looks the same from every view, and clothing moves with its person.
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "datasets/synth/people.h"
#include "datasets/synth/venue.h"

namespace dnd::synth {

struct SurfaceColor {
  Eigen::Vector3d albedo = Eigen::Vector3d::Constant(0.5);
  double emission = 0.0;  // added after lighting (lamps)
};

// A hit on a static face: `axis`/`sign` name the face normal, `point` is on it,
// `box_min`/`box_max` are the primitive's extents (for edge details such as step
// nosings), `footprint` the pixel size on the surface in metres.
struct StaticHit {
  Material material = Material::kConcrete;
  uint32_t seed = 0;
  const std::vector<Decal>* decals = nullptr;
  int axis = 2;
  int sign = 1;
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero(), box_max = Eigen::Vector3d::Zero();
  double footprint = 0.01;
};
SurfaceColor ShadeStatic(const StaticHit& hit);

// Albedo of a body part at a point given in the part's local frame (x forward,
// y left, z up relative to the part's anchor), for the person's clothing seed.
Eigen::Vector3d ShadePerson(uint32_t person_seed, Clothing clothing, const Eigen::Vector3d& local_point,
                            double footprint);

}  // namespace dnd::synth
