#include "mapping/internal/build_features.h"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>
#include <opencv2/imgproc.hpp>
#include <tbb/parallel_for.h>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/progress.h"
#include "datasets/kapture.h"

namespace dnd::internal {

// The PINHOLE camera COLMAP sees for a (possibly distorted) dnd camera: same linear
// part, no distortion. Keypoints are moved into it through the camera model.
Camera PinholeFor(const Camera& camera) {
  return Camera::Pinhole(camera.width, camera.height, camera.FocalX(), camera.FocalY(), camera.PrincipalX(),
                         camera.PrincipalY());
}

cv::KeyPoint UndistortKeypoint(const cv::KeyPoint& kp, const Camera& camera, const Camera& pinhole) {
  if (!camera.HasDistortion()) return kp;
  const Eigen::Vector3d ray = camera.CamFromImg(Eigen::Vector2d(kp.pt.x, kp.pt.y));
  const Eigen::Vector2d uv = pinhole.ImgFromCam(ray);
  cv::KeyPoint out = kp;
  out.pt = cv::Point2f(static_cast<float>(uv.x()), static_cast<float>(uv.y()));
  return out;
}

// The sensor depth of `im` for --dense fusion, with the readings inside its person
// mask (grown) set to 0 when options.person_masks is on and the mask file exists.
cv::Mat ReadMappingDepth(const BuildImage& im, const fs::path& kapture_dir, const MapBuildOptions& options) {
  cv::Mat depth = ReadKaptureDepth(im.depth_path.string(), im.depth_width, im.depth_height);
  if (!im.mover_mask.empty()) {
    cv::Mat mover = im.mover_mask;
    if (mover.size() != depth.size()) cv::resize(mover, mover, depth.size(), 0, 0, cv::INTER_NEAREST);
    depth.setTo(0.f, mover);
  }
  if (!options.person_masks) return depth;
  const cv::Mat mask = ReadMaskIfPresent(kapture_dir, im.record->path);
  if (mask.empty()) return depth;
  cv::Mat person = mask > 0;
  if (person.size() != depth.size()) cv::resize(person, person, depth.size(), 0, 0, cv::INTER_NEAREST);
  if (options.person_mask_grow_px > 0) {
    const int k = 2 * options.person_mask_grow_px + 1;
    cv::dilate(person, person, cv::getStructuringElement(cv::MORPH_ELLIPSE, cv::Size(k, k)));
  }
  depth.setTo(0.f, person);
  return depth;
}

void ExtractFeatures(std::vector<BuildImage>* images, const Kapture& kapture, bool lift,
                     const MapBuildOptions& options) {
  ProgressBar bar(lift ? "features + depth lifting" : "features", images->size());
  tbb::parallel_for(size_t{0}, images->size(), [&](size_t i) {
    BuildImage& im = (*images)[i];
    const cv::Mat image = ReadImage(im.image_path.string());
    const Camera& camera = kapture.Sensor(im.camera_id).camera;
    if (image.cols != camera.width || image.rows != camera.height)
      throw InputError(im.image_path.string(), 0,
                       fmt::format("image is {}x{} but camera {} is {}x{}", image.cols, image.rows, im.camera_id,
                                   camera.width, camera.height));
    im.features = ExtractRootSift(image, options.features);
    im.keypoint_colors.resize(im.features.keypoints.size());
    for (size_t k = 0; k < im.features.keypoints.size(); ++k) {
      const cv::Point2f& p = im.features.keypoints[k].pt;
      const int x = std::clamp(static_cast<int>(std::lround(p.x)), 0, image.cols - 1);
      const int y = std::clamp(static_cast<int>(std::lround(p.y)), 0, image.rows - 1);
      if (image.channels() == 3) {
        const cv::Vec3b bgr = image.at<cv::Vec3b>(y, x);
        im.keypoint_colors[k] << bgr[2], bgr[1], bgr[0];
      } else {
        const uint8_t g = image.at<uint8_t>(y, x);
        im.keypoint_colors[k] << g, g, g;
      }
    }
    if (lift) {
      const cv::Mat depth = ReadKaptureDepth(im.depth_path.string(), im.depth_width, im.depth_height);
      im.lifted = LiftKeypoints(im.features.keypoints, image, depth, camera, im.cam_from_world, options.depth);
      if (options.remove_transients) {
        const Camera depth_camera =
            depth.cols == camera.width && depth.rows == camera.height ? camera : camera.Scaled(depth.cols, depth.rows);
        im.transient_view = MakeTransientView(depth_camera, im.cam_from_world, depth, options.transients);
      }
    }
    bar.Tick();
  });
}

}  // namespace dnd::internal
