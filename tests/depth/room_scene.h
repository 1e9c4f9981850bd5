#pragma once
// A room with a person standing in front of the wall, rendered exactly (image,
// z-depth, person mask), and a map of its surfaces (no person): the scene of the
// depth pipeline tests and of the baselines bench.
// World: z up, floor z = 0, wall y = 8; the person is a box with its front face at
// y = 4, x in [-0.4, 0.4], z in [0, 1.8]. Camera at (0, 0, 1.5) looking along +y,
// pitched down 10 degrees.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>

#include <Eigen/Geometry>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "mapping/map_bundle.h"

namespace dnd::test {

inline cv::Vec3b RoomTexture(const Eigen::Vector3d& p) {
  auto channel = [](double a) { return static_cast<uint8_t>(128 + 100 * std::sin(a)); };
  return cv::Vec3b(channel(7 * p.x() + 3 * p.z()), channel(5 * p.y() - 4 * p.x()), channel(6 * p.z() + 2 * p.y() + 1));
}

struct Room {
  Camera camera;
  Rigid3d cam_from_world;
  cv::Mat image;   // CV_8UC3, the person red, the surfaces textured
  cv::Mat depth;   // CV_32F metres (z), exact
  cv::Mat person;  // CV_16U, 1 on the person
  MapBundle map;   // `map_points` points, half on the floor, half on the wall (seeded)
};

// The room seen by `camera` (any size; the pose is fixed).
inline Room MakeRoom(const Camera& camera, int map_points) {
  Room room;
  room.camera = camera;
  const int w = camera.width, h = camera.height;
  Eigen::Matrix3d level;
  level << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(10 * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix() * level;
  const Eigen::Vector3d centre(0, 0, 1.5);
  room.cam_from_world = Rigid3d::FromMatrix(R, -R * centre);
  room.image = cv::Mat(h, w, CV_8UC3);
  room.depth = cv::Mat(h, w, CV_32F, cv::Scalar(0));
  room.person = cv::Mat(h, w, CV_16U, cv::Scalar(0));
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const Eigen::Vector3d dir = R.transpose() * camera.CamFromImg(Eigen::Vector2d(u, v));
      double t = 1e9;
      bool person = false;
      if (dir.z() < 0) t = std::min(t, -centre.z() / dir.z());
      if (dir.y() > 0) t = std::min(t, (8.0 - centre.y()) / dir.y());
      if (dir.y() > 0) {
        const double tp = (4.0 - centre.y()) / dir.y();
        const Eigen::Vector3d hit = centre + tp * dir;
        if (std::abs(hit.x()) <= 0.4 && hit.z() >= 0 && hit.z() <= 1.8 && tp < t) t = tp, person = true;
      }
      room.depth.at<float>(v, u) = static_cast<float>(t);
      room.image.at<cv::Vec3b>(v, u) = person ? cv::Vec3b(230, 20, 20) : RoomTexture(centre + t * dir);
      if (person) room.person.at<uint16_t>(v, u) = 1;
    }
  // The map: the room's surfaces (no person), sampled and coloured by their texture.
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> x(-4, 4), y(0.5, 8), z(0, 3);
  for (int i = 0; i < map_points; ++i) {
    const bool floor = i % 2 == 0;
    const Eigen::Vector3d p = floor ? Eigen::Vector3d(x(rng), y(rng), 0) : Eigen::Vector3d(x(rng), 8, z(rng));
    MapPoint point;
    point.point_in_world = p.cast<float>();
    const cv::Vec3b bgr = RoomTexture(p);
    point.color << bgr[2], bgr[1], bgr[0];
    room.map.points.push_back(point);
  }
  return room;
}

}  // namespace dnd::test
