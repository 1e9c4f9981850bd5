#pragma once
// CPU ray caster of the synthetic venue. One primary ray per pixel through the
// camera model (distortion included, via Camera::CamFromImg), the nearest hit
// among the static rectangles/boxes and the people's body parts, diffuse shading
// under the ceiling lamps. Per-frame screen-space binning (16x16 tiles, candidates
// sorted by nearest depth) keeps the cost to a handful of intersection tests per
// pixel. Rendering is parallel over tiles (TBB) and every pixel depends only on its
// own ray, so the output does not depend on the thread count.
#include <Eigen/Core>
#include <opencv2/core.hpp>
#include <vector>

#include "core/camera.h"
#include "core/rigid3.h"
#include "datasets/synth/people.h"
#include "datasets/synth/venue.h"

namespace dnd::synth {

struct RenderedView {
  cv::Mat radiance;  // CV_32FC3, linear RGB (not BGR), about [0, 1]
  cv::Mat depth;     // CV_32FC1 z-depth, metres (every pixel hits the closed hall)
  cv::Mat mask;      // CV_16UC1 person id of the nearest surface, 0 = static scene
};

class Renderer {
 public:
  // `venue` must outlive the renderer. `binning` = false tests every primitive at
  // every pixel (the brute-force baseline of the benchmark; same images).
  Renderer(const Venue* venue, const Camera& camera, bool binning = true);

  const Camera& camera() const { return camera_; }
  // Diffuse irradiance at a world point for a unit normal (lamps + ambient),
  // interpolated from a precomputed grid: a function of (x, n) only, so static
  // surfaces look the same from every view.
  double Irradiance(const Eigen::Vector3d& x, const Eigen::Vector3d& n) const;

  // Renders the venue and the given people (already posed for this instant).
  RenderedView Render(const Rigid3d& cam_from_world, const std::vector<PersonState>& people) const;

 private:
  const Venue* venue_;
  Camera camera_;
  bool binning_ = true;
  int tiles_x_ = 0, tiles_y_ = 0;
  std::vector<Eigen::Vector2d> rays_;         // normalised (x/z, y/z) per pixel
  std::vector<Eigen::Vector4d> tile_bounds_;  // min x, min y, max x, max y of rays per tile
  int light_dims_[3] = {0, 0, 0};
  std::vector<float> light_grid_;  // 6 axis irradiances per grid node
};

// Converts linear radiance to an 8-bit BGR image with a gain (exposure) and
// Gaussian noise of `noise_sigma` levels drawn from hash(seed, frame_key, pixel).
cv::Mat ToBgr8(const cv::Mat& radiance, double gain, double noise_sigma, uint32_t seed, uint32_t frame_key);

}  // namespace dnd::synth
