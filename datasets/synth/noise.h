#pragma once
// Deterministic hashing and band-limited value noise for the synthetic venue's
// procedural textures. Everything is a pure function of its integer / real
// arguments, so a pixel's colour depends only on (seed, frame, pixel) and not on
// thread scheduling: the same seed gives the same bytes.
#include <cmath>
#include <cstdint>

namespace dnd::synth {

// 32-bit integer finaliser (lowbias32, C. Wellons): good avalanche, cheap.
inline uint32_t Hash32(uint32_t x) {
  x ^= x >> 16;
  x *= 0x7feb352dU;
  x ^= x >> 15;
  x *= 0x846ca68bU;
  x ^= x >> 16;
  return x;
}
inline uint32_t HashCombine(uint32_t a, uint32_t b) {
  return Hash32(a ^ (Hash32(b) + 0x9e3779b9U + (a << 6) + (a >> 2)));
}
inline uint32_t Hash3(uint32_t a, uint32_t b, uint32_t c) { return HashCombine(HashCombine(a, b), c); }
inline uint32_t Hash4(uint32_t a, uint32_t b, uint32_t c, uint32_t d) { return HashCombine(Hash3(a, b, c), d); }
// Uniform in [0, 1).
inline double HashUnit(uint32_t h) { return static_cast<double>(h) * (1.0 / 4294967296.0); }

// Floor to int for lattice coordinates (texture space stays within +-2^30).
inline int FloorInt(double v) { return static_cast<int>(std::floor(v)); }

inline double SmoothStep01(double t) { return t * t * (3.0 - 2.0 * t); }

// 2D value noise in [0, 1] on the unit lattice.
inline double ValueNoise(uint32_t seed, double x, double y) {
  const int ix = FloorInt(x), iy = FloorInt(y);
  const double fx = SmoothStep01(x - ix), fy = SmoothStep01(y - iy);
  const uint32_t ux = static_cast<uint32_t>(ix), uy = static_cast<uint32_t>(iy);
  // One finaliser per lattice point (the multiplications decorrelate the axes).
  auto lattice = [seed](uint32_t a, uint32_t b) {
    return HashUnit(Hash32(a * 0x8da6b343U ^ b * 0xd8163841U ^ seed * 0xcb1ab31fU));
  };
  const double v00 = lattice(ux, uy);
  const double v10 = lattice(ux + 1, uy);
  const double v01 = lattice(ux, uy + 1);
  const double v11 = lattice(ux + 1, uy + 1);
  const double a = v00 + (v10 - v00) * fx;
  const double b = v01 + (v11 - v01) * fx;
  return a + (b - a) * fy;
}

// Multi-octave value noise (fBm) in about [0, 1], band-limited to the pixel
// footprint: octaves whose wavelength is below two footprints are faded out (their
// mean, 0.5, is used instead) so that distant surfaces do not alias into
// view-dependent speckle, which would make SIFT features unstable across views.
// `base_wavelength` and `footprint` are in metres.
inline double Fbm(uint32_t seed, double u, double v, double base_wavelength, int octaves, double footprint,
                  double gain = 0.5) {
  double sum = 0.0, norm = 0.0, amp = 1.0, wavelength = base_wavelength;
  for (int o = 0; o < octaves; ++o) {
    const double visibility = std::fmin(1.0, std::fmax(0.0, wavelength / (2.0 * footprint) - 1.0));
    const double n = visibility > 0.0 ? ValueNoise(seed + 7919U * o, u / wavelength, v / wavelength) : 0.5;
    sum += amp * (0.5 + (n - 0.5) * visibility);
    norm += amp;
    amp *= gain;
    wavelength *= 0.5;
  }
  return sum / norm;
}

// Coverage in [0,1] of a line of half-width `half_width` at signed distance `dist`
// seen through a pixel of size `footprint` (box-filtered, so thin grout lines fade
// to their average instead of flickering).
inline double LineCoverage(double dist, double half_width, double footprint) {
  const double fp = std::fmax(footprint, 1e-6);
  const double lo = std::fabs(dist) - half_width;
  // Fraction of a box of width fp centred at |dist| that lies within the line.
  const double c = std::fmin(1.0, std::fmax(0.0, 0.5 - lo / fp));
  return std::fmin(c, 2.0 * half_width / fp);
}

// Small deterministic generator for scene construction (splitmix64); not used per pixel.
class Rng {
 public:
  explicit Rng(uint64_t seed) : state_(seed ^ 0x2545F4914F6CDD1DULL) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
  }
  double Uniform() { return static_cast<double>(Next() >> 11) * (1.0 / 9007199254740992.0); }
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  int UniformInt(int lo, int hi_inclusive) {
    return lo + static_cast<int>(Next() % static_cast<uint64_t>(hi_inclusive - lo + 1));
  }
  uint32_t NextU32() { return static_cast<uint32_t>(Next() >> 32); }

 private:
  uint64_t state_;
};

}  // namespace dnd::synth
