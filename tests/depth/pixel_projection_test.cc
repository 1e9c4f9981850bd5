// The depth prior's inlined projection (depth/internal/pixel_projection.h) gives the
// same bits as Camera::ImgFromCam for every model, its rounding is std::lround's,
// and the z-buffer keeps its tie order (nearest wins, equal depths go to the
// earlier point).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <random>

#include "depth/internal/pixel_projection.h"
#include "depth/reproject_map.h"

namespace dnd {
namespace {

bool SameBits(double a, double b) { return std::memcmp(&a, &b, sizeof a) == 0; }

TEST(PixelProjection, SameBitsAsImgFromCamForEveryModel) {
  const std::vector<Camera> cameras = {
      Camera::FromModel("SIMPLE_PINHOLE", 640, 480, {525, 319.5, 239.5}),
      Camera::FromModel("PINHOLE", 640, 480, {542.8, 542.6, 315.6, 237.8}),
      Camera::FromModel("SIMPLE_RADIAL", 640, 480, {525, 319.5, 239.5, -0.05}),
      Camera::FromModel("RADIAL", 640, 480, {525, 319.5, 239.5, -0.05, 0.01}),
      // Bonn's calibration, and TUM fr1's (strong tangential terms).
      Camera::FromModel("OPENCV", 640, 480,
                        {542.822841, 542.57687, 315.59352, 237.756098, 0.039903, -0.099343, -0.00073, -0.000144}),
      Camera::FromModel("OPENCV", 640, 480, {517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026}),
      Camera::FromModel("FULL_OPENCV", 640, 480,
                        {500, 500, 320, 240, 0.1, -0.05, 0.001, -0.002, 0.01, 0.02, -0.01, 0.005}),
  };
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> lateral(-4, 4), depth(0.1, 30);
  for (const Camera& camera : cameras) {
    const internal::PixelProjection project(camera);
    int differ = 0;
    for (int i = 0; i < 20000; ++i) {
      const Eigen::Vector3d point(lateral(rng), lateral(rng), depth(rng));
      const Eigen::Vector2d expected = camera.ImgFromCam(point), got = project(point);
      differ += !SameBits(expected.x(), got.x()) || !SameBits(expected.y(), got.y());
    }
    EXPECT_EQ(differ, 0) << camera.ToString();
  }
}

TEST(PixelProjection, RoundsAsLround) {
  const double cases[] = {0.0,
                          0.5,
                          -0.5,
                          1.5,
                          -1.5,
                          2.5,
                          -2.5,
                          0.49999999999999994,
                          -0.49999999999999994,
                          0.51,
                          -0.51,
                          639.5,
                          479.49999999999994,
                          -3.0000000000000004,
                          1e6 + 0.5};
  for (double x : cases) EXPECT_EQ(internal::RoundToPixel(x), std::lround(x)) << x;
  std::mt19937 rng(9);
  std::uniform_real_distribution<double> pixel(-700, 700);
  for (int i = 0; i < 100000; ++i) {
    const double x = pixel(rng);
    ASSERT_EQ(internal::RoundToPixel(x), std::lround(x)) << x;
  }
}

// Two map points at one position and a third nearer one beside them: the nearer
// wins its pixels, and between the two equal ones the earlier (lower index) wins,
// whichever colour it has.
TEST(PixelProjection, ZBufferTiesGoToTheEarlierPoint) {
  const Camera camera = Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5);
  auto point = [](const Eigen::Vector3f& p, uint8_t red) {
    MapPoint m;
    m.point_in_world = p;
    m.color << red, 0, 0;
    return m;
  };
  ReprojectOptions options;
  options.occlusion_footprint = 0;  // points alone, no footprints
  for (uint8_t first : {uint8_t{10}, uint8_t{200}}) {
    const uint8_t second = first == 10 ? 200 : 10;
    MapBundle map;
    map.points = {point({0, 0, 2}, first), point({0, 0, 2}, second), point({0.04f, 0, 1.9f}, 77)};
    const SparsePrior prior = MapReprojector(map).Reproject(camera, Rigid3d(), options);
    // (0, 0, 2) lands on pixel (31.5, 23.5) -> (32, 24); (0.04, 0, 1.9) on column 32.55 -> 33.
    EXPECT_FLOAT_EQ(prior.depth.at<float>(24, 31), 2.0f);
    EXPECT_EQ(prior.color.at<cv::Vec3b>(24, 31)[2], first);  // BGR
    EXPECT_EQ(prior.point_id.at<int>(24, 31), 0);
    EXPECT_FLOAT_EQ(prior.depth.at<float>(24, 32), 1.9f);  // both splats reach: the nearer wins
    EXPECT_EQ(prior.point_id.at<int>(24, 32), 2);
    EXPECT_EQ(prior.num_points, 2);
  }
}

}  // namespace
}  // namespace dnd
