#include "core/camera.h"

#include <gtest/gtest.h>

#include "core/error.h"

namespace dnd {
namespace {

// TUM fr1 colour camera as shipped in ../shared/data (FULL_OPENCV, strong k3).
Camera TumFr1() {
  return Camera::FromModel("FULL_OPENCV", 640, 480,
                           {517.3, 516.5, 318.6, 255.3, 0.2624, -0.9531, -0.0054, 0.0026, 1.1633, 0, 0, 0});
}

std::vector<Camera> AllModels() {
  return {
      Camera::FromModel("SIMPLE_PINHOLE", 640, 480, {500, 319.5, 239.5}),
      Camera::FromModel("PINHOLE", 640, 480, {510, 505, 320.2, 241.7}),
      Camera::FromModel("SIMPLE_RADIAL", 640, 480, {500, 319.5, 239.5, -0.08}),
      Camera::FromModel("RADIAL", 640, 480, {500, 319.5, 239.5, -0.1, 0.02}),
      Camera::FromModel("OPENCV", 640, 480, {510, 505, 320.2, 241.7, -0.2, 0.05, 0.001, -0.002}),
      Camera::FromModel("FULL_OPENCV", 640, 480, {510, 505, 320.2, 241.7, -0.2, 0.05, 0.001, -0.002, 0.01, 0.02, 0.001, 0.0005}),
      TumFr1(),
  };
}

TEST(Camera, ProjectUnprojectRoundTripOverTheImage) {
  for (const Camera& camera : AllModels()) {
    double worst = 0;
    for (int y = 0; y < camera.height; y += 8) {
      for (int x = 0; x < camera.width; x += 8) {
        const Eigen::Vector2d pixel(x, y);
        const Eigen::Vector3d ray = camera.CamFromImg(pixel);
        EXPECT_DOUBLE_EQ(ray.z(), 1.0);
        const Eigen::Vector2d back = camera.ImgFromCam(ray * 3.7);
        worst = std::max(worst, (back - pixel).norm());
      }
    }
    EXPECT_LT(worst, 1e-6) << camera.ToString();
  }
}

TEST(Camera, PinholeProjectionIsLinear) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 400, 320, 240);
  const Eigen::Vector2d p = camera.ImgFromCam(Eigen::Vector3d(1, -2, 4));
  EXPECT_NEAR(p.x(), 320 + 500 * 0.25, 1e-12);
  EXPECT_NEAR(p.y(), 240 - 400 * 0.5, 1e-12);
  EXPECT_FALSE(camera.HasDistortion());
  EXPECT_TRUE(TumFr1().HasDistortion());
}

TEST(Camera, JacobianMatchesFiniteDifferences) {
  for (const Camera& camera : AllModels()) {
    const Eigen::Vector3d point(0.3, -0.2, 2.5);
    Eigen::Matrix<double, 2, 3> J;
    camera.ImgFromCam(point, &J);
    for (int i = 0; i < 3; ++i) {
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d[i] = 1e-6;
      const Eigen::Vector2d numeric = (camera.ImgFromCam(point + d) - camera.ImgFromCam(point - d)) / 2e-6;
      EXPECT_NEAR((numeric - J.col(i)).norm(), 0.0, 1e-4) << camera.ToString() << " column " << i;
    }
  }
}

TEST(Camera, DistortionMovesPixelsAsExpected) {
  // TUM fr1 has barrel-type k1 > 0 but strong k2 < 0: a corner ray must not land
  // on its pinhole position, and the offset must be undone by CamFromImg.
  const Camera tum = TumFr1();
  const Eigen::Vector3d ray(0.5, 0.4, 1.0);
  Camera pinhole = Camera::Pinhole(640, 480, 517.3, 516.5, 318.6, 255.3);
  EXPECT_GT((tum.ImgFromCam(ray) - pinhole.ImgFromCam(ray)).norm(), 5.0);
}

TEST(Camera, ModelNamesAndParamCounts) {
  EXPECT_EQ(CameraModelToString(CameraModelFromString("OPENCV")), "OPENCV");
  EXPECT_EQ(CameraModelNumParams(CameraModel::kFullOpenCV), 12);
  EXPECT_THROW(CameraModelFromString("FISHEYE_FOO"), InputError);
  EXPECT_THROW(Camera::FromModel("PINHOLE", 640, 480, {1, 2, 3}), InputError);
  EXPECT_THROW(Camera::FromModel("PINHOLE", 0, 480, {1, 2, 3, 4}), InputError);
}

TEST(Camera, ParseCameraLineNamesFileAndLine) {
  const Camera c = ParseCameraLine("PINHOLE 640 480 535.4 539.2 320.1 247.6", "cam.txt", 1);
  EXPECT_EQ(c.model, CameraModel::kPinhole);
  EXPECT_DOUBLE_EQ(c.FocalY(), 539.2);
  try {
    ParseCameraLine("WEIRD 640 480 1 2 3", "cam.txt", 3);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("cam.txt:3"), std::string::npos) << e.what();
  }
  EXPECT_THROW(ParseCameraLine("PINHOLE 640 480 1 x 3 4", "cam.txt", 2), InputError);
}

TEST(Camera, ScaledKeepsRaysThroughPixelCentres) {
  const Camera camera = Camera::Pinhole(640, 480, 500, 500, 319.5, 239.5);
  const Camera half = camera.Scaled(320, 240);
  EXPECT_NEAR(half.FocalX(), 250, 1e-12);
  EXPECT_NEAR(half.PrincipalX(), 159.5, 1e-12);
  // The image centre stays the image centre.
  EXPECT_NEAR((half.CamFromImg({159.5, 119.5}) - camera.CamFromImg({319.5, 239.5})).norm(), 0, 1e-12);
}

}  // namespace
}  // namespace dnd
