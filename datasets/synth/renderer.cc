#include "datasets/synth/renderer.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "datasets/synth/materials.h"
#include "datasets/synth/noise.h"

namespace dnd::synth {
namespace {

using Vec3 = Eigen::Vector3d;
constexpr int kTile = 16;
constexpr double kNear = 0.02;       // metres; nothing is this close to a camera
constexpr double kLightRange = 8.0;  // metres; lamps beyond this do not light a point
constexpr double kLightCell = 0.5;   // metres; irradiance grid spacing
constexpr double kInf = std::numeric_limits<double>::infinity();

enum PrimKind : uint8_t { kRect = 0, kBox = 1, kPerson = 2 };

struct Candidate {
  double min_z;
  PrimKind kind;
  int index;
};

struct Hit {
  double t = kInf;
  PrimKind kind = kRect;
  int index = -1;
  int axis = 2, sign = 1;  // static faces
  int part = -1;           // person body part
};

// Slab test against an axis-aligned box; returns entry t and the entry axis.
inline bool RayBox(const Vec3& o, const Vec3& inv_d, const Vec3& mn, const Vec3& mx, double t_max, double* t_hit,
                   int* axis) {
  double t0 = -kInf, t1 = kInf;
  int a0 = 0;
  for (int a = 0; a < 3; ++a) {
    double ta = (mn[a] - o[a]) * inv_d[a], tb = (mx[a] - o[a]) * inv_d[a];
    if (std::isnan(ta) || std::isnan(tb)) {  // ray parallel to and on a slab plane
      if (o[a] < mn[a] || o[a] > mx[a]) return false;
      continue;
    }
    if (ta > tb) std::swap(ta, tb);
    if (ta > t0) {
      t0 = ta;
      a0 = a;
    }
    t1 = std::min(t1, tb);
  }
  if (t0 > t1 || t0 <= kNear || t0 >= t_max) return false;
  *t_hit = t0;
  *axis = a0;
  return true;
}

inline bool RaySphere(const Vec3& o, const Vec3& d, double dd, const Vec3& c, double r, double* t) {
  const Vec3 oc = o - c;
  const double b = d.dot(oc), cc = oc.squaredNorm() - r * r;
  const double h = b * b - dd * cc;
  if (h < 0) return false;
  *t = (-b - std::sqrt(h)) / dd;
  return *t > kNear;
}

// Capsule a-b, radius r (I. Quilez's analytic capsule intersection, for unnormalised d).
inline bool RayCapsule(const Vec3& o, const Vec3& d, double dd, const Vec3& pa, const Vec3& pb, double r, double* t) {
  const Vec3 ba = pb - pa, oa = o - pa;
  const double baba = ba.squaredNorm(), bard = ba.dot(d), baoa = ba.dot(oa), rdoa = d.dot(oa), oaoa = oa.squaredNorm();
  const double a = baba * dd - bard * bard;
  const double b = baba * rdoa - baoa * bard;
  const double c = baba * oaoa - baoa * baoa - r * r * baba;
  const double h = b * b - a * c;
  if (h < 0 && a > 1e-12) return false;
  if (a > 1e-12) {
    const double tb = (-b - std::sqrt(h)) / a;
    const double y = baoa + tb * bard;
    if (y > 0 && y < baba) {
      *t = tb;
      return tb > kNear;
    }
    // Cap sphere on the side the body hit fell.
    return RaySphere(o, d, dd, y <= 0 ? pa : pb, r, t);
  }
  double t1 = kInf, t2 = kInf;
  const bool h1 = RaySphere(o, d, dd, pa, r, &t1), h2 = RaySphere(o, d, dd, pb, r, &t2);
  if (!h1 && !h2) return false;
  *t = h1 && h2 ? std::min(t1, t2) : (h1 ? t1 : t2);
  return true;
}

// Box of half extents `half` centred at c, yawed by the person's heading.
inline bool RayYawBox(const Vec3& o, const Vec3& d, const PersonState& p, const BodyPart& part, double t_max, double* t,
                      int* axis) {
  const Vec3 rel = o - part.a;
  const Vec3 lo(rel.x() * p.cos_heading + rel.y() * p.sin_heading, -rel.x() * p.sin_heading + rel.y() * p.cos_heading,
                rel.z());
  const Vec3 ld(d.x() * p.cos_heading + d.y() * p.sin_heading, -d.x() * p.sin_heading + d.y() * p.cos_heading, d.z());
  const Vec3 inv(1.0 / ld.x(), 1.0 / ld.y(), 1.0 / ld.z());
  return RayBox(lo, inv, -part.b, part.b, t_max, t, axis);
}

// Nearest body part of a person along the ray, if nearer than t_max.
inline bool RayPerson(const Vec3& o, const Vec3& d, const Vec3& inv_d, double dd, const PersonState& p, double t_max,
                      double* t_hit, int* part_hit) {
  double tb;
  int ax;
  if (!RayBox(o, inv_d, p.bounds.min(), p.bounds.max(), kInf, &tb, &ax)) {
    // The ray may start inside the bounds (never in practice); then test the parts.
    if (!p.bounds.contains(o)) return false;
  } else if (tb >= t_max) {
    return false;
  }
  bool found = false;
  for (size_t i = 0; i < p.parts.size(); ++i) {
    const BodyPart& part = p.parts[i];
    double t = kInf;
    int axis = 0;
    bool hit = false;
    switch (part.shape) {
      case BodyShape::kCapsule:
        hit = RayCapsule(o, d, dd, part.a, part.b, part.radius, &t);
        break;
      case BodyShape::kSphere:
        hit = RaySphere(o, d, dd, part.a, part.radius, &t);
        break;
      case BodyShape::kBox:
        hit = RayYawBox(o, d, p, part, t_max, &t, &axis);
        break;
    }
    if (hit && t < t_max) {
      t_max = t;
      *t_hit = t;
      *part_hit = static_cast<int>(i);
      found = true;
    }
  }
  return found;
}

Vec3 PersonNormal(const PersonState& p, const BodyPart& part, const Vec3& x) {
  switch (part.shape) {
    case BodyShape::kSphere:
      return (x - part.a).normalized();
    case BodyShape::kCapsule: {
      const Vec3 ba = part.b - part.a;
      const double s = std::clamp((x - part.a).dot(ba) / std::max(ba.squaredNorm(), 1e-12), 0.0, 1.0);
      return (x - (part.a + ba * s)).normalized();
    }
    case BodyShape::kBox: {
      const Vec3 rel = x - part.a;
      const Vec3 l(rel.x() * p.cos_heading + rel.y() * p.sin_heading,
                   -rel.x() * p.sin_heading + rel.y() * p.cos_heading, rel.z());
      const Vec3 r = l.cwiseQuotient(part.b).cwiseAbs();
      int a = 0;
      if (r[1] > r[a]) a = 1;
      if (r[2] > r[a]) a = 2;
      Vec3 n_local = Vec3::Zero();
      n_local[a] = l[a] > 0 ? 1.0 : -1.0;
      return Vec3(n_local.x() * p.cos_heading - n_local.y() * p.sin_heading,
                  n_local.x() * p.sin_heading + n_local.y() * p.cos_heading, n_local.z());
    }
  }
  return Vec3::UnitZ();
}

// Diffuse irradiance at x for normal n from the ambient sky term and the lamps
// (windowed inverse-square falloff, no shadows).
double DirectIrradiance(const Venue& venue, const Vec3& x, const Vec3& n) {
  double e = 0.38 + 0.12 * (0.5 + 0.5 * n.z());
  for (const Light& light : venue.lights) {
    const Vec3 to = light.position - x;
    const double d2 = to.squaredNorm();
    if (d2 >= kLightRange * kLightRange) continue;
    const double cosine = n.dot(to) / std::sqrt(d2);
    if (cosine <= 0) continue;
    const double window = 1.0 - d2 / (kLightRange * kLightRange);
    e += 1.2 * light.intensity * cosine * window * window / (1.0 + d2 / 16.0);
  }
  return e;
}

}  // namespace

double Renderer::Irradiance(const Eigen::Vector3d& x, const Eigen::Vector3d& n) const {
  // Trilinear lookup of the six axis irradiances, blended by n's squared
  // components (an "ambient cube"); exact for axis-aligned faces at grid nodes.
  const double gx = std::clamp(x.x() / kLightCell, 0.0, light_dims_[0] - 1.001);
  const double gy = std::clamp(x.y() / kLightCell, 0.0, light_dims_[1] - 1.001);
  const double gz = std::clamp(x.z() / kLightCell, 0.0, light_dims_[2] - 1.001);
  const int ix = static_cast<int>(gx), iy = static_cast<int>(gy), iz = static_cast<int>(gz);
  const double fx = gx - ix, fy = gy - iy, fz = gz - iz;
  const double w[3] = {n.x() * n.x(), n.y() * n.y(), n.z() * n.z()};
  const int face[3] = {n.x() >= 0 ? 0 : 1, n.y() >= 0 ? 2 : 3, n.z() >= 0 ? 4 : 5};
  double e = 0.0;
  for (int c = 0; c < 8; ++c) {
    const int cx = ix + (c & 1), cy = iy + ((c >> 1) & 1), cz = iz + ((c >> 2) & 1);
    const double wc = ((c & 1) ? fx : 1 - fx) * ((c & 2) ? fy : 1 - fy) * ((c & 4) ? fz : 1 - fz);
    const float* node = &light_grid_[6 * ((static_cast<size_t>(cz) * light_dims_[1] + cy) * light_dims_[0] + cx)];
    e += wc * (w[0] * node[face[0]] + w[1] * node[face[1]] + w[2] * node[face[2]]);
  }
  return e;
}

Renderer::Renderer(const Venue* venue, const Camera& camera, bool binning)
    : venue_(venue), camera_(camera), binning_(binning) {
  const int w = camera.width, h = camera.height;
  rays_.resize(static_cast<size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector3d n = camera.CamFromImg(Eigen::Vector2d(x, y));
      rays_[static_cast<size_t>(y) * w + x] = Eigen::Vector2d(n.x() / n.z(), n.y() / n.z());
    }
  // Irradiance grid over the hall, for the six axis normals.
  for (int a = 0; a < 3; ++a) light_dims_[a] = static_cast<int>(std::ceil(venue->size[a] / kLightCell)) + 1;
  light_grid_.resize(6 * static_cast<size_t>(light_dims_[0]) * light_dims_[1] * light_dims_[2]);
  tbb::parallel_for(0, light_dims_[2], [&](int iz) {
    for (int iy = 0; iy < light_dims_[1]; ++iy)
      for (int ix = 0; ix < light_dims_[0]; ++ix) {
        const Vec3 x(ix * kLightCell, iy * kLightCell, iz * kLightCell);
        float* node = &light_grid_[6 * ((static_cast<size_t>(iz) * light_dims_[1] + iy) * light_dims_[0] + ix)];
        for (int f = 0; f < 6; ++f) {
          Vec3 n = Vec3::Zero();
          n[f / 2] = f % 2 == 0 ? 1.0 : -1.0;
          node[f] = static_cast<float>(DirectIrradiance(*venue, x, n));
        }
      }
  });
  tiles_x_ = (w + kTile - 1) / kTile;
  tiles_y_ = (h + kTile - 1) / kTile;
  tile_bounds_.assign(static_cast<size_t>(tiles_x_) * tiles_y_, Eigen::Vector4d(kInf, kInf, -kInf, -kInf));
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      Eigen::Vector4d& b = tile_bounds_[static_cast<size_t>(y / kTile) * tiles_x_ + x / kTile];
      const Eigen::Vector2d& r = rays_[static_cast<size_t>(y) * w + x];
      b[0] = std::min(b[0], r.x());
      b[1] = std::min(b[1], r.y());
      b[2] = std::max(b[2], r.x());
      b[3] = std::max(b[3], r.y());
    }
}

namespace {

// Screen-space binning: each primitive's projected bounds (in normalised
// coordinates) against each tile's ray bounds. A primitive straddling the image
// plane of the camera is a candidate everywhere. Each tile's candidates are sorted
// by their nearest depth.
std::vector<std::vector<Candidate>> BinPrimitives(const Venue& venue, const std::vector<PersonState>& people,
                                                  const Rigid3d& cam_from_world,
                                                  const std::vector<Eigen::Vector4d>& tile_bounds, bool binning) {
  const size_t num_tiles = tile_bounds.size();
  std::vector<std::vector<Candidate>> bins(num_tiles);
  auto bin = [&](const Vec3& mn, const Vec3& mx, PrimKind kind, int index) {
    double min_z = kInf, bx0 = kInf, by0 = kInf, bx1 = -kInf, by1 = -kInf;
    bool straddles = false, any_front = false;
    for (int c = 0; c < 8; ++c) {
      const Vec3 corner((c & 1) ? mx.x() : mn.x(), (c & 2) ? mx.y() : mn.y(), (c & 4) ? mx.z() : mn.z());
      const Vec3 pc = cam_from_world * corner;
      min_z = std::min(min_z, pc.z());
      if (pc.z() <= kNear) {
        straddles = true;
        continue;
      }
      any_front = true;
      bx0 = std::min(bx0, pc.x() / pc.z());
      bx1 = std::max(bx1, pc.x() / pc.z());
      by0 = std::min(by0, pc.y() / pc.z());
      by1 = std::max(by1, pc.y() / pc.z());
    }
    if (!any_front) return;
    if (!binning) straddles = true;
    const Candidate cand{straddles ? -kInf : min_z, kind, index};
    for (size_t t = 0; t < num_tiles; ++t) {
      const Eigen::Vector4d& tb = tile_bounds[t];
      if (straddles || (bx0 <= tb[2] && bx1 >= tb[0] && by0 <= tb[3] && by1 >= tb[1])) bins[t].push_back(cand);
    }
  };
  for (size_t i = 0; i < venue.rects.size(); ++i)
    bin(venue.rects[i].min, venue.rects[i].max, kRect, static_cast<int>(i));
  for (size_t i = 0; i < venue.boxes.size(); ++i)
    bin(venue.boxes[i].min, venue.boxes[i].max, kBox, static_cast<int>(i));
  for (size_t i = 0; i < people.size(); ++i)
    bin(people[i].bounds.min(), people[i].bounds.max(), kPerson, static_cast<int>(i));
  for (auto& b : bins)
    std::stable_sort(b.begin(), b.end(), [](const Candidate& a, const Candidate& c) { return a.min_z < c.min_z; });
  return bins;
}

// Soft contact shadows of the people on the main floor, stamped into a floor grid
// for this instant (a function of the floor point only, so every pixel seeing the
// same floor point sees the same shadow).
class FloorShadows {
 public:
  FloorShadows(const Venue& venue, const std::vector<PersonState>& people)
      : cell_(std::max(0.05, std::max(venue.size.x(), venue.size.y()) / 1000.0)),
        sx_(static_cast<int>(std::ceil(venue.size.x() / cell_)) + 1),
        sy_(static_cast<int>(std::ceil(venue.size.y() / cell_)) + 1) {
    if (people.empty()) return;
    shadow_.assign(static_cast<size_t>(sx_) * sy_, 1.0f);
    constexpr double kSigma = 0.2;
    for (const PersonState& p : people) {
      const int x0 = std::max(0, static_cast<int>((p.position.x() - 3 * kSigma) / cell_));
      const int x1 = std::min(sx_ - 1, static_cast<int>((p.position.x() + 3 * kSigma) / cell_) + 1);
      const int y0 = std::max(0, static_cast<int>((p.position.y() - 3 * kSigma) / cell_));
      const int y1 = std::min(sy_ - 1, static_cast<int>((p.position.y() + 3 * kSigma) / cell_) + 1);
      for (int y = y0; y <= y1; ++y)
        for (int x = x0; x <= x1; ++x) {
          const double d2 = (Eigen::Vector2d(x * cell_, y * cell_) - p.position).squaredNorm();
          shadow_[static_cast<size_t>(y) * sx_ + x] *=
              static_cast<float>(1.0 - 0.5 * std::exp(-0.5 * d2 / (kSigma * kSigma)));
        }
    }
  }
  // The light left at floor point `x` (1 = no shadow).
  double At(const Vec3& x) const {
    if (shadow_.empty()) return 1.0;
    const double gx = std::clamp(x.x() / cell_, 0.0, sx_ - 1.001), gy = std::clamp(x.y() / cell_, 0.0, sy_ - 1.001);
    const int ix = static_cast<int>(gx), iy = static_cast<int>(gy);
    const double fx = gx - ix, fy = gy - iy;
    const float* r0 = &shadow_[static_cast<size_t>(iy) * sx_ + ix];
    const float* r1 = r0 + sx_;
    return (r0[0] * (1 - fx) + r0[1] * fx) * (1 - fy) + (r1[0] * (1 - fx) + r1[1] * fx) * fy;
  }

 private:
  double cell_;
  int sx_, sy_;
  std::vector<float> shadow_;
};

// One pixel's ray: origin, world direction `d` whose camera z is 1 (the ray
// parameter is z-depth), its inverse and squared length.
struct PixelRay {
  Vec3 origin, d, inv_d;
  double dd;
};

// The nearest of a tile's candidates along `ray` (none: hit.index < 0).
Hit NearestHit(const Venue& venue, const std::vector<PersonState>& people, const std::vector<Candidate>& cands,
               const PixelRay& ray) {
  const Vec3& origin = ray.origin;
  const Vec3& d = ray.d;
  Hit hit;
  for (const Candidate& c : cands) {
    if (c.min_z >= hit.t) break;
    if (c.kind == kRect) {
      const StaticRect& rect = venue.rects[c.index];
      const int a = rect.axis;
      if (d[a] == 0.0) continue;
      const double t = (rect.value - origin[a]) / d[a];
      if (t <= kNear || t >= hit.t) continue;
      const Vec3 p = origin + t * d;
      bool inside = true;
      for (int k = 0; k < 3; ++k)
        if (k != a && (p[k] < rect.min[k] - 1e-9 || p[k] > rect.max[k] + 1e-9)) inside = false;
      if (!inside) continue;
      hit.t = t;
      hit.kind = kRect;
      hit.index = c.index;
      hit.axis = a;
      hit.sign = d[a] > 0 ? -1 : 1;
    } else if (c.kind == kBox) {
      const StaticBox& box = venue.boxes[c.index];
      double t;
      int axis;
      if (!RayBox(origin, ray.inv_d, box.min, box.max, hit.t, &t, &axis)) continue;
      hit.t = t;
      hit.kind = kBox;
      hit.index = c.index;
      hit.axis = axis;
      hit.sign = d[axis] > 0 ? -1 : 1;
    } else {
      double t;
      int part;
      if (!RayPerson(origin, d, ray.inv_d, ray.dd, people[c.index], hit.t, &t, &part)) continue;
      hit.t = t;
      hit.kind = kPerson;
      hit.index = c.index;
      hit.part = part;
    }
  }
  return hit;
}

// The linear colour seen at `hit` (index >= 0) and the person id there (0: static).
struct ShadedHit {
  Vec3 color;
  uint16_t person = 0;
};
ShadedHit ShadeHit(const Renderer& renderer, const Venue& venue, const std::vector<PersonState>& people,
                   const FloorShadows& shadows, const PixelRay& ray, const Hit& hit, double focal) {
  const Vec3& d = ray.d;
  const double dd = ray.dd;
  const Vec3 p = ray.origin + hit.t * d;
  ShadedHit out;
  if (hit.kind == kPerson) {
    const PersonState& person = people[hit.index];
    const BodyPart& part = person.parts[hit.part];
    Vec3 n = PersonNormal(person, part, p);
    const Vec3 rel = p - part.a;
    const Vec3 q(rel.x() * person.cos_heading + rel.y() * person.sin_heading,
                 -rel.x() * person.sin_heading + rel.y() * person.cos_heading, rel.z());
    const double fp = hit.t / focal / std::max(0.2, std::fabs(n.dot(d)) / std::sqrt(dd));
    out.color = ShadePerson(person.seed, part.clothing, q, fp) * renderer.Irradiance(p, n);
    out.person = static_cast<uint16_t>(person.id);
    return out;
  }
  StaticHit sh;
  // Rectangles and boxes carry the same surface fields.
  auto take_surface = [&sh](const auto& surface) {
    sh.material = surface.material;
    sh.seed = surface.seed;
    sh.decals = &surface.decals;
    sh.box_min = surface.min;
    sh.box_max = surface.max;
  };
  if (hit.kind == kRect)
    take_surface(venue.rects[hit.index]);
  else
    take_surface(venue.boxes[hit.index]);
  sh.axis = hit.axis;
  sh.sign = hit.sign;
  sh.point = p;
  sh.point[hit.axis] =
      hit.kind == kRect ? venue.rects[hit.index].value : (hit.sign > 0 ? sh.box_max[hit.axis] : sh.box_min[hit.axis]);
  Vec3 n = Vec3::Zero();
  n[hit.axis] = hit.sign;
  const double incidence = std::fabs(d[hit.axis]) / std::sqrt(dd);
  sh.footprint = hit.t / focal / std::max(0.15, incidence);
  const SurfaceColor sc = ShadeStatic(sh);
  double light = renderer.Irradiance(sh.point, n);
  if (hit.kind == kRect && hit.axis == 2 && hit.sign > 0 && sh.point.z() == 0.0) light *= shadows.At(sh.point);
  out.color = sc.albedo * light + Vec3::Constant(sc.emission);
  return out;
}

}  // namespace

RenderedView Renderer::Render(const Rigid3d& cam_from_world, const std::vector<PersonState>& people) const {
  const int w = camera_.width, h = camera_.height;
  RenderedView view;
  view.radiance.create(h, w, CV_32FC3);
  view.depth.create(h, w, CV_32FC1);
  view.mask.create(h, w, CV_16UC1);

  const Eigen::Matrix3d cam_R = cam_from_world.RotationMatrix();
  const Eigen::Matrix3d world_R = cam_R.transpose();
  const Vec3 origin = CameraCenterInWorld(cam_from_world);
  const double focal = 0.5 * (camera_.FocalX() + camera_.FocalY());
  const std::vector<std::vector<Candidate>> bins =
      BinPrimitives(*venue_, people, cam_from_world, tile_bounds_, binning_);
  const FloorShadows shadows(*venue_, people);

  tbb::parallel_for(tbb::blocked_range<size_t>(0, bins.size()), [&](const tbb::blocked_range<size_t>& range) {
    for (size_t tile = range.begin(); tile != range.end(); ++tile) {
      const std::vector<Candidate>& cands = bins[tile];
      const int tx = static_cast<int>(tile % tiles_x_), ty = static_cast<int>(tile / tiles_x_);
      for (int y = ty * kTile; y < std::min(h, (ty + 1) * kTile); ++y) {
        float* rad_row = view.radiance.ptr<float>(y);
        float* depth_row = view.depth.ptr<float>(y);
        uint16_t* mask_row = view.mask.ptr<uint16_t>(y);
        for (int x = tx * kTile; x < std::min(w, (tx + 1) * kTile); ++x) {
          const Eigen::Vector2d& r = rays_[static_cast<size_t>(y) * w + x];
          PixelRay ray;
          ray.origin = origin;
          ray.d = world_R * Vec3(r.x(), r.y(), 1.0);
          ray.inv_d = Vec3(1.0 / ray.d.x(), 1.0 / ray.d.y(), 1.0 / ray.d.z());
          ray.dd = ray.d.squaredNorm();
          const Hit hit = NearestHit(*venue_, people, cands, ray);
          float* rgb = rad_row + 3 * x;
          if (hit.index < 0) {  // outside the hall (cannot happen from inside)
            rgb[0] = rgb[1] = rgb[2] = 0.f;
            depth_row[x] = 0.f;
            mask_row[x] = 0;
            continue;
          }
          const ShadedHit shaded = ShadeHit(*this, *venue_, people, shadows, ray, hit, focal);
          mask_row[x] = shaded.person;
          rgb[0] = static_cast<float>(shaded.color.x());
          rgb[1] = static_cast<float>(shaded.color.y());
          rgb[2] = static_cast<float>(shaded.color.z());
          depth_row[x] = static_cast<float>(hit.t);
        }
      }
    }
  });
  return view;
}

cv::Mat ToBgr8(const cv::Mat& radiance, double gain, double noise_sigma, uint32_t seed, uint32_t frame_key) {
  cv::Mat out(radiance.rows, radiance.cols, CV_8UC3);
  tbb::parallel_for(tbb::blocked_range<int>(0, radiance.rows), [&](const tbb::blocked_range<int>& rows) {
    for (int y = rows.begin(); y != rows.end(); ++y) {
      const float* in = radiance.ptr<float>(y);
      uint8_t* o = out.ptr<uint8_t>(y);
      for (int x = 0; x < radiance.cols; ++x) {
        const uint32_t pixel = static_cast<uint32_t>(y * radiance.cols + x);
        for (int c = 0; c < 3; ++c) {
          double noise = 0.0;
          if (noise_sigma > 0) {
            // Sum of four hashed bytes (Irwin-Hall): close to Gaussian, far cheaper
            // than Box-Muller; 147.8 = its standard deviation.
            const uint32_t hsh = Hash4(seed, frame_key, pixel, static_cast<uint32_t>(c));
            const int sum = static_cast<int>(hsh & 255U) + static_cast<int>((hsh >> 8) & 255U) +
                            static_cast<int>((hsh >> 16) & 255U) + static_cast<int>(hsh >> 24) - 510;
            noise = noise_sigma * sum * (1.0 / 147.8);
          }
          const double v = 255.0 * gain * in[3 * x + c] + noise;
          // BGR output: channel 2 - c.
          o[3 * x + (2 - c)] = static_cast<uint8_t>(std::clamp(v, 0.0, 255.0) + 0.5);
        }
      }
    }
  });
  return out;
}

}  // namespace dnd::synth
