#include "datasets/synth/person_points.h"

#include <cmath>

#include "core/depth_io.h"
#include "datasets/kapture.h"

namespace dnd {

GtPersonPoints::GtPersonPoints(const fs::path& mapping_dir, const fs::path& masks_root, double depth_tolerance)
    : depth_tolerance_(depth_tolerance) {
  const Kapture mapping = ReadKapture(mapping_dir);
  for (const KaptureRecord& r : mapping.records_camera) {
    const KaptureRecord* d = mapping.DepthRecordFor(r);
    cv::Mat mask = ReadMaskIfPresent(masks_root, r.path);
    if (!d || mask.empty()) continue;
    const Camera& camera = mapping.Sensor(r.sensor_id).camera;
    views_.push_back({camera, *mapping.CamFromWorld(r),
                      ReadKaptureDepth(RecordPath(mapping_dir, *d).string(), camera.width, camera.height),
                      std::move(mask)});
  }
}

int GtPersonPoints::PersonAt(const Eigen::Vector3d& point_in_world) const {
  for (const View& v : views_) {
    const Eigen::Vector3d pc = v.cam_from_world * point_in_world;
    if (pc.z() <= 0.1) continue;
    const Eigen::Vector2d px = v.camera.ImgFromCam(pc);
    const int x = static_cast<int>(std::lround(px.x())), y = static_cast<int>(std::lround(px.y()));
    if (x < 0 || y < 0 || x >= v.camera.width || y >= v.camera.height) continue;
    const int id = v.mask.at<uint16_t>(y, x);
    const float d = v.depth.at<float>(y, x);
    if (id != 0 && d > 0 && std::abs(pc.z() - d) < depth_tolerance_ * d) return id;
  }
  return 0;
}

}  // namespace dnd
