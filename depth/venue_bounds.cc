#include "depth/venue_bounds.h"

#include <string>

#include "core/error.h"
#include "depth/baselines/floor_plane.h"

namespace dnd {

std::optional<Eigen::Vector4d> CeilingPlaneFromJson(const nlohmann::json& info) {
  return PlaneFromJson(info, "ceiling_plane");
}

int ClampDepthBelowCeiling(const Camera& camera, const Rigid3d& cam_from_world,
                           const Eigen::Vector4d& ceiling_in_world, cv::Mat* depth) {
  if (!depth || depth->type() != CV_32FC1 || depth->cols != camera.width || depth->rows != camera.height)
    throw InputError("ceiling bound: depth must be CV_32F of the camera's size (" + std::to_string(camera.width) +
                     "x" + std::to_string(camera.height) + ")");
  // The plane in the camera: n_c = R n, d_c = d - n_c . t (x_world = R^T (x_cam - t)).
  const Eigen::Vector3d normal_cam = cam_from_world.RotationMatrix() * ceiling_in_world.head<3>();
  const double clearance = ceiling_in_world[3] - normal_cam.dot(cam_from_world.translation);
  if (!(clearance > 0)) return 0;
  // Without distortion the ray is linear in the pixel; CamFromImg is the general path.
  const bool distorted = camera.HasDistortion();
  const double fx = camera.FocalX(), fy = camera.FocalY(), cx = camera.PrincipalX(), cy = camera.PrincipalY();
  int lowered = 0;
  for (int v = 0; v < depth->rows; ++v) {
    float* row = depth->ptr<float>(v);
    for (int u = 0; u < depth->cols; ++u) {
      if (!(row[u] > 0)) continue;
      // Along the ray x = z r (r = (x, y, 1)), the distance to the plane falls by
      // -n_c . r per metre of depth; it reaches the ceiling at z = clearance / (-n_c . r).
      const Eigen::Vector3d r = distorted ? camera.CamFromImg(Eigen::Vector2d(u, v))
                                          : Eigen::Vector3d((u - cx) / fx, (v - cy) / fy, 1.0);
      const double approach = -normal_cam.dot(r);
      if (!(approach > 1e-9)) continue;
      const double bound = clearance / approach;
      if (row[u] > bound) {
        row[u] = static_cast<float>(bound);
        ++lowered;
      }
    }
  }
  return lowered;
}

}  // namespace dnd
