#include "datasets/synth/camera_runs.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "datasets/synth/noise.h"

namespace dnd::synth {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Gauss(Rng& rng) {
  const double u1 = rng.Uniform() + 1e-12, u2 = rng.Uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * kPi * u2);
}

// Point and heading at arc length s along a rectangle with rounded corners,
// travelled counter-clockwise from the start of its bottom edge.
void RoundedLoop(const Eigen::AlignedBox2d& box, double rc, double s, Eigen::Vector2d* p, double* heading) {
  const double x0 = box.min().x(), y0 = box.min().y(), x1 = box.max().x(), y1 = box.max().y();
  const double lx = x1 - x0 - 2 * rc, ly = y1 - y0 - 2 * rc, arc = 0.5 * kPi * rc;
  const double perimeter = 2 * lx + 2 * ly + 4 * arc;
  s = std::fmod(s, perimeter);
  if (s < 0) s += perimeter;
  const double seg[8] = {lx, arc, ly, arc, lx, arc, ly, arc};
  const Eigen::Vector2d starts[4] = {{x0 + rc, y0}, {x1, y0 + rc}, {x1 - rc, y1}, {x0, y1 - rc}};
  const Eigen::Vector2d centres[4] = {{x1 - rc, y0 + rc}, {x1 - rc, y1 - rc}, {x0 + rc, y1 - rc}, {x0 + rc, y0 + rc}};
  for (int k = 0; k < 8; ++k) {
    if (s <= seg[k] || k == 7) {
      const int side = k / 2;
      const double base_heading = side * 0.5 * kPi;
      if (k % 2 == 0) {
        *heading = base_heading;
        *p = starts[side] + s * Eigen::Vector2d(std::cos(base_heading), std::sin(base_heading));
      } else {
        const double a = base_heading - 0.5 * kPi + s / std::max(rc, 1e-9);
        *p = centres[side] + rc * Eigen::Vector2d(std::cos(a), std::sin(a));
        *heading = a + 0.5 * kPi;
      }
      return;
    }
    s -= seg[k];
  }
}

double LoopPerimeter(const Eigen::AlignedBox2d& box, double rc) {
  return 2 * (box.sizes().x() - 2 * rc) + 2 * (box.sizes().y() - 2 * rc) + 2 * kPi * rc;
}

Eigen::Vector2d RandomFreePoint(const Venue& venue, Rng& rng, double clearance) {
  const Eigen::AlignedBox2d& w = venue.walkable;
  for (int attempt = 0; attempt < 2000; ++attempt) {
    const Eigen::Vector2d p(rng.Uniform(w.min().x(), w.max().x()), rng.Uniform(w.min().y(), w.max().y()));
    if (venue.IsFree(p, clearance)) return p;
  }
  return venue.mapping_loop.min();
}

// How far one can see horizontally from p along heading before an obstacle or wall.
double FreeDistance(const Venue& venue, const Eigen::Vector2d& p, double heading) {
  const Eigen::Vector2d dir(std::cos(heading), std::sin(heading));
  double d = 0.0;
  while (d < 60.0 && venue.IsFree(p + d * dir, 0.3)) d += 0.2;
  return d;
}

// A heading with a long view (handheld users look along the hall, not at a wall
// at arm's length): random among those seeing at least 60 % of the best.
double OpenHeading(const Venue& venue, const Eigen::Vector2d& p, Rng& rng) {
  double dist[24], best = 0.0;
  for (int k = 0; k < 24; ++k) best = std::max(best, dist[k] = FreeDistance(venue, p, 2 * kPi * k / 24));
  for (int attempt = 0; attempt < 100; ++attempt) {
    const int k = rng.UniformInt(0, 23);
    if (dist[k] >= 0.6 * best) return 2 * kPi * k / 24 + rng.Uniform(-0.1, 0.1);
  }
  return 0.0;
}

}  // namespace

Rigid3d LookPose(const Eigen::Vector3d& center, double yaw, double pitch, double roll) {
  const Eigen::Vector3d f(std::cos(pitch) * std::cos(yaw), std::cos(pitch) * std::sin(yaw), std::sin(pitch));
  const Eigen::Vector3d r0 = f.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d d0 = f.cross(r0);
  const Eigen::Vector3d r = std::cos(roll) * r0 + std::sin(roll) * d0;
  const Eigen::Vector3d d = f.cross(r);
  Eigen::Matrix3d world_from_cam;
  world_from_cam.col(0) = r;
  world_from_cam.col(1) = d;
  world_from_cam.col(2) = f;
  const Eigen::Matrix3d cam_from_world = world_from_cam.transpose();
  return Rigid3d(Eigen::Quaterniond(cam_from_world), -cam_from_world * center);
}

std::vector<CameraFrame> MappingRun(const Venue& venue, int frames, double fps, uint64_t seed) {
  Rng rng(seed ^ 0x3A9B1C0FFEEULL);
  const double rc = 1.0;
  const double perimeter = LoopPerimeter(venue.mapping_loop, rc);
  const double start = rng.Uniform(0.0, perimeter);
  std::vector<CameraFrame> out;
  for (int i = 0; i < frames; ++i) {
    Eigen::Vector2d p;
    double heading;
    RoundedLoop(venue.mapping_loop, rc, start + perimeter * i / frames, &p, &heading);
    // Sweep the heading so that both sides and the way ahead are covered.
    // Biased towards the hall's interior (left of the counter-clockwise loop),
    // where views are long, while still grazing the outer walls.
    const double yaw = heading + 0.25 + 0.75 * std::sin(2.0 * kPi * i / 12.0);
    const double pitch = -0.05 + 0.04 * std::sin(2.0 * kPi * i / 17.0);
    const double roll = 0.01 * std::sin(2.0 * kPi * i / 7.0);
    CameraFrame f;
    f.image_path = fmt::format("map/{:06d}.png", i);
    f.time_s = i / fps;
    f.timestamp = static_cast<int64_t>(std::llround(f.time_s * 1e6));
    f.cam_from_world = LookPose(Eigen::Vector3d(p.x(), p.y(), 1.1 + 0.01 * std::sin(0.7 * i)), yaw, pitch, roll);
    out.push_back(f);
  }
  return out;
}

std::vector<CameraFrame> QueryRuns(const Venue& venue, int frames, int frames_per_run, uint64_t seed) {
  Rng rng(seed ^ 0x9E7A11C0DEULL);
  std::vector<CameraFrame> out;
  const int runs = (frames + frames_per_run - 1) / frames_per_run;
  for (int r = 0; r < runs; ++r) {
    Eigen::Vector2d p = RandomFreePoint(venue, rng, 0.8);
    double heading = OpenHeading(venue, p, rng);
    const double look = rng.Uniform(-0.35, 0.35);
    const double height = rng.Uniform(1.4, 1.8);
    const double pitch0 = rng.Uniform(-0.25, 0.08);
    const int n = std::min(frames_per_run, frames - r * frames_per_run);
    for (int i = 0; i < n; ++i) {
      if (i > 0) {
        const double step = rng.Uniform(0.35, 0.65);
        for (int attempt = 0; attempt < 9; ++attempt) {
          const Eigen::Vector2d q = p + step * Eigen::Vector2d(std::cos(heading), std::sin(heading));
          if (venue.SegmentFree(p, q, 0.7)) {
            p = q;
            break;
          }
          heading += 0.7;
        }
        // Keep looking along the open hall.
        if (FreeDistance(venue, p, heading + look) < 4.0) heading = OpenHeading(venue, p, rng) - look;
        heading += 0.1 * Gauss(rng);
      }
      CameraFrame f;
      f.image_path = fmt::format("q{:02d}/{:06d}.png", r, i);
      f.time_s = 500.0 + 37.0 * r + 0.5 * i;
      f.timestamp = static_cast<int64_t>(std::llround(f.time_s * 1e6));
      const double yaw = heading + look + 0.08 * Gauss(rng);
      f.cam_from_world = LookPose(Eigen::Vector3d(p.x(), p.y(), height + 0.03 * Gauss(rng)), yaw,
                                  pitch0 + 0.04 * Gauss(rng), 0.04 * Gauss(rng));
      out.push_back(f);
    }
  }
  return out;
}

std::vector<CameraFrame> TrainSequence(const Venue& venue, int sequence, int frames, double fps, uint64_t seed) {
  Rng rng(seed ^ (0x7EA1A5EULL + 7919ULL * static_cast<uint64_t>(sequence)));
  Eigen::Vector2d p = RandomFreePoint(venue, rng, 0.8);
  double heading = OpenHeading(venue, p, rng), omega = 0.0;
  const double speed = rng.Uniform(0.9, 1.3), height = rng.Uniform(1.45, 1.75);
  const int64_t period_us = static_cast<int64_t>(std::llround(1e6 / fps));
  const int64_t base_us = (2000 + 100 * static_cast<int64_t>(sequence)) * 1000000LL;
  double target = heading;
  bool has_target = false, blocked = false;
  std::vector<CameraFrame> out;
  for (int i = 0; i < frames; ++i) {
    CameraFrame f;
    f.timestamp = base_us + i * period_us;
    f.time_s = f.timestamp * 1e-6;
    const double t = i * period_us * 1e-6;
    if (i > 0) {
      const double dt = period_us * 1e-6;
      if (blocked || FreeDistance(venue, p, heading) < 3.5) {
        // Steer smoothly towards an open direction, as a walker avoiding a wall
        // would (a new one whenever the way is blocked).
        if (!has_target || blocked) {
          target = OpenHeading(venue, p, rng);
          has_target = true;
        }
        const double diff = std::remainder(target - heading, 2 * kPi);
        omega = std::clamp(2.5 * diff, -1.5, 1.5);
      } else {
        has_target = false;
        omega = std::clamp(omega * 0.9 + 0.4 * Gauss(rng) * std::sqrt(dt), -0.5, 0.5);
      }
      heading += omega * dt;
      const Eigen::Vector2d q = p + speed * dt * Eigen::Vector2d(std::cos(heading), std::sin(heading));
      blocked = !venue.IsFree(q, 0.7);
      if (!blocked) p = q;
    }
    f.image_path = fmt::format("seq{:02d}/{:06d}.png", sequence, i);
    const double yaw = heading + 0.12 * std::sin(2 * kPi * 0.3 * t);
    const double z = height + 0.015 * std::sin(2 * kPi * 1.8 * t);
    f.cam_from_world = LookPose(Eigen::Vector3d(p.x(), p.y(), z), yaw, -0.08 + 0.02 * std::sin(2 * kPi * 1.8 * t + 1.0),
                                0.02 * std::sin(2 * kPi * 0.9 * t));
    out.push_back(f);
  }
  return out;
}

}  // namespace dnd::synth
