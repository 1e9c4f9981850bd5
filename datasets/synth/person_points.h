#pragma once
// Which 3D points of a map lie on a person, by a synthetic recording's ground truth:
// a point is on person `id` when some mapping view sees it inside that view's GT
// person mask (instance `id`) at the GT depth there. For evaluating map cleaning
// (tests and benches); a real recording has no such masks.
//
// Frames and units: points in world, metres; the views' poses are cam_from_world.
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/fs.h"
#include "core/rigid3.h"

namespace dnd {

class GtPersonPoints {
 public:
  // The views of `mapping_dir` (a kapture mapping folder with GT depth) that have a
  // GT mask under `masks_root` (same relative image paths, 16-bit instances).
  // Throws InputError when the folder cannot be read.
  GtPersonPoints(const fs::path& mapping_dir, const fs::path& masks_root, double depth_tolerance = 0.03);

  // The person instance the first such view sees `point_in_world` on (its depth
  // within depth_tolerance, relative, of the GT depth there), else 0.
  int PersonAt(const Eigen::Vector3d& point_in_world) const;

  size_t num_views() const { return views_.size(); }

 private:
  struct View {
    Camera camera;
    Rigid3d cam_from_world;
    cv::Mat depth, mask;  // CV_32F metres, CV_16U instances
  };
  std::vector<View> views_;
  double depth_tolerance_;
};

}  // namespace dnd
