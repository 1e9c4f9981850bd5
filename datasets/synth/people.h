#pragma once
// Pedestrians of the synthetic venue: articulated figures (feet, shins, thighs,
// pelvis, torso, neck, head, upper arms, forearms, hands) made of capsules,
// spheres and yaw-oriented boxes, walking with a sinusoidal gait along
// obstacle-free polylines on the main floor (z = 0), back and forth. The body is
// a pure function of (person, time), so every frame and every test can rebuild it.
// The pelvis bobs so that the lower foot always rests on the floor: the lowest
// point of the body is exactly z = 0 at every time.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <vector>

#include "datasets/synth/venue.h"

namespace dnd::synth {

enum class BodyShape : uint8_t { kCapsule, kSphere, kBox };
// What a part is dressed in (selects the texture).
enum class Clothing : uint8_t { kSkin, kShirt, kTrousers, kShoes, kHair };

struct BodyPart {
  BodyShape shape = BodyShape::kCapsule;
  Clothing clothing = Clothing::kShirt;
  // Capsule: segment a-b with radius. Sphere: centre a, radius. Box: centre a,
  // half extents b in the person's frame (x forward, y left, z up), yawed by the heading.
  Eigen::Vector3d a = Eigen::Vector3d::Zero(), b = Eigen::Vector3d::Zero();
  double radius = 0.0;
};

struct PersonSpec {
  int id = 1;                         // instance id written to masks (>= 1)
  double height = 1.75;               // metres, top of head
  double girth = 1.0;                 // width scale of the body
  double speed = 1.2;                 // m/s along the path (0 = standing)
  double stride = 1.4;                // metres per gait cycle (two steps)
  double phase0 = 0.0;                // start offset along the path, metres
  double idle_heading = 0;            // heading of a standing person, radians
  uint32_t seed = 0;                  // clothing colours and patterns
  std::vector<Eigen::Vector2d> path;  // polyline walked forth and back (>= 2 points)
  double path_length = 0.0;
};

struct PersonState {
  int id = 1;
  uint32_t seed = 0;                                   // the spec's clothing seed
  Eigen::Vector2d position = Eigen::Vector2d::Zero();  // floor point under the pelvis
  double heading = 0.0;                                // radians, direction of travel (0 = +x, pi/2 = +y)
  double height = 1.75;
  double gait_phase = 0.0;  // radians
  double cos_heading = 1.0, sin_heading = 0.0;
  std::vector<BodyPart> parts;
  Eigen::AlignedBox3d bounds;  // conservative box around all parts
};

// Pose of a person at a time (seconds): position, heading and all body parts.
PersonState PersonAt(const PersonSpec& spec, double time_s);

// `count` pedestrians with ids 1..count, heights uniform in [1.5, 1.95] m, about
// 15 % of them standing still, their paths obstacle-free on the main floor.
std::vector<PersonSpec> MakeCrowd(const Venue& venue, int count, uint64_t seed);

}  // namespace dnd::synth
