#include "mapping/internal/mvs_supervision.h"

#include <map>
#include <string>

#include <opencv2/imgproc.hpp>

#include "core/depth_io.h"
#include "core/error.h"

namespace dnd::internal {
namespace {

// The recording's camera model at the working view's size when that is smaller
// (the same distortion, scaled intrinsics), else the recording's camera.
Camera DepthCameraFor(const Camera& image_camera, const Camera& working) {
  if (working.width <= 0 || working.height <= 0) return image_camera;
  if (working.width >= image_camera.width && working.height >= image_camera.height) return image_camera;
  return image_camera.Scaled(working.width, working.height);
}

}  // namespace

void WriteMvsDepthKapture(const MvsResult& mvs, const std::vector<int>& view_of_image,
                          const std::vector<BuildImage>& images, const Kapture& kapture,
                          const fs::path& kapture_dir, const fs::path& dir) {
  if (view_of_image.size() != images.size())
    throw InternalError("WriteMvsDepthKapture: one view index per image expected");
  Kapture out;
  // One Newton undistortion per pixel: computed once per (image camera, working camera).
  std::map<std::string, std::pair<cv::Mat, cv::Mat>> remaps;
  for (size_t i = 0; i < images.size(); ++i) {
    const int view = view_of_image[i];
    if (view < 0) continue;
    if (view >= static_cast<int>(mvs.views.size()))
      throw InternalError("WriteMvsDepthKapture: view index past the MVS views");
    const KaptureRecord& record = *images[i].record;
    const KaptureSensor& sensor = kapture.Sensor(record.sensor_id);
    const std::string depth_id = sensor.id + "_depth";
    const MvsViewResult& result = mvs.views[view];
    // At the MVS working size, not the image's: nearest upsampling would add no
    // depth, only bytes (4 per image pixel, ~2 GB for a 1,600-image venue at 640x480).
    const Camera depth_camera = DepthCameraFor(sensor.camera, result.camera);
    if (!out.sensors.count(sensor.id)) {
      out.sensors[sensor.id] = sensor;
      out.sensors[depth_id] = KaptureSensor{depth_id, sensor.name + " (MVS depth)", "depth", depth_camera};
    } else if (out.sensors[depth_id].camera.width != depth_camera.width ||
               out.sensors[depth_id].camera.height != depth_camera.height) {
      throw InternalError("WriteMvsDepthKapture: views of camera " + sensor.id + " differ in working size");
    }
    out.records_camera.push_back(record);
    out.trajectories[{record.timestamp, record.sensor_id}] = mvs.views[view].cam_from_world;
    const fs::path image_link = RecordPath(dir, record);
    fs::create_directories(image_link.parent_path());
    fs::create_symlink(fs::absolute(images[i].image_path), image_link);
    KaptureRecord depth_record{record.timestamp, depth_id, DepthPathForImage(record.path)};
    out.records_depth.push_back(depth_record);

    cv::Mat depth(depth_camera.height, depth_camera.width, CV_32FC1, cv::Scalar(0));
    if (!result.depth.empty()) {
      const std::string key = depth_camera.ToString() + "|" + result.camera.ToString();
      auto it = remaps.find(key);
      if (it == remaps.end()) it = remaps.emplace(key, RemapBetweenCameras(depth_camera, result.camera)).first;
      cv::remap(result.depth, depth, it->second.first, it->second.second, cv::INTER_NEAREST,
                cv::BORDER_CONSTANT, cv::Scalar(0));
    }
    WriteKaptureDepth(RecordPath(dir, depth_record).string(), depth);
  }
  if (fs::is_directory(kapture_dir / "masks")) fs::create_directory_symlink(fs::absolute(kapture_dir / "masks"), dir / "masks");
  WriteKapture(dir, out);
}

}  // namespace dnd::internal
