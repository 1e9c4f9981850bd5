#pragma once
// kapture (NAVER LABS' format, v1.1) reader and writer for the subset dnd uses:
//   sensors/sensors.txt          sensor_id, name, sensor_type, [model, w, h, params...]
//   sensors/rigs.txt             rig_id, sensor_id, qw, qx, qy, qz, tx, ty, tz (optional)
//   sensors/trajectories.txt     timestamp, device_id, qw, qx, qy, qz, tx, ty, tz (device_from_world)
//   sensors/records_camera.txt   timestamp, device_id, image_path
//   sensors/records_depth.txt    timestamp, device_id, depth_map_path
//   sensors/records_data/<path>  the images and .depth files (float32 LE, metres)
// Person masks (dnd's extension, DESIGN.md §4) live in <root>/masks/<image path>.png.
// Lines starting with '#' are comments. Malformed lines throw InputError(file, line):
// among them non-finite numbers, zero-norm quaternions, translations beyond 10^8 m and
// record paths that leave records_data (absolute, "..").
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/rigid3.h"
#include "core/fs.h"

namespace dnd {

struct KaptureSensor {
  std::string id;
  std::string name;
  std::string type = "camera";  // "camera" or "depth"
  Camera camera;                // intrinsics (both camera and depth sensors carry one)
};

struct KaptureRecord {
  int64_t timestamp = 0;
  std::string sensor_id;
  std::string path;  // relative to sensors/records_data/
};

struct KaptureRigSensor {
  std::string rig_id;
  std::string sensor_id;
  Rigid3d sensor_from_rig;
};

// (timestamp, device id) -> device_from_world. Device = a sensor or a rig.
using KaptureTrajectories = std::map<std::pair<int64_t, std::string>, Rigid3d>;

struct Kapture {
  std::map<std::string, KaptureSensor> sensors;
  std::vector<KaptureRigSensor> rigs;
  KaptureTrajectories trajectories;
  std::vector<KaptureRecord> records_camera;
  std::vector<KaptureRecord> records_depth;

  bool HasTrajectories() const { return !trajectories.empty(); }
  bool HasDepth() const { return !records_depth.empty(); }
  // cam_from_world of a camera record (through its rig when the trajectory is the
  // rig's); empty when the record has no pose.
  std::optional<Rigid3d> CamFromWorld(const KaptureRecord& record) const;
  // The depth record of an image: same timestamp, depth sensor registered to the
  // camera (id "<camera id>_depth" or the only depth sensor); nullptr if none.
  const KaptureRecord* DepthRecordFor(const KaptureRecord& image_record) const;
  // The same for the camera record with this image path (another kapture's image,
  // e.g. a GT kapture beside the training images); nullptr if none.
  const KaptureRecord* DepthRecordForImagePath(const std::string& image_path) const;
  const KaptureSensor& Sensor(const std::string& id) const;  // throws InputError if unknown
};

// Reads a kapture folder (the one containing sensors/). Only sensors.txt is
// required; other files are optional. Throws InputError on missing folder or
// malformed lines.
Kapture ReadKapture(const fs::path& root);
// Reads a stand-alone trajectories file in the format of sensors/trajectories.txt
// (e.g. the output of dnd localize), with the same checks except that device ids are
// not matched against any sensors.txt. Throws InputError(file, line) on a malformed
// line, a non-finite value, a zero-norm quaternion, a translation beyond 10^8 m or a
// duplicate (timestamp, device).
KaptureTrajectories ReadKaptureTrajectories(const fs::path& path);
// Writes the text files under root/sensors/ (not the images / depth files, which
// the caller writes to RecordsDataDir(root)). Overwrites existing text files.
void WriteKapture(const fs::path& root, const Kapture& kapture);

// How a trajectories file prints its numbers; both read back to the same doubles.
enum class PoseDigits {
  kShortest,       // the shortest text that reads back exactly (WriteKapture's)
  kSignificant17,  // %.17g: dnd localize's EST files, kept so that their bytes stay comparable
};
// Writes a stand-alone trajectories file (the format ReadKaptureTrajectories reads,
// lines in (timestamp, device) order), the header even when there are no poses;
// WriteKapture writes sensors/trajectories.txt the same way.
void WriteKaptureTrajectories(const fs::path& path, const KaptureTrajectories& trajectories,
                              PoseDigits digits = PoseDigits::kShortest);

fs::path RecordsDataDir(const fs::path& root);               // root/sensors/records_data
fs::path RecordPath(const fs::path& root, const KaptureRecord& record);  // absolute file
fs::path MaskPath(const fs::path& root, const std::string& image_path);  // root/masks/<image>.png
// The person mask of `image_path` (MaskPath, CV_16U instances), or an empty Mat
// when there is no such file: nobody in the frame. Throws InputError naming the
// file when it exists but cannot be read.
cv::Mat ReadMaskIfPresent(const fs::path& root, const std::string& image_path);
// The depth file name dnd pairs with an image: same path, extension ".depth".
std::string DepthPathForImage(const std::string& image_path);

}  // namespace dnd
