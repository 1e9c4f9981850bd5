#pragma once
// The static part of the synthetic venue: a station / mall-like hall made of
// axis-aligned rectangles (floor, ceiling, wall sections) and axis-aligned boxes
// (pillars, benches, kiosks, turnstiles, a raised platform with steps), each with
// a procedural material and optional decals (posters, signs). World frame: z up,
// the main floor is z = 0, metres; the hall spans [0, size.x] x [0, size.y] x
// [0, size.z]. Being analytic, the geometry is also written to scene.json so that
// tests can compute true surfaces independently of the renderer.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

namespace dnd::synth {

enum class Material : uint8_t {
  kFloorTiles,
  kCeiling,
  kPlainWall,  // low texture on purpose: completion must cope with such walls
  kPanelWall,
  kStoneWall,
  kShopFront,
  kPillar,
  kWood,
  kMetal,
  kKiosk,
  kConcrete,
  kStep,
};
const char* MaterialName(Material material);

// A rectangle of texture drawn on a face (kind: 0 = poster, 1 = sign, 2 = lamp).
struct Decal {
  int axis = 0;                           // face normal axis
  int sign = 1;                           // +1: face looking along +axis; -1: along -axis
  double u0 = 0, v0 = 0, u1 = 0, v1 = 0;  // extents in the face's (u, v) axes, metres
  int kind = 0;
  uint32_t seed = 0;
};

// Points p with p[axis] == value and min <= p <= max on the two other axes.
struct StaticRect {
  std::string name;
  int axis = 2;
  double value = 0.0;
  Eigen::Vector3d min = Eigen::Vector3d::Zero(), max = Eigen::Vector3d::Zero();
  Material material = Material::kPlainWall;
  uint32_t seed = 0;
  std::vector<Decal> decals;
};

struct StaticBox {
  std::string name;
  Eigen::Vector3d min = Eigen::Vector3d::Zero(), max = Eigen::Vector3d::Zero();
  Material material = Material::kConcrete;
  uint32_t seed = 0;
  std::vector<Decal> decals;
};

struct Light {
  Eigen::Vector3d position = Eigen::Vector3d::Zero();
  double intensity = 1.0;
};

// The texture axes (u, v) of a face with normal along `axis`: x-normal -> (y, z),
// y-normal -> (x, z), z-normal -> (x, y).
inline void FaceUvAxes(int axis, int* u_axis, int* v_axis) {
  *u_axis = axis == 0 ? 1 : 0;
  *v_axis = axis == 2 ? 1 : 2;
}

struct VenueParams {
  double length = 16.0;  // hall extent along x, metres
  double width = 10.0;   // along y
  double height = 4.5;   // ceiling height
};

struct Venue {
  Eigen::Vector3d size = Eigen::Vector3d::Zero();
  std::vector<StaticRect> rects;
  std::vector<StaticBox> boxes;
  std::vector<Light> lights;
  // Ground footprints of everything that stands on the floor (people and cameras
  // keep clear of them), and the area on the main floor where people may walk.
  std::vector<Eigen::AlignedBox2d> obstacles;
  Eigen::AlignedBox2d walkable;
  // The loop the mapping robot drives (a rectangle kept free of obstacles).
  Eigen::AlignedBox2d mapping_loop;

  // True when a disc of radius `clearance` at p is inside `walkable` and clear of obstacles.
  bool IsFree(const Eigen::Vector2d& p, double clearance) const;
  bool SegmentFree(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double clearance) const;
  // Height of the top surface under (x, y): 0 on the main floor, higher on the platform/steps.
  double FloorHeightAt(double x, double y) const;
};

// Builds the hall deterministically from the seed (layout jitter, textures, decals).
Venue BuildVenue(const VenueParams& params, uint64_t seed);

}  // namespace dnd::synth
