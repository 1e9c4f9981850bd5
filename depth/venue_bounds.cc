#include "depth/venue_bounds.h"

#include <string>

#include "core/error.h"

namespace dnd {

int ClampDepthBelowCeiling(const Camera& camera, const Rigid3d& cam_from_world, const Plane3d& ceiling_in_world,
                           cv::Mat* depth) {
  if (!depth || depth->type() != CV_32FC1 || depth->cols != camera.width || depth->rows != camera.height)
    throw InputError("ceiling bound: depth must be CV_32F of the camera's size (" + std::to_string(camera.width) +
                     "x" + std::to_string(camera.height) + ")");
  const Plane3d ceiling_in_cam = cam_from_world * ceiling_in_world;
  // The camera centre's height beneath the ceiling.
  if (!(ceiling_in_cam.offset() > 0)) return 0;
  // Without distortion the ray is linear in the pixel; CamFromImg is the general path.
  const bool distorted = camera.HasDistortion();
  const double fx = camera.FocalX(), fy = camera.FocalY(), cx = camera.PrincipalX(), cy = camera.PrincipalY();
  int lowered = 0;
  for (int v = 0; v < depth->rows; ++v) {
    float* row = depth->ptr<float>(v);
    for (int u = 0; u < depth->cols; ++u) {
      if (!(row[u] > 0)) continue;
      // The ray x = z r with r = (x, y, 1): its parameter is the z-depth.
      const Eigen::Vector3d r = distorted ? camera.CamFromImg(Eigen::Vector2d(u, v))
                                          : Eigen::Vector3d((u - cx) / fx, (v - cy) / fy, 1.0);
      const std::optional<double> bound = ceiling_in_cam.IntersectRay(Eigen::Vector3d::Zero(), r);
      if (bound && row[u] > *bound) {
        row[u] = static_cast<float>(*bound);
        ++lowered;
      }
    }
  }
  return lowered;
}

}  // namespace dnd
