#include "datasets/synth/venue.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "datasets/synth/noise.h"

namespace dnd::synth {
namespace {

constexpr double kStepRise = 0.2;  // metres per step of the level change
constexpr int kSteps = 3;          // platform top = kSteps * kStepRise
constexpr double kStepRun = 0.32;  // tread depth
constexpr double kPlatformDepth = 3.5;

Eigen::AlignedBox2d Footprint(const StaticBox& box) {
  return Eigen::AlignedBox2d(box.min.head<2>(), box.max.head<2>());
}

double DistanceToBox(const Eigen::AlignedBox2d& box, const Eigen::Vector2d& p) {
  const Eigen::Vector2d d = (box.min() - p).cwiseMax(p - box.max()).cwiseMax(0.0);
  return d.norm();
}

struct Builder {
  Venue venue;
  Rng rng;
  uint32_t next_seed;

  explicit Builder(uint64_t seed) : rng(seed), next_seed(static_cast<uint32_t>(seed * 2654435761ULL) ^ 0xA5A5F00DU) {}

  uint32_t Seed() { return next_seed = Hash32(next_seed + 0x632BE5ABU); }

  StaticBox& AddBox(const std::string& name, const Eigen::Vector3d& mn, const Eigen::Vector3d& mx, Material material,
                    bool obstacle = true) {
    StaticBox box;
    box.name = name;
    box.min = mn;
    box.max = mx;
    box.material = material;
    box.seed = Seed();
    venue.boxes.push_back(box);
    if (obstacle) venue.obstacles.push_back(Footprint(venue.boxes.back()));
    return venue.boxes.back();
  }

  StaticRect& AddRect(const std::string& name, int axis, double value, const Eigen::Vector3d& mn,
                      const Eigen::Vector3d& mx, Material material) {
    StaticRect rect;
    rect.name = name;
    rect.axis = axis;
    rect.value = value;
    rect.min = mn;
    rect.max = mx;
    rect.min[axis] = rect.max[axis] = value;
    rect.material = material;
    rect.seed = Seed();
    venue.rects.push_back(rect);
    return venue.rects.back();
  }

  // Posters (kind 0) on a face spanning [u0,u1] x [v0,v1], v being height.
  void AddPosters(std::vector<Decal>* decals, int axis, int sign, double u0, double u1, double v_floor, int count) {
    const double span = u1 - u0;
    for (int i = 0; i < count; ++i) {
      const double w = std::min(span * 0.8 / count, rng.Uniform(0.7, 1.4));
      if (w < 0.4) continue;
      const double slot = span / count;
      const double cu = u0 + slot * (i + 0.5) + rng.Uniform(-0.15, 0.15) * (slot - w);
      const double h = rng.Uniform(0.9, 1.5);
      const double bottom = v_floor + rng.Uniform(0.9, 1.3);
      Decal d;
      d.axis = axis;
      d.sign = sign;
      d.u0 = cu - w / 2;
      d.u1 = cu + w / 2;
      d.v0 = bottom;
      d.v1 = bottom + h;
      d.kind = 0;
      d.seed = Seed();
      decals->push_back(d);
    }
  }

  void AddSign(std::vector<Decal>* decals, int axis, int sign, double u0, double u1, double v0, double v1) {
    Decal d;
    d.axis = axis;
    d.sign = sign;
    d.u0 = u0;
    d.u1 = u1;
    d.v0 = v0;
    d.v1 = v1;
    d.kind = 1;
    d.seed = Seed();
    decals->push_back(d);
  }

  // One wall, split along its length into sections of different materials.
  void AddWall(const std::string& name, int axis, double value, int facing, double length, double height,
               bool is_end_wall) {
    const int u_axis = axis == 0 ? 1 : 0;
    double u = 0.0;
    int index = 0;
    bool previous_plain = true;  // no plain section at a corner
    // Each long wall has one low-texture section (the second or third) and maybe
    // another: real venues have them, and that is where completion matters.
    const int forced_plain = is_end_wall ? -1 : rng.UniformInt(1, 2);
    while (u < length - 1e-9) {
      double w = rng.Uniform(2.5, 5.0);
      double r = rng.Uniform();
      if (index == forced_plain) r = 0.0;
      // Low-texture sections are never adjacent, never on the end walls, at most
      // 3.5 m wide.
      Material m = r < 0.1 && !previous_plain && !is_end_wall ? Material::kPlainWall
                   : r < 0.45                                  ? Material::kPanelWall
                   : r < 0.74                                  ? Material::kStoneWall
                                                               : Material::kShopFront;
      if (m == Material::kPlainWall) w = std::min(w, 2.5);
      if (length - (u + w) < 1.5) {  // no sliver at the end
        w = length - u;
        if (m == Material::kPlainWall) m = Material::kPanelWall;
      }
      previous_plain = m == Material::kPlainWall;
      if (is_end_wall && m == Material::kShopFront) m = Material::kStoneWall;
      Eigen::Vector3d mn = Eigen::Vector3d::Zero(), mx = Eigen::Vector3d::Zero();
      mn[u_axis] = u;
      mx[u_axis] = u + w;
      mn[2] = 0.0;
      mx[2] = height;
      StaticRect& rect = AddRect(fmt::format("{}_{}_{}", name, index, MaterialName(m)), axis, value, mn, mx, m);
      if (m == Material::kPanelWall || m == Material::kStoneWall) {
        const int posters = std::max(1, static_cast<int>(w / 1.5));
        AddPosters(&rect.decals, axis, facing, u + 0.2, u + w - 0.2, 0.0, posters);
      }
      if (m != Material::kPlainWall && rng.Uniform() < 0.7) {
        const double sw = std::min(w - 0.4, rng.Uniform(1.2, 2.8));
        const double su = u + rng.Uniform(0.2, std::max(0.2, w - sw - 0.2));
        const double sz = rng.Uniform(2.9, std::max(2.95, height - 0.8));
        AddSign(&rect.decals, axis, facing, su, su + sw, sz, sz + rng.Uniform(0.35, 0.55));
      }
      u += w;
      ++index;
    }
  }
};

}  // namespace

const char* MaterialName(Material material) {
  switch (material) {
    case Material::kFloorTiles:
      return "floor_tiles";
    case Material::kCeiling:
      return "ceiling";
    case Material::kPlainWall:
      return "plain_wall";
    case Material::kPanelWall:
      return "panel_wall";
    case Material::kStoneWall:
      return "stone_wall";
    case Material::kShopFront:
      return "shop_front";
    case Material::kPillar:
      return "pillar";
    case Material::kWood:
      return "wood";
    case Material::kMetal:
      return "metal";
    case Material::kKiosk:
      return "kiosk";
    case Material::kConcrete:
      return "concrete";
    case Material::kStep:
      return "step";
  }
  return "unknown";
}

bool Venue::IsFree(const Eigen::Vector2d& p, double clearance) const {
  if (p.x() < walkable.min().x() + clearance || p.y() < walkable.min().y() + clearance ||
      p.x() > walkable.max().x() - clearance || p.y() > walkable.max().y() - clearance)
    return false;
  for (const auto& box : obstacles)
    if (DistanceToBox(box, p) < clearance) return false;
  return true;
}

bool Venue::SegmentFree(const Eigen::Vector2d& a, const Eigen::Vector2d& b, double clearance) const {
  const double length = (b - a).norm();
  const int n = std::max(1, static_cast<int>(std::ceil(length / 0.1)));
  for (int i = 0; i <= n; ++i)
    if (!IsFree(a + (b - a) * (static_cast<double>(i) / n), clearance)) return false;
  return true;
}

double Venue::FloorHeightAt(double x, double y) const {
  double z = 0.0;
  for (const auto& box : boxes)
    if (box.material == Material::kStep && x >= box.min.x() && x <= box.max.x() && y >= box.min.y() && y <= box.max.y())
      z = std::max(z, box.max.z());
  return z;
}

namespace {

// The hall's extent and its level change at the x = L end: a raised platform
// reached by steps, as in a station where the platform is above the concourse.
struct HallLayout {
  double L, W, H;
  double platform_x0, steps_x0;
  double py0, py1;  // the platform's and the steps' extent across the hall
};

// Floor, ceiling (with its lamps) and walls (inside faces of the hall).
void AddShell(const HallLayout& hall, Builder* builder) {
  Builder& b = *builder;
  Venue& v = b.venue;
  const double L = hall.L, W = hall.W, H = hall.H;
  b.AddRect("floor", 2, 0.0, {0, 0, 0}, {L, W, 0}, Material::kFloorTiles);
  StaticRect& ceiling = b.AddRect("ceiling", 2, H, {0, 0, H}, {L, W, H}, Material::kCeiling);
  for (double x = 2.0; x < L - 1.0; x += 4.0)
    for (double y = 2.0; y < W - 1.0; y += 4.0) {
      Decal lamp;
      lamp.axis = 2;
      lamp.sign = -1;
      lamp.u0 = x - 0.6;
      lamp.u1 = x + 0.6;
      lamp.v0 = y - 0.15;
      lamp.v1 = y + 0.15;
      lamp.kind = 2;
      lamp.seed = b.Seed();
      ceiling.decals.push_back(lamp);
      v.lights.push_back({Eigen::Vector3d(x, y, H - 0.3), 1.0});
    }
  b.AddWall("wall_south", 1, 0.0, +1, L, H, false);
  b.AddWall("wall_north", 1, W, -1, L, H, false);
  b.AddWall("wall_west", 0, 0.0, +1, W, H, true);
  b.AddWall("wall_east", 0, L, -1, W, H, true);
}

// Platform and steps (their tops are walkable surfaces above z = 0).
void AddPlatform(const HallLayout& hall, Builder* builder) {
  Builder& b = *builder;
  b.AddBox("platform", {hall.platform_x0, hall.py0, 0}, {hall.L, hall.py1, kSteps * kStepRise}, Material::kStep);
  for (int k = 1; k <= kSteps; ++k)
    b.AddBox(fmt::format("step_{}", k), {hall.steps_x0 + (k - 1) * kStepRun, hall.py0, 0},
             {hall.platform_x0, hall.py1, k * kStepRise}, Material::kStep);
}

// Turnstile gate line in front of the steps.
void AddTurnstiles(const HallLayout& hall, Builder* builder) {
  Builder& b = *builder;
  const double py0 = hall.py0, py1 = hall.py1;
  const double gx = hall.steps_x0 - 0.7;
  int i = 0;
  for (double y = py0; y + 0.2 <= py1 + 1e-9; y += 0.85, ++i) {
    b.AddBox(fmt::format("turnstile_{}", i), {gx - 0.45, y, 0}, {gx + 0.45, y + 0.2, 1.0}, Material::kMetal);
  }
}

// Pillars in rows through the interior, with advertising and signs.
void AddPillars(const HallLayout& hall, const Eigen::AlignedBox2d& interior, Builder* builder) {
  Builder& b = *builder;
  const double H = hall.H;
  const int rows = std::max(1, static_cast<int>(interior.sizes().y() / 5.0));
  const int cols = std::max(2, static_cast<int>(interior.sizes().x() / 4.0));
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      const double x = interior.min().x() + interior.sizes().x() * (c + 0.5) / cols + b.rng.Uniform(-0.2, 0.2);
      const double y = interior.min().y() + interior.sizes().y() * (r + 0.5) / rows + b.rng.Uniform(-0.2, 0.2);
      StaticBox& p =
          b.AddBox(fmt::format("pillar_{}_{}", r, c), {x - 0.3, y - 0.3, 0}, {x + 0.3, y + 0.3, H}, Material::kPillar);
      for (int axis = 0; axis < 2; ++axis)
        for (int sign = -1; sign <= 1; sign += 2) {
          const int u_axis = axis == 0 ? 1 : 0;
          const double u0 = p.min[u_axis] + 0.04, u1 = p.max[u_axis] - 0.04;
          if (b.rng.Uniform() < 0.6) b.AddSign(&p.decals, axis, sign, u0, u1, 2.3, 2.6);
          if (b.rng.Uniform() < 0.7) {
            Decal d;
            d.axis = axis;
            d.sign = sign;
            d.u0 = u0;
            d.u1 = u1;
            d.v0 = b.rng.Uniform(0.9, 1.1);
            d.v1 = d.v0 + b.rng.Uniform(0.7, 1.0);
            d.kind = 0;
            d.seed = b.Seed();
            p.decals.push_back(d);
          }
        }
    }
}

// Kiosks, benches and planters inside, placed by rejection so that they keep
// 1.1 m corridors between them.
void AddFurniture(const Eigen::AlignedBox2d& interior, Builder* builder) {
  Builder& b = *builder;
  Venue& v = b.venue;
  auto place = [&](double sx, double sy, double clearance, Eigen::Vector2d* centre) {
    for (int attempt = 0; attempt < 200; ++attempt) {
      const Eigen::Vector2d c(b.rng.Uniform(interior.min().x() + sx / 2, interior.max().x() - sx / 2),
                              b.rng.Uniform(interior.min().y() + sy / 2, interior.max().y() - sy / 2));
      if (interior.sizes().x() < sx || interior.sizes().y() < sy) return false;
      const Eigen::AlignedBox2d fp(c - Eigen::Vector2d(sx / 2, sy / 2), c + Eigen::Vector2d(sx / 2, sy / 2));
      bool ok = true;
      for (const auto& o : v.obstacles) {
        const Eigen::AlignedBox2d grown(o.min() - Eigen::Vector2d::Constant(clearance),
                                        o.max() + Eigen::Vector2d::Constant(clearance));
        if (grown.intersects(fp)) ok = false;
      }
      if (ok) {
        *centre = c;
        return true;
      }
    }
    return false;
  };
  const double interior_area = interior.sizes().prod();
  const int kiosks = std::max(1, static_cast<int>(interior_area / 45.0));
  for (int i = 0; i < kiosks; ++i) {
    const bool along_x = b.rng.Uniform() < 0.5;
    const double sx = along_x ? 1.8 : 1.2, sy = along_x ? 1.2 : 1.8;
    Eigen::Vector2d c;
    if (!place(sx, sy, 1.1, &c)) continue;
    StaticBox& k = b.AddBox(fmt::format("kiosk_{}", i), {c.x() - sx / 2, c.y() - sy / 2, 0},
                            {c.x() + sx / 2, c.y() + sy / 2, 2.3}, Material::kKiosk);
    for (int axis = 0; axis < 2; ++axis)
      for (int sign = -1; sign <= 1; sign += 2) {
        const int u_axis = axis == 0 ? 1 : 0;
        b.AddSign(&k.decals, axis, sign, k.min[u_axis] + 0.05, k.max[u_axis] - 0.05, 1.85, 2.2);
        b.AddPosters(&k.decals, axis, sign, k.min[u_axis] + 0.1, k.max[u_axis] - 0.1, -0.4, 1);
      }
  }
  const int benches = std::max(1, static_cast<int>(interior_area / 40.0));
  for (int i = 0; i < benches; ++i) {
    const bool along_x = b.rng.Uniform() < 0.5;
    const double sx = along_x ? 1.8 : 0.5, sy = along_x ? 0.5 : 1.8;
    Eigen::Vector2d c;
    if (!place(sx, sy, 1.1, &c)) continue;
    b.AddBox(fmt::format("bench_{}", i), {c.x() - sx / 2, c.y() - sy / 2, 0}, {c.x() + sx / 2, c.y() + sy / 2, 0.45},
             Material::kWood);
  }
  const int planters = std::max(1, static_cast<int>(interior_area / 60.0));
  for (int i = 0; i < planters; ++i) {
    Eigen::Vector2d c;
    if (!place(0.9, 0.9, 1.1, &c)) continue;
    b.AddBox(fmt::format("planter_{}", i), {c.x() - 0.45, c.y() - 0.45, 0}, {c.x() + 0.45, c.y() + 0.45, 0.75},
             Material::kConcrete);
  }
}

// Benches against the long walls, outside the mapping loop.
void AddWallBenches(const HallLayout& hall, Builder* builder) {
  Builder& b = *builder;
  const double W = hall.W, steps_x0 = hall.steps_x0;
  for (int side = 0; side < 2; ++side)
    for (double x = 1.5; x + 1.8 < steps_x0 - 1.0; x += 4.5) {
      if (b.rng.Uniform() < 0.35) continue;
      const double y0 = side == 0 ? 0.15 : W - 0.65;
      const double bx = x + b.rng.Uniform(0.0, 1.0);
      b.AddBox(fmt::format("wall_bench_{}_{}", side, static_cast<int>(x)), {bx, y0, 0}, {bx + 1.8, y0 + 0.5, 0.45},
               Material::kWood);
      b.AddBox(fmt::format("wall_bench_back_{}_{}", side, static_cast<int>(x)), {bx, side == 0 ? y0 : y0 + 0.4, 0.45},
               {bx + 1.8, side == 0 ? y0 + 0.1 : y0 + 0.5, 0.9}, Material::kWood, false);
    }
}

}  // namespace

Venue BuildVenue(const VenueParams& params, uint64_t seed) {
  Builder b(seed);
  Venue& v = b.venue;
  HallLayout hall;
  hall.L = params.length;
  hall.W = params.width;
  hall.H = params.height;
  v.size = Eigen::Vector3d(hall.L, hall.W, hall.H);
  hall.platform_x0 = hall.L - kPlatformDepth;
  hall.steps_x0 = hall.platform_x0 - kSteps * kStepRun;
  hall.py0 = hall.W * 0.25;
  hall.py1 = hall.W * 0.75;
  AddShell(hall, &b);
  AddPlatform(hall, &b);

  // The mapping robot's loop, kept free: objects go inside it (with margin) or
  // against the walls outside it.
  v.mapping_loop = Eigen::AlignedBox2d(Eigen::Vector2d(2.2, 2.2), Eigen::Vector2d(hall.steps_x0 - 2.2, hall.W - 2.2));
  v.walkable = Eigen::AlignedBox2d(Eigen::Vector2d(0.4, 0.4), Eigen::Vector2d(hall.L - 0.4, hall.W - 0.4));
  const Eigen::AlignedBox2d interior(v.mapping_loop.min() + Eigen::Vector2d(1.0, 1.0),
                                     v.mapping_loop.max() - Eigen::Vector2d(1.0, 1.0));
  AddTurnstiles(hall, &b);
  AddPillars(hall, interior, &b);
  AddFurniture(interior, &b);
  AddWallBenches(hall, &b);
  // Nobody walks onto the platform or the steps.
  v.obstacles.push_back(
      Eigen::AlignedBox2d(Eigen::Vector2d(hall.steps_x0, hall.py0), Eigen::Vector2d(hall.L, hall.py1)));
  return b.venue;
}

}  // namespace dnd::synth
