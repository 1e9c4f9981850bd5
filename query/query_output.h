#pragma once
// Writes depth predictions in the layout DESIGN.md §4 fixes for `dnd depth` and
// `dnd query`: a kapture folder whose sensors/records_depth.txt lists one float32
// .depth file per image (path = the image path with ".depth"), a depth sensor
// "<camera id>_depth" per camera, the estimated poses in sensors/trajectories.txt,
// and colour previews under preview/<image path>.png. `dnd eval depth --pred` and
// `dnd eval pose --est <root>/sensors/trajectories.txt` read it back.
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "core/fs.h"
#include "core/rigid3.h"
#include "datasets/kapture.h"

namespace dnd {

class PredictionWriter {
 public:
  // `root` is the (staging) output folder; `query` gives the camera sensors.
  PredictionWriter(const fs::path& root, const Kapture& query);
  // Writes one frame's depth (CV_32F metres; may be empty: pose only) and preview;
  // thread-safe. `preview_max_depth` fixes the preview colour range (metres).
  void Add(const KaptureRecord& image, const cv::Mat& depth, const std::optional<Rigid3d>& cam_from_world,
           double preview_max_depth = 10.0);
  // Writes the kapture text files (sensors, records_depth, trajectories).
  void Finish();

 private:
  fs::path root_;
  Kapture out_;
  std::mutex mutex_;
};

}  // namespace dnd
