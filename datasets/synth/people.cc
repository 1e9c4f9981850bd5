#include "datasets/synth/people.h"

#include <algorithm>
#include <cmath>

#include "datasets/synth/noise.h"

namespace dnd::synth {
namespace {

constexpr double kPi = 3.14159265358979323846;

struct Sagittal {
  double fwd, z;
};

void AddCapsule(PersonState* s, Clothing c, const Eigen::Vector3d& a, const Eigen::Vector3d& b, double r) {
  BodyPart p;
  p.shape = BodyShape::kCapsule;
  p.clothing = c;
  p.a = a;
  p.b = b;
  p.radius = r;
  s->parts.push_back(p);
}

// Where the person is on its path at `time_s` (walked forth and back) and how far
// it has walked (the gait's phase).
struct PathPlace {
  Eigen::Vector2d position;
  double heading;
  double travelled = 0.0;
};
PathPlace WalkAlong(const PersonSpec& spec, double time_s) {
  double heading = spec.idle_heading;
  Eigen::Vector2d pos = spec.path.front();
  double travelled = 0.0;
  if (spec.speed > 0.0 && spec.path_length > 1e-6) {
    travelled = spec.phase0 + spec.speed * time_s;
    double arc = std::fmod(travelled, 2.0 * spec.path_length);
    if (arc < 0) arc += 2.0 * spec.path_length;
    const bool back = arc > spec.path_length;
    if (back) arc = 2.0 * spec.path_length - arc;
    for (size_t i = 0; i + 1 < spec.path.size(); ++i) {
      const Eigen::Vector2d seg = spec.path[i + 1] - spec.path[i];
      const double len = seg.norm();
      if (arc <= len || i + 2 == spec.path.size()) {
        const double f = len > 0 ? std::min(1.0, arc / len) : 0.0;
        pos = spec.path[i] + seg * f;
        const Eigen::Vector2d dir = back ? -seg : seg;
        heading = std::atan2(dir.y(), dir.x());
        break;
      }
      arc -= len;
    }
  }
  return {pos, heading, travelled};
}

// Body dimensions from the height (anthropometric proportions, Drillis & Contini).
struct BodyDims {
  double H, k, g;
  double ankle_rest, foot_r, thigh, shin, head_r, shoulder_z0, hip_lat;
  double amp;  // the legs' swing amplitude (radians), 0 standing
  explicit BodyDims(const PersonSpec& spec)
      : H(spec.height),
        k(H / 1.75),
        g(spec.girth),
        ankle_rest(0.039 * H),
        foot_r(0.04 * k),
        thigh(0.245 * H),
        shin(0.245 * H),
        head_r(0.062 * H),
        shoulder_z0(0.815 * H),
        hip_lat(0.085 * k * g),
        amp(spec.speed > 0.0 ? 0.36 * std::min(1.0, spec.speed / 1.2) : 0.0) {}
};

// Leg forward kinematics in the sagittal plane, hip at height 0; the pelvis bobs
// so that the lower ankle is at rest height: the foot under it touches the floor
// exactly.
struct LegPose {
  Sagittal knee[2], ankle[2];
  double hip_angle[2];
  double hip_z;
};
LegPose PoseLegs(const BodyDims& d, double phase) {
  LegPose legs;
  for (int leg = 0; leg < 2; ++leg) {
    const double p = phase + leg * kPi;
    const double theta = d.amp * std::sin(p);
    const double flex = d.amp > 0 ? 0.08 + 1.9 * d.amp * std::max(0.0, std::cos(p)) : 0.02;
    legs.hip_angle[leg] = theta;
    legs.knee[leg] = {d.thigh * std::sin(theta), -d.thigh * std::cos(theta)};
    legs.ankle[leg] = {legs.knee[leg].fwd + d.shin * std::sin(theta - flex),
                       legs.knee[leg].z - d.shin * std::cos(theta - flex)};
  }
  legs.hip_z = d.ankle_rest - std::min(legs.ankle[0].z, legs.ankle[1].z);
  return legs;
}

// World points from body coordinates: forward, lateral (left) and up from the
// person's floor point.
struct BodyFrame {
  Eigen::Vector3d base, fwd, lat, up;
  Eigen::Vector3d At(double f, double l, double z) const { return base + fwd * f + lat * l + up * z; }
};

void AddLegs(const BodyDims& d, const LegPose& legs, const BodyFrame& W, PersonState* s) {
  for (int leg = 0; leg < 2; ++leg) {
    const double side = leg == 0 ? 1.0 : -1.0;
    const double l = side * d.hip_lat;
    const Eigen::Vector3d hip = W.At(0, l, legs.hip_z);
    const Eigen::Vector3d kn = W.At(legs.knee[leg].fwd, l, legs.hip_z + legs.knee[leg].z);
    const double az = legs.hip_z + legs.ankle[leg].z;
    const Eigen::Vector3d an = W.At(legs.ankle[leg].fwd, l, az);
    AddCapsule(s, Clothing::kTrousers, hip, kn, 0.07 * d.k * d.g);
    AddCapsule(s, Clothing::kTrousers, kn, an, 0.052 * d.k * d.g);
    const double foot_z = az - (d.ankle_rest - d.foot_r);
    AddCapsule(s, Clothing::kShoes, W.At(legs.ankle[leg].fwd - 0.04 * d.k, l, foot_z),
               W.At(legs.ankle[leg].fwd + 0.15 * d.k, l, foot_z), d.foot_r);
  }
}

// Pelvis and torso as yawed boxes, the neck and the head.
void AddTrunkAndHead(const BodyDims& d, double hip_z, const BodyFrame& W, PersonState* s) {
  const double H = d.H, k = d.k, g = d.g;
  BodyPart pelvis;
  pelvis.shape = BodyShape::kBox;
  pelvis.clothing = Clothing::kTrousers;
  pelvis.a = W.At(0, 0, hip_z + 0.03 * H);
  pelvis.b = Eigen::Vector3d(0.09 * k * g, 0.155 * k * g, 0.06 * H);
  s->parts.push_back(pelvis);
  const double t0 = hip_z + 0.07 * H, t1 = hip_z - 0.53 * H + d.shoulder_z0;
  BodyPart torso;
  torso.shape = BodyShape::kBox;
  torso.clothing = Clothing::kShirt;
  torso.a = W.At(0, 0, 0.5 * (t0 + t1));
  torso.b = Eigen::Vector3d(0.11 * k * g, 0.18 * k * g, 0.5 * (t1 - t0));
  s->parts.push_back(torso);
  const double dz = hip_z - 0.53 * H;  // body bob relative to a straight-legged stance
  const double shoulder_z = d.shoulder_z0 + dz;
  const Eigen::Vector3d head_c = W.At(0.01 * k, 0, H - d.head_r + dz);
  AddCapsule(s, Clothing::kSkin, W.At(0, 0, shoulder_z - 0.02 * H), head_c - W.up * (0.6 * d.head_r), 0.048 * k);
  BodyPart head;
  head.shape = BodyShape::kSphere;
  head.clothing = Clothing::kHair;  // shaded as skin below the hairline
  head.a = head_c;
  head.radius = d.head_r;
  s->parts.push_back(head);
}

// Arms swing against the legs.
void AddArms(const BodyDims& d, const LegPose& legs, const BodyFrame& W, PersonState* s) {
  const double H = d.H, k = d.k, g = d.g;
  const double shoulder_z = d.shoulder_z0 + (legs.hip_z - 0.53 * H);
  const double upper = 0.17 * H, fore = 0.155 * H;
  for (int arm = 0; arm < 2; ++arm) {
    const double side = arm == 0 ? 1.0 : -1.0;
    const double l = side * (0.18 * k * g + 0.05 * k);
    const double alpha = -0.8 * legs.hip_angle[arm];
    const double bend = 0.25 + 0.4 * std::max(0.0, alpha);
    const Eigen::Vector3d sh = W.At(0, l, shoulder_z - 0.035 * H);
    const Eigen::Vector3d el = W.At(upper * std::sin(alpha), l, shoulder_z - 0.035 * H - upper * std::cos(alpha));
    const Eigen::Vector3d wr = el + W.fwd * (fore * std::sin(alpha + bend)) - W.up * (fore * std::cos(alpha + bend));
    AddCapsule(s, Clothing::kShirt, sh, el, 0.046 * k * g);
    AddCapsule(s, Clothing::kSkin, el, wr, 0.037 * k * g);
    BodyPart hand;
    hand.shape = BodyShape::kSphere;
    hand.clothing = Clothing::kSkin;
    hand.a = wr + (wr - el).normalized() * (0.03 * k);
    hand.radius = 0.042 * k;
    s->parts.push_back(hand);
  }
}

// The world box around every part (boxes yawed by the heading).
void BoundParts(PersonState* s) {
  s->bounds.setEmpty();
  for (const BodyPart& p : s->parts) {
    if (p.shape == BodyShape::kBox) {
      const double ex = std::abs(p.b.x() * s->cos_heading) + std::abs(p.b.y() * s->sin_heading);
      const double ey = std::abs(p.b.x() * s->sin_heading) + std::abs(p.b.y() * s->cos_heading);
      const Eigen::Vector3d e(ex, ey, p.b.z());
      s->bounds.extend(p.a - e);
      s->bounds.extend(p.a + e);
    } else {
      const Eigen::Vector3d r = Eigen::Vector3d::Constant(p.radius);
      s->bounds.extend(p.a - r);
      s->bounds.extend(p.a + r);
      if (p.shape == BodyShape::kCapsule) {
        s->bounds.extend(p.b - r);
        s->bounds.extend(p.b + r);
      }
    }
  }
}

}  // namespace

PersonState PersonAt(const PersonSpec& spec, double time_s) {
  PersonState s;
  s.id = spec.id;
  s.seed = spec.seed;
  s.height = spec.height;
  const PathPlace place = WalkAlong(spec, time_s);
  s.position = place.position;
  s.heading = place.heading;
  s.cos_heading = std::cos(place.heading);
  s.sin_heading = std::sin(place.heading);
  const double phase = spec.speed > 0.0 ? 2.0 * kPi * place.travelled / spec.stride : 0.0;
  s.gait_phase = phase;

  const BodyDims dims(spec);
  const LegPose legs = PoseLegs(dims, phase);
  const BodyFrame frame{Eigen::Vector3d(place.position.x(), place.position.y(), 0.0),
                        Eigen::Vector3d(s.cos_heading, s.sin_heading, 0),
                        Eigen::Vector3d(-s.sin_heading, s.cos_heading, 0), Eigen::Vector3d(0, 0, 1)};
  AddLegs(dims, legs, frame, &s);
  AddTrunkAndHead(dims, legs.hip_z, frame, &s);
  AddArms(dims, legs, frame, &s);
  BoundParts(&s);
  return s;
}

std::vector<PersonSpec> MakeCrowd(const Venue& venue, int count, uint64_t seed) {
  Rng rng(seed ^ 0x5EED0F9E0F1EULL);
  std::vector<PersonSpec> crowd;
  const double clearance = 0.45;
  const Eigen::AlignedBox2d& w = venue.walkable;
  auto random_point = [&]() {
    for (int attempt = 0; attempt < 1000; ++attempt) {
      const Eigen::Vector2d p(rng.Uniform(w.min().x(), w.max().x()), rng.Uniform(w.min().y(), w.max().y()));
      if (venue.IsFree(p, clearance)) return p;
    }
    return Eigen::Vector2d(venue.mapping_loop.min());
  };
  for (int i = 0; i < count; ++i) {
    PersonSpec p;
    p.id = i + 1;
    p.height = rng.Uniform(1.5, 1.95);
    p.girth = rng.Uniform(0.85, 1.2);
    p.seed = rng.NextU32();
    p.idle_heading = rng.Uniform(-kPi, kPi);
    const bool standing = rng.Uniform() < 0.15;
    p.path.push_back(random_point());
    if (!standing) {
      const int waypoints = rng.UniformInt(1, 3);
      for (int k = 0; k < waypoints; ++k) {
        for (int attempt = 0; attempt < 200; ++attempt) {
          const double ang = rng.Uniform(-kPi, kPi), len = rng.Uniform(3.0, 12.0);
          const Eigen::Vector2d q = p.path.back() + len * Eigen::Vector2d(std::cos(ang), std::sin(ang));
          if (venue.SegmentFree(p.path.back(), q, clearance)) {
            p.path.push_back(q);
            break;
          }
        }
      }
    }
    if (p.path.size() < 2) {
      p.path.push_back(p.path.back());
      p.speed = 0.0;
    } else {
      p.speed = rng.Uniform(0.9, 1.5);
    }
    for (size_t k = 0; k + 1 < p.path.size(); ++k) p.path_length += (p.path[k + 1] - p.path[k]).norm();
    p.stride = std::max(0.8, p.speed * 1.05);
    p.phase0 = rng.Uniform(0.0, 2.0 * std::max(p.path_length, 1.0));
    crowd.push_back(p);
  }
  return crowd;
}

}  // namespace dnd::synth
