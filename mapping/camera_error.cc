#include "mapping/camera_error.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <sstream>

#include <fmt/format.h>

#include "core/error.h"
#include "mapping/metric_alignment.h"

namespace dnd {
namespace {

MapCameraErrorSummary Summarise(const std::vector<MapCameraError>& cams, int which) {
  MapCameraErrorSummary s;
  double sum2 = 0;
  for (const MapCameraError& c : cams) {
    if (which == 1 && !c.position_prior) continue;
    if (which == 2 && c.position_prior) continue;
    ++s.count;
    sum2 += c.centre_error_m * c.centre_error_m;
    s.max_centre_m = std::max(s.max_centre_m, c.centre_error_m);
    s.max_rotation_deg = std::max(s.max_rotation_deg, c.rotation_error_deg);
  }
  s.rms_centre_m = s.count ? std::sqrt(sum2 / s.count) : 0.0;
  return s;
}

}  // namespace

nlohmann::json MapCameraErrorSummary::ToJson() const {
  return {{"cameras", count},
          {"max_centre_m", max_centre_m},
          {"rms_centre_m", rms_centre_m},
          {"max_rotation_deg", max_rotation_deg}};
}

nlohmann::json MapCameraEvaluation::ToJson() const {
  nlohmann::json j;
  j["reference_images"] = reference_images;
  j["all"] = all.ToJson();
  j["with_prior"] = with_prior.ToJson();
  j["without_prior"] = without_prior.ToJson();
  j["rms_after_similarity_m"] = rms_after_similarity_m;
  nlohmann::json per = nlohmann::json::array();
  for (const MapCameraError& c : cameras)
    per.push_back({{"name", c.name},
                   {"index", c.capture_index},
                   {"prior", c.position_prior},
                   {"centre_error_m", c.centre_error_m},
                   {"rotation_error_deg", c.rotation_error_deg}});
  j["cameras"] = per;
  return j;
}

std::string MapCameraEvaluation::Summary() const {
  std::ostringstream s;
  auto line = [&](const char* what, const MapCameraErrorSummary& x) {
    s << fmt::format("  {}: {} cameras, centre error max {:.2f} cm, rms {:.2f} cm; rotation max {:.2f} deg\n", what,
                     x.count, 100 * x.max_centre_m, 100 * x.rms_centre_m, x.max_rotation_deg);
  };
  s << fmt::format("registered {} of {} reference images\n", all.count, reference_images);
  line("all", all);
  if (with_prior.count > 0 && without_prior.count > 0) {
    line("with a position prior", with_prior);
    line("without (held out)", without_prior);
  }
  s << fmt::format("  rms after a further similarity: {:.2f} cm\n", 100 * rms_after_similarity_m);
  return s.str();
}

MapCameraEvaluation EvaluateMapCameras(const MapBundle& map, const Kapture& reference, int prior_stride) {
  std::vector<const KaptureRecord*> records;
  for (const KaptureRecord& r : reference.records_camera) records.push_back(&r);
  std::stable_sort(records.begin(), records.end(), [](const KaptureRecord* a, const KaptureRecord* b) {
    return std::tie(a->timestamp, a->sensor_id) < std::tie(b->timestamp, b->sensor_id);
  });
  std::map<std::string, std::pair<int, Rigid3d>> gt;  // name -> capture index, pose
  MapCameraEvaluation ev;
  int index = 0;
  for (const KaptureRecord* r : records) {
    if (reference.Sensor(r->sensor_id).type != "camera") continue;
    const std::optional<Rigid3d> pose = reference.CamFromWorld(*r);
    if (pose) {
      gt[r->path] = {index, *pose};
      ++ev.reference_images;
    }
    ++index;
  }
  std::vector<Eigen::Vector3d> src, dst;
  for (const MapImage& mi : map.images) {
    const auto it = gt.find(mi.name);
    if (it == gt.end()) continue;
    MapCameraError e;
    e.name = mi.name;
    e.capture_index = it->second.first;
    e.position_prior = prior_stride > 0 && (e.capture_index + 1) % prior_stride == 0;
    const Eigen::Vector3d c = CameraCenterInWorld(mi.cam_from_world);
    const Eigen::Vector3d g = CameraCenterInWorld(it->second.second);
    e.centre_error_m = (c - g).norm();
    e.rotation_error_deg = mi.cam_from_world.rotation.angularDistance(it->second.second.rotation) * 180.0 / M_PI;
    src.push_back(c);
    dst.push_back(g);
    ev.cameras.push_back(e);
  }
  if (ev.cameras.empty()) throw InputError("no image of the map is in the reference trajectory");
  std::sort(ev.cameras.begin(), ev.cameras.end(),
            [](const MapCameraError& a, const MapCameraError& b) { return a.capture_index < b.capture_index; });
  ev.all = Summarise(ev.cameras, 0);
  ev.with_prior = Summarise(ev.cameras, 1);
  ev.without_prior = Summarise(ev.cameras, 2);
  Sim3d sim;
  if (EstimateSim3Umeyama(src, dst, &sim)) {
    double sum2 = 0;
    for (size_t i = 0; i < src.size(); ++i) sum2 += (sim * src[i] - dst[i]).squaredNorm();
    ev.rms_after_similarity_m = std::sqrt(sum2 / src.size());
  }
  return ev;
}

}  // namespace dnd
