#pragma once
// The state of one database image while dnd map builds (mapping/build_map.cc and
// the build's parts in this folder).
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <opencv2/core.hpp>

#include "core/timer.h"
#include "datasets/kapture.h"
#include "mapping/build_map.h"

namespace dnd::internal {

// One database image while the map is being built.
struct BuildImage {
  const KaptureRecord* record = nullptr;
  fs::path image_path;
  std::string camera_id;
  Rigid3d cam_from_world;   // known pose (or identity when unknown)
  bool has_pose = false;
  Features features;
  std::vector<Eigen::Matrix<uint8_t, 3, 1>> keypoint_colors;  // RGB per keypoint
  LiftedKeypoints lifted;   // --source depth
  fs::path depth_path;      // --source depth
  int depth_width = 0, depth_height = 0;
  TransientView transient_view;  // --source depth, the transient test's copy of the depth
  cv::Mat mover_mask;            // CV_8UC1 at the depth's size, 255 = transient; may be empty
};

// Seconds per named stage of the build, for the report.
class StageClock {
 public:
  explicit StageClock(std::vector<std::pair<std::string, double>>* stages) : stages_(stages) {}
  void Done(const std::string& stage) {
    stages_->push_back({stage, timer_.ElapsedMs() / 1000.0});
    timer_.Restart();
  }

 private:
  std::vector<std::pair<std::string, double>>* stages_;
  Timer timer_;
};

}  // namespace dnd::internal
