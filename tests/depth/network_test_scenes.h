#pragma once
// Synthetic tensor scenes with known geometry for the loss and trainer tests.
#include <cmath>

#include <Eigen/Dense>
#include <torch/torch.h>

namespace dnd::test {

// Pinhole K for a W x H image with focal f, as a 1x3x3 tensor.
inline torch::Tensor MakeK(int w, int h, double f) {
  auto K = torch::zeros({1, 3, 3});
  K[0][0][0] = f;
  K[0][1][1] = f;
  K[0][0][2] = (w - 1) / 2.0;
  K[0][1][2] = (h - 1) / 2.0;
  K[0][2][2] = 1.0;
  return K;
}

inline torch::Tensor PoseTensor(const Eigen::Matrix4d& m) {
  auto t = torch::zeros({1, 4, 4});
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) t[0][r][c] = float(m(r, c));
  return t;
}

// Smooth colour texture on world (x, y).
inline Eigen::Vector3d Texture(double x, double y) {
  return {0.5 + 0.25 * std::sin(9 * x) + 0.15 * std::cos(7 * y + 3 * x),
          0.5 + 0.2 * std::sin(6 * y + 1) + 0.2 * std::cos(11 * x),
          0.5 + 0.3 * std::sin(5 * x + 8 * y)};
}

// A textured slanted plane n . X = c (world = target camera frame), seen by a
// camera with pose cam_from_world. Fills the image (1x3xHxW) and its depth (1x1xHxW).
inline void RenderPlane(const Eigen::Matrix4d& cam_from_world, int w, int h, double f,
                        const Eigen::Vector3d& n, double c, torch::Tensor* image, torch::Tensor* depth) {
  *image = torch::zeros({1, 3, h, w});
  *depth = torch::zeros({1, 1, h, w});
  auto img = image->accessor<float, 4>();
  auto dep = depth->accessor<float, 4>();
  const Eigen::Matrix3d R = cam_from_world.block<3, 3>(0, 0);
  const Eigen::Vector3d t = cam_from_world.block<3, 1>(0, 3);
  const Eigen::Vector3d centre = -R.transpose() * t;
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3d ray_cam((u - (w - 1) / 2.0) / f, (v - (h - 1) / 2.0) / f, 1.0);
      const Eigen::Vector3d ray = R.transpose() * ray_cam;
      const double s = (c - n.dot(centre)) / n.dot(ray);
      const Eigen::Vector3d X = centre + s * ray;
      const Eigen::Vector3d col = Texture(X.x(), X.y());
      for (int k = 0; k < 3; ++k) img[0][k][v][u] = float(col[k]);
      dep[0][0][v][u] = float(s);  // ray_cam has z = 1: s is the z-depth
    }
}

}  // namespace dnd::test
