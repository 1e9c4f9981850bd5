#include "query/query_output.h"

#include <algorithm>
#include <tuple>

#include "core/colorize.h"
#include "core/depth_io.h"

namespace dnd {

PredictionWriter::PredictionWriter(const fs::path& root, const Kapture& query) : root_(root) {
  for (const auto& [id, sensor] : query.sensors) {
    if (sensor.type != "camera") continue;
    out_.sensors[id] = sensor;
    KaptureSensor depth = sensor;
    depth.id = id + "_depth";
    depth.name = sensor.name.empty() ? depth.id : sensor.name + "_depth";
    depth.type = "depth";
    out_.sensors[depth.id] = depth;
  }
  out_.rigs = query.rigs;
}

void PredictionWriter::Add(const KaptureRecord& image, const cv::Mat& depth,
                           const std::optional<Rigid3d>& cam_from_world, double preview_max_depth) {
  KaptureRecord record{image.timestamp, image.sensor_id + "_depth", DepthPathForImage(image.path)};
  if (!depth.empty()) {
    WriteKaptureDepth(RecordPath(root_, record).string(), depth);
    ColorizeOptions colorize;
    colorize.min_value = 0.0;
    colorize.max_value = preview_max_depth;
    WriteImage((root_ / "preview" / (image.path + ".png")).string(), ColorizeDepth(depth, colorize));
  }
  std::lock_guard<std::mutex> lock(mutex_);
  out_.records_camera.push_back(image);
  if (!depth.empty()) out_.records_depth.push_back(record);
  if (cam_from_world) out_.trajectories[{image.timestamp, image.sensor_id}] = *cam_from_world;
}

void PredictionWriter::Finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  auto by_time = [](const KaptureRecord& a, const KaptureRecord& b) {
    return std::tie(a.timestamp, a.sensor_id, a.path) < std::tie(b.timestamp, b.sensor_id, b.path);
  };
  std::sort(out_.records_camera.begin(), out_.records_camera.end(), by_time);
  std::sort(out_.records_depth.begin(), out_.records_depth.end(), by_time);
  // The images themselves are not copied: the prediction refers to the query's.
  Kapture text = out_;
  text.records_camera.clear();
  WriteKapture(root_, text);
}

}  // namespace dnd
