#include "datasets/synth/materials.h"

#include <algorithm>
#include <cmath>

#include "datasets/synth/noise.h"

namespace dnd::synth {
namespace {

using Vec3 = Eigen::Vector3d;

Vec3 Mix(const Vec3& a, const Vec3& b, double t) { return a + (b - a) * t; }

// A colour from a hash: hue anywhere, saturation/value in the given ranges (HSV).
Vec3 HashColor(uint32_t h, double s_lo, double s_hi, double v_lo, double v_hi) {
  const double hue = HashUnit(Hash32(h)) * 6.0;
  const double s = s_lo + (s_hi - s_lo) * HashUnit(Hash32(h + 1));
  const double v = v_lo + (v_hi - v_lo) * HashUnit(Hash32(h + 2));
  const int i = static_cast<int>(hue) % 6;
  const double f = hue - std::floor(hue);
  const double p = v * (1 - s), q = v * (1 - s * f), t = v * (1 - s * (1 - f));
  switch (i) {
    case 0:
      return {v, t, p};
    case 1:
      return {q, v, p};
    case 2:
      return {p, v, t};
    case 3:
      return {p, q, v};
    case 4:
      return {t, p, v};
    default:
      return {v, p, q};
  }
}

// Distance from u to the nearest grid line of period `period`.
double GridDistance(double u, double period) {
  const double f = u / period - std::floor(u / period);
  return std::min(f, 1.0 - f) * period;
}

// Glyph-like marks: cell (ci, line) holds a 5x7 bitmap from the hash (some cells
// are spaces); (fx, fy) in [0,1)^2 inside the cell. Returns ink coverage in
// [0,1], faded to the average when a bitmap dot is smaller than the footprint.
double Glyph(uint32_t seed, int ci, int line, double fx, double fy, double cell_w, double footprint) {
  const uint32_t h = Hash3(seed, static_cast<uint32_t>(ci), static_cast<uint32_t>(line));
  if ((h & 7U) == 0) return 0.0;  // space
  const double gx = (fx - 0.12) / 0.76, gy = (fy - 0.08) / 0.84;
  if (gx < 0 || gx >= 1 || gy < 0 || gy >= 1) return 0.0;
  const int bx = static_cast<int>(gx * 5), by = static_cast<int>(gy * 7);
  const uint32_t bits = Hash32(h) ^ (Hash32(h + 17) << 3);
  // Glyph strokes: a vertical or horizontal bar on most rows/columns plus random dots.
  const bool bar_v = ((h >> 4) & 3U) == static_cast<uint32_t>(bx % 4) && bx < 4;
  const bool bar_h = ((h >> 6) & 7U) == static_cast<uint32_t>(by);
  const bool dot = (bits >> ((by * 5 + bx) % 32)) & 1U;
  const double ink = (bar_v || bar_h || dot) ? 1.0 : 0.0;
  const double dot_size = cell_w * 0.76 / 5.0;
  const double sharp = std::clamp(dot_size / (1.5 * footprint) - 0.5, 0.0, 1.0);
  return ink * sharp + 0.45 * (1 - sharp);
}

// Rows of text in a rectangle of size (w, h) at local (s, t) (t from the top).
double TextBlock(uint32_t seed, double s, double t, double w, double cell_h, double line_gap, double footprint) {
  const double cell_w = cell_h * 0.72;
  const double pitch = cell_h + line_gap;
  const int line = static_cast<int>(std::floor(t / pitch));
  const double ty = t - line * pitch;
  if (ty > cell_h) return 0.0;
  // Line length varies like real text.
  const double len = w * (0.45 + 0.55 * HashUnit(Hash3(seed, 99, static_cast<uint32_t>(line))));
  if (s > len) return 0.0;
  const int ci = static_cast<int>(std::floor(s / cell_w));
  return Glyph(seed, ci, line, s / cell_w - ci, ty / cell_h, cell_w, footprint);
}

Vec3 Poster(uint32_t seed, double s, double t, double w, double h, double fp) {
  // s from left, t from the bottom; metres.
  const Vec3 frame(0.92, 0.92, 0.9);
  const double border = 0.03;
  if (s < border || t < border || s > w - border || t > h - border) return frame;
  const Vec3 bg = HashColor(seed, 0.3, 0.9, 0.45, 0.95);
  const Vec3 ink = HashColor(seed + 5, 0.2, 1.0, 0.05, 0.35);
  const double top = h - t;  // from the top
  const double title_h = std::min(0.16, h * 0.13);
  if (top < border + title_h + 0.04) {
    const double c =
        TextBlock(seed + 11, s - border - 0.04, top - border - 0.03, w - 2 * border - 0.08, title_h, 0.1, fp);
    return Mix(bg, ink, c);
  }
  const double img_bottom = h * 0.35;
  if (t > img_bottom) {
    // "Photo": two colours mixed by multi-scale noise, plus discs.
    const Vec3 c1 = HashColor(seed + 21, 0.2, 1.0, 0.2, 1.0), c2 = HashColor(seed + 22, 0.2, 1.0, 0.1, 0.9);
    const double n = Fbm(seed + 23, s, t, 0.35, 5, fp, 0.6);
    Vec3 c = Mix(c1, c2, std::clamp((n - 0.5) * 2.5 + 0.5, 0.0, 1.0));
    for (int k = 0; k < 4; ++k) {
      const uint32_t hk = Hash3(seed, 31, static_cast<uint32_t>(k));
      const double cx = border + (w - 2 * border) * HashUnit(hk), cy = img_bottom + (h - img_bottom) * HashUnit(hk + 1);
      const double r = 0.05 + 0.12 * HashUnit(hk + 2);
      const double d = std::hypot(s - cx, t - cy);
      const double cov = std::clamp((r - d) / std::max(fp, 1e-4) + 0.5, 0.0, 1.0);
      c = Mix(c, HashColor(hk + 3, 0.5, 1.0, 0.3, 1.0), cov);
    }
    return c;
  }
  const double c =
      TextBlock(seed + 41, s - border - 0.04, img_bottom - t - 0.02, w - 2 * border - 0.08, 0.05, 0.025, fp);
  return Mix(bg * 0.9 + Vec3::Constant(0.1), ink, c);
}

Vec3 Sign(uint32_t seed, double s, double t, double w, double h, double fp) {
  const double pick = HashUnit(seed);
  const Vec3 bg = pick < 0.4 ? Vec3(0.05, 0.12, 0.35) : pick < 0.7 ? Vec3(0.05, 0.3, 0.12) : Vec3(0.08, 0.08, 0.08);
  const Vec3 fg = HashUnit(seed + 1) < 0.7 ? Vec3(0.95, 0.95, 0.95) : Vec3(0.98, 0.8, 0.1);
  const double pad = h * 0.15;
  // Pictogram square at the left end.
  if (s > pad && s < pad + (h - 2 * pad) && t > pad && t < h - pad) {
    const double q = (s - pad) / (h - 2 * pad), r = (t - pad) / (h - 2 * pad);
    const int qx = static_cast<int>(q * 4), ry = static_cast<int>(r * 4);
    return (Hash3(seed, 7, static_cast<uint32_t>(qx + 4 * ry)) & 1U) ? fg : bg * 1.6;
  }
  const double x0 = h + pad;
  const double c = TextBlock(seed + 3, s - x0, (h - t) - pad, w - x0 - pad, h - 2 * pad, h, fp);
  return Mix(bg, fg, c);
}

// Stone-like block pattern with mortar; (u, v) metres.
Vec3 Blocks(uint32_t seed, double u, double v, double bw, double bh, const Vec3& base, double variation,
            const Vec3& mortar, double mortar_hw, double fp) {
  const int row = FloorInt(v / bh);
  const double uu = u + (row & 1 ? bw * 0.5 : 0.0);
  const int col = FloorInt(uu / bw);
  const uint32_t h = Hash3(seed, static_cast<uint32_t>(col), static_cast<uint32_t>(row));
  const Vec3 tone = HashColor(h, 0.0, 0.35, 0.0, 1.0);
  Vec3 c = Mix(base, base.cwiseProduct(Vec3::Constant(0.6) + 0.8 * tone), variation);
  const double n = Fbm(seed ^ h, u, v, 0.25, 5, fp, 0.55);
  c *= 0.75 + 0.5 * n;
  const double cov =
      std::max(LineCoverage(GridDistance(uu, bw), mortar_hw, fp), LineCoverage(GridDistance(v, bh), mortar_hw, fp));
  return Mix(c, mortar, cov);
}

Vec3 ShopFront(uint32_t seed, double u, double v, double fp) {
  if (v < 0.35) return Vec3(0.18, 0.17, 0.16) * (0.8 + 0.4 * Fbm(seed, u, v, 0.2, 4, fp));
  if (v > 2.6 && v < 3.2) {
    const Vec3 band = HashColor(seed + 3, 0.5, 0.9, 0.3, 0.7);
    const double c = TextBlock(seed + 4, u - std::floor(u / 6.0) * 6.0 - 0.3, 3.1 - v, 5.0, 0.4, 0.5, fp);
    return Mix(band, Vec3(0.97, 0.97, 0.95), c);
  }
  if (v >= 3.2) return Vec3(0.62, 0.6, 0.58) * (0.85 + 0.3 * Fbm(seed + 9, u, v, 0.6, 4, fp));
  // Window: mullions, shelves with goods, tinted glass.
  const double mullion = LineCoverage(GridDistance(u, 1.5), 0.03, fp);
  const double shelf_pitch = 0.45;
  const int shelf = FloorInt((v - 0.35) / shelf_pitch);
  const double sv = (v - 0.35) - shelf * shelf_pitch;
  Vec3 c = Vec3(0.12, 0.16, 0.2);
  if (sv < 0.03) {
    c = Vec3(0.7, 0.7, 0.72);
  } else if (sv < 0.36) {
    // Goods of random widths along the shelf.
    const double item_w = 0.12 + 0.16 * HashUnit(Hash3(seed, 5, static_cast<uint32_t>(shelf)));
    const int item = FloorInt(u / item_w);
    const uint32_t hi = Hash3(seed, static_cast<uint32_t>(shelf), static_cast<uint32_t>(item));
    const double item_h = 0.12 + 0.22 * HashUnit(hi);
    if (sv - 0.03 < item_h && (hi & 3U) != 0) {
      c = HashColor(hi + 1, 0.3, 1.0, 0.25, 0.95);
      const double label = (sv - 0.03 > item_h * 0.4 && sv - 0.03 < item_h * 0.6) ? 1.0 : 0.0;
      c = Mix(c, Vec3(0.95, 0.95, 0.9), label * 0.7);
      c *= 0.85 + 0.3 * Fbm(hi, u, v, 0.08, 3, fp);
    }
  }
  // Reflections on the glass.
  c = c * 0.85 + Vec3::Constant(0.12 * Fbm(seed + 7, u * 0.5, v, 0.8, 3, fp));
  return Mix(c, Vec3(0.55, 0.55, 0.58), mullion);
}

Vec3 MaterialAlbedo(const StaticHit& hit, double u, double v) {
  const double fp = hit.footprint;
  const uint32_t seed = hit.seed;
  switch (hit.material) {
    case Material::kFloorTiles: {
      const double tile = 0.6;
      const int ti = FloorInt(u / tile), tj = FloorInt(v / tile);
      const uint32_t h = Hash3(seed, static_cast<uint32_t>(ti), static_cast<uint32_t>(tj));
      static const Vec3 palette[4] = {{0.78, 0.74, 0.68}, {0.62, 0.6, 0.58}, {0.82, 0.8, 0.77}, {0.42, 0.4, 0.4}};
      Vec3 c = palette[(h >> 3) % 4] * (0.85 + 0.3 * HashUnit(h));
      const double marble = Fbm(seed + (h & 0xFFU), u, v, 0.45, 6, fp, 0.6);
      c *= 0.7 + 0.6 * marble;
      const double grout =
          std::max(LineCoverage(GridDistance(u, tile), 0.008, fp), LineCoverage(GridDistance(v, tile), 0.008, fp));
      return Mix(c, Vec3(0.22, 0.21, 0.2), grout);
    }
    case Material::kCeiling: {
      const double grid =
          std::max(LineCoverage(GridDistance(u, 0.6), 0.012, fp), LineCoverage(GridDistance(v, 1.2), 0.012, fp));
      const Vec3 c = Vec3(0.8, 0.8, 0.78) * (0.9 + 0.2 * Fbm(seed, u, v, 0.3, 4, fp));
      return Mix(c, Vec3(0.45, 0.45, 0.47), grid);
    }
    case Material::kPlainWall: {
      // Low texture on purpose: paint with a barely visible mottle.
      const Vec3 paint = HashColor(seed, 0.05, 0.25, 0.7, 0.85);
      return paint * (0.98 + 0.04 * Fbm(seed, u, v, 1.5, 2, fp));
    }
    case Material::kPanelWall: {
      const int panel = FloorInt(u / 1.2), row = FloorInt(v / 0.9);
      const uint32_t h = Hash3(seed, static_cast<uint32_t>(panel), static_cast<uint32_t>(row));
      const Vec3 base = HashColor(seed, 0.1, 0.4, 0.55, 0.8);
      Vec3 c = base * (0.8 + 0.4 * HashUnit(h));
      c *= 0.65 + 0.7 * Fbm(seed ^ h, u, v, 0.3, 6, fp, 0.6);
      const double seam =
          std::max(LineCoverage(GridDistance(u, 1.2), 0.01, fp), LineCoverage(GridDistance(v, 0.9), 0.01, fp));
      return Mix(c, base * 0.35, seam);
    }
    case Material::kStoneWall:
      return Blocks(seed, u, v, 0.45, 0.25, HashColor(seed, 0.1, 0.35, 0.55, 0.8), 0.8, Vec3(0.35, 0.33, 0.3), 0.008,
                    fp);
    case Material::kShopFront:
      return ShopFront(seed, u, v, fp);
    case Material::kPillar: {
      const Vec3 base = HashColor(seed, 0.0, 0.2, 0.55, 0.85);
      return Blocks(seed, u, v, 0.6, 0.5, base, 0.5, base * 0.5, 0.006, fp);
    }
    case Material::kWood: {
      const double grain = Fbm(seed, u * 0.15, v * 3.0, 0.25, 5, fp * 0.5, 0.6);
      const double plank = LineCoverage(GridDistance(v + u * 0.0, 0.12), 0.005, fp);
      const Vec3 c = Vec3(0.55, 0.36, 0.2) * (0.65 + 0.7 * grain);
      return Mix(c, Vec3(0.2, 0.12, 0.07), plank);
    }
    case Material::kMetal: {
      // Brushed steel with a yellow/black hazard band near the top.
      const double brushed = Fbm(seed, u * 6.0, v * 0.3, 0.3, 4, fp, 0.6);
      if (hit.axis != 2 && hit.point.z() > hit.box_max.z() - 0.12 && hit.point.z() < hit.box_max.z() - 0.04) {
        const double diag = (u + hit.point.z()) / 0.06;
        return (FloorInt(diag) & 1) ? Vec3(0.95, 0.8, 0.1) : Vec3(0.08, 0.08, 0.08);
      }
      return Vec3(0.55, 0.57, 0.6) * (0.7 + 0.6 * brushed);
    }
    case Material::kKiosk: {
      const Vec3 base = HashColor(seed, 0.4, 0.8, 0.4, 0.8);
      const double stripe = std::fmod(std::fabs(v), 0.6) < 0.08 ? 1.0 : 0.0;
      return Mix(base * (0.8 + 0.4 * Fbm(seed, u, v, 0.3, 5, fp)), Vec3(0.9, 0.9, 0.88), stripe);
    }
    case Material::kConcrete:
      return Vec3(0.55, 0.54, 0.52) * (0.6 + 0.8 * Fbm(seed, u, v, 0.3, 6, fp, 0.65));
    case Material::kStep: {
      Vec3 c = Vec3(0.5, 0.5, 0.5) * (0.6 + 0.8 * Fbm(seed, u, v, 0.3, 6, fp, 0.6));
      // Yellow safety nosing along each step's front edge (top face and riser).
      const bool top = hit.axis == 2 && hit.sign > 0 && hit.point.x() < hit.box_min.x() + 0.06;
      const bool riser = hit.axis == 0 && hit.sign < 0 && hit.point.z() > hit.box_max.z() - 0.04;
      if (top || riser) c = Vec3(0.9, 0.75, 0.1) * (0.85 + 0.3 * Fbm(seed + 1, u, v, 0.1, 3, fp));
      return c;
    }
  }
  return Vec3::Constant(0.5);
}

}  // namespace

SurfaceColor ShadeStatic(const StaticHit& hit) {
  int ua, va;
  FaceUvAxes(hit.axis, &ua, &va);
  const double u = hit.point[ua], v = hit.point[va];
  SurfaceColor out;
  if (hit.decals) {
    for (const Decal& d : *hit.decals) {
      if (d.axis != hit.axis || d.sign != hit.sign) continue;
      if (u < d.u0 || u > d.u1 || v < d.v0 || v > d.v1) continue;
      if (d.kind == 2) {
        out.albedo = Vec3(0.95, 0.95, 0.9);
        out.emission = 0.35;
        return out;
      }
      // Mirror s on faces seen from the negative side so text reads left to right.
      const double s = (hit.sign > 0) == (hit.axis != 1) ? u - d.u0 : d.u1 - u;
      out.albedo = d.kind == 0 ? Poster(d.seed, s, v - d.v0, d.u1 - d.u0, d.v1 - d.v0, hit.footprint)
                               : Sign(d.seed, s, v - d.v0, d.u1 - d.u0, d.v1 - d.v0, hit.footprint);
      return out;
    }
  }
  // Bottom faces of boxes never show; top faces use the horizontal (u, v).
  out.albedo = MaterialAlbedo(hit, u, v);
  return out;
}

Eigen::Vector3d ShadePerson(uint32_t seed, Clothing clothing, const Eigen::Vector3d& q, double fp) {
  switch (clothing) {
    case Clothing::kSkin:
    case Clothing::kHair: {
      static const Vec3 tones[5] = {
          {0.95, 0.78, 0.65}, {0.85, 0.64, 0.5}, {0.7, 0.5, 0.36}, {0.5, 0.34, 0.24}, {0.35, 0.24, 0.17}};
      Vec3 skin = tones[Hash32(seed + 1) % 5];
      if (clothing == Clothing::kHair) {
        // q relative to the head centre: hair on top and at the back.
        const double r = q.norm() + 1e-9;
        const bool hair = q.z() > 0.25 * r || (q.z() > -0.5 * r && q.x() < -0.2 * r);
        if (hair) {
          static const Vec3 hairs[4] = {{0.08, 0.06, 0.05}, {0.25, 0.16, 0.08}, {0.6, 0.5, 0.3}, {0.5, 0.5, 0.5}};
          return hairs[Hash32(seed + 2) % 4] * (0.8 + 0.4 * Fbm(seed + 3, q.y() * 3, q.z() * 3, 0.05, 3, fp));
        }
        // Eyes and mouth as dark marks on the front.
        if (q.x() > 0.6 * r) {
          const bool eye = std::fabs(q.z() - 0.15 * r) < 0.08 * r && std::fabs(std::fabs(q.y()) - 0.35 * r) < 0.12 * r;
          const bool mouth = std::fabs(q.z() + 0.4 * r) < 0.06 * r && std::fabs(q.y()) < 0.25 * r;
          if (eye || mouth) return skin * 0.3;
        }
      }
      return skin * (0.92 + 0.16 * Fbm(seed + 4, q.x() + q.y(), q.z(), 0.08, 3, fp));
    }
    case Clothing::kShirt: {
      const Vec3 c1 = HashColor(seed + 10, 0.2, 0.9, 0.25, 0.95), c2 = HashColor(seed + 11, 0.1, 0.9, 0.15, 0.95);
      const uint32_t pattern = Hash32(seed + 12) % 4;
      double t = 0.0;
      const double around = std::atan2(q.y(), q.x()) * 0.15;
      if (pattern == 1) t = LineCoverage(GridDistance(q.z(), 0.08), 0.02, fp);
      if (pattern == 2) t = (FloorInt(q.z() / 0.07) + FloorInt((around + q.y()) / 0.07)) & 1 ? 1.0 : 0.0;
      if (pattern == 3) t = Fbm(seed + 13, q.y() + around, q.z(), 0.12, 4, fp) > 0.55 ? 1.0 : 0.0;
      return Mix(c1, c2, t) * (0.85 + 0.3 * Fbm(seed + 14, q.x() + q.y(), q.z(), 0.05, 3, fp));
    }
    case Clothing::kTrousers: {
      static const Vec3 cols[5] = {
          {0.1, 0.12, 0.25}, {0.08, 0.08, 0.08}, {0.55, 0.48, 0.35}, {0.35, 0.35, 0.37}, {0.2, 0.3, 0.5}};
      return cols[Hash32(seed + 20) % 5] * (0.8 + 0.4 * Fbm(seed + 21, q.x() + q.y(), q.z(), 0.06, 4, fp));
    }
    case Clothing::kShoes:
      return (Hash32(seed + 30) % 3 == 0 ? Vec3(0.85, 0.85, 0.85) : Vec3(0.12, 0.1, 0.09)) *
             (0.9 + 0.2 * Fbm(seed + 31, q.x(), q.y() + q.z(), 0.03, 2, fp));
  }
  return Vec3::Constant(0.5);
}

}  // namespace dnd::synth
