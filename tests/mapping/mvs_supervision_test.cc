// The MVS depth maps written as a kapture for the venue network (issue 20: image-only
// maps have no sensor depth to learn the venue from): depth carried from the MVS
// working camera (undistorted, downscaled) to the recording's distorted camera.
#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "mapping/internal/mvs_supervision.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

// A plane tilted about the camera's y axis: z = d / (n . ray) along a ray (x, y, 1).
double PlaneDepth(const Eigen::Vector3d& ray) {
  const Eigen::Vector3d n = Eigen::Vector3d(0.4, 0.1, 1.0).normalized();
  return 2.0 * n.z() / n.dot(ray);  // 2 m on the optical axis
}

TEST(MvsDepthKapture, CarriesTheWorkingViewsDepthToTheDistortedCameraAtTheWorkingSize) {
  const fs::path root = test::MakeTempDir("mvs_supervision");
  const fs::path recording = root / "recording";
  // A recording of three images from one radially distorted camera; the middle one
  // has no MVS view (e.g. not registered).
  const Camera camera = Camera::FromModel("OPENCV", 320, 240, {260, 255, 161.5, 118.5, -0.25, 0.08, 0.001, -0.002});
  Kapture kapture;
  kapture.sensors["cam"] = KaptureSensor{"cam", "cam", "camera", camera};
  for (int k = 0; k < 3; ++k) kapture.records_camera.push_back({k * 100, "cam", "seq/" + std::to_string(k) + ".png"});
  fs::create_directories(recording / "masks");
  std::vector<internal::BuildImage> images(3);
  for (int k = 0; k < 3; ++k) {
    images[k].record = &kapture.records_camera[k];
    images[k].image_path = RecordPath(recording, kapture.records_camera[k]);
    WriteImage(images[k].image_path.string(), cv::Mat(240, 320, CV_8UC3, cv::Scalar(k, k, k)));
  }
  // The MVS working camera: pinhole, half the resolution, a little narrower than
  // the distorted image's corners reach, so those corners get no depth.
  const Camera working = Camera::Pinhole(160, 120, 130, 127.5, 80.5, 59.5);
  MvsResult mvs;
  for (int k = 0; k < 2; ++k) {
    MvsViewResult view;
    view.camera = working;
    view.cam_from_world = Rigid3d(Eigen::Quaterniond::Identity(), Eigen::Vector3d(k, 0.5 * k, 0));
    view.depth = cv::Mat(120, 160, CV_32FC1);
    for (int v = 0; v < 120; ++v)
      for (int u = 0; u < 160; ++u) view.depth.at<float>(v, u) = static_cast<float>(PlaneDepth(working.CamFromImg({u, v})));
    view.depth.at<float>(60, 80) = 0;  // a pixel the consistency test emptied
    mvs.views.push_back(view);
  }
  const fs::path out = root / "mvs_depth";
  internal::WriteMvsDepthKapture(mvs, {0, -1, 1}, images, kapture, recording, out);

  const Kapture written = ReadKapture(out);
  ASSERT_EQ(written.records_camera.size(), 2u);
  ASSERT_EQ(written.records_depth.size(), 2u);
  EXPECT_EQ(written.Sensor("cam_depth").type, "depth");
  EXPECT_EQ(written.DepthRecordForImagePath("seq/1.png"), nullptr);
  EXPECT_TRUE(fs::is_directory(out / "masks"));
  int compared = 0, empty_corners = 0;
  for (int k : {0, 2}) {
    const std::string image = "seq/" + std::to_string(k) + ".png";
    // The pose is the view's (the map's), the image the recording's own file.
    const KaptureRecord* record = nullptr;
    for (const auto& r : written.records_camera)
      if (r.path == image) record = &r;
    ASSERT_NE(record, nullptr);
    const auto cam_from_world = written.CamFromWorld(*record);
    ASSERT_TRUE(cam_from_world.has_value());
    EXPECT_NEAR((cam_from_world->translation - mvs.views[k / 2].cam_from_world.translation).norm(), 0.0, 1e-12);
    EXPECT_EQ(ReadImage(RecordPath(out, *record).string()).at<cv::Vec3b>(0, 0)[0], k);

    const KaptureRecord* depth_record = written.DepthRecordForImagePath(image);
    ASSERT_NE(depth_record, nullptr);
    // Written at the working size (160 x 120), in the recording's camera model scaled to it.
    const Camera& depth_camera = written.Sensor("cam_depth").camera;
    ASSERT_EQ(depth_camera.width, 160);
    ASSERT_EQ(depth_camera.height, 120);
    EXPECT_EQ(depth_camera.model, camera.model);
    EXPECT_EQ(fs::file_size(RecordPath(out, *depth_record)), 160u * 120u * 4u);
    const cv::Mat depth = ReadKaptureDepth(RecordPath(out, *depth_record).string(), 160, 120);
    for (int v = 0; v < 120; ++v)
      for (int u = 0; u < 160; ++u) {
        const Eigen::Vector3d ray = depth_camera.CamFromImg({u, v});
        const Eigen::Vector2d w = working.ImgFromCam(ray);
        const bool outside = w.x() < -0.5 || w.y() < -0.5 || w.x() > 159.5 || w.y() > 119.5;
        const bool inside = w.x() > 0.5 && w.y() > 0.5 && w.x() < 158.5 && w.y() < 118.5;  // not at its rim
        const double from_emptied = std::max(std::abs(w.x() - 80), std::abs(w.y() - 60));
        const float d = depth.at<float>(v, u);
        if (outside) {
          EXPECT_EQ(d, 0.0f) << u << " " << v;
          ++empty_corners;
        }
        if (!inside) continue;
        if (from_emptied <= 0.4) EXPECT_EQ(d, 0.0f) << u << " " << v;
        if (from_emptied <= 0.6) continue;  // either neighbour, by rounding at .5
        // Nearest sampling on the tilted plane: the depth of a ray at most half a
        // working pixel away (0.4 m per metre of x at 2 m: ~0.3 %).
        ASSERT_GT(d, 0.0f) << u << " " << v;
        EXPECT_NEAR(d / PlaneDepth(ray), 1.0, 0.005) << u << " " << v;
        ++compared;
      }
  }
  EXPECT_GT(compared, 2 * 160 * 120 * 8 / 10);
  EXPECT_GT(empty_corners, 0);  // the distorted corners reach beyond the working view
}

TEST(MvsDepthKapture, ViewIndicesMustMatchTheImages) {
  const Kapture kapture;
  const MvsResult mvs;
  std::vector<internal::BuildImage> images(2);
  EXPECT_THROW(internal::WriteMvsDepthKapture(mvs, {0}, images, kapture, "/nonexistent", test::MakeTempDir("mvs_sup")),
               InternalError);
}

}  // namespace
}  // namespace dnd
