// Milliseconds per frame for the sparse prior (ReprojectMap), the occluder filter
// and each classical completion baseline at 320x240 and 640x480, on a synthetic
// room (floor, wall, a standing person) with a map of 20k points. The nearest-valid
// fill is the reference every other baseline is compared with (ratio in the JSON).
// Usage: depth_baselines_bench [--threads N] [--reps R]
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>
#include <tbb/global_control.h>

#include "core/timer.h"
#include "depth/completion.h"
#include "depth/occluder_filter.h"
#include "depth/reproject_map.h"

namespace dnd {
namespace {

struct Scene {
  Camera camera;
  Rigid3d cam_from_world;
  cv::Mat image, person;
  MapBundle map;
};

cv::Vec3b Texture(const Eigen::Vector3d& p) {
  auto channel = [](double a) { return static_cast<uint8_t>(128 + 100 * std::sin(a)); };
  return cv::Vec3b(channel(7 * p.x() + 3 * p.z()), channel(5 * p.y() - 4 * p.x()), channel(6 * p.z() + 2 * p.y() + 1));
}

Scene MakeScene(int width, int height) {
  Scene s;
  const double f = 0.8 * width;
  s.camera = Camera::Pinhole(width, height, f, f, (width - 1) / 2.0, (height - 1) / 2.0);
  Eigen::Matrix3d level;
  level << 1, 0, 0, 0, 0, -1, 0, 1, 0;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(10 * M_PI / 180, Eigen::Vector3d::UnitX()).toRotationMatrix() * level;
  const Eigen::Vector3d centre(0, 0, 1.5);
  s.cam_from_world = Rigid3d::FromMatrix(R, -R * centre);
  s.image = cv::Mat(height, width, CV_8UC3);
  s.person = cv::Mat(height, width, CV_16U, cv::Scalar(0));
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      const Eigen::Vector3d dir = R.transpose() * s.camera.CamFromImg(Eigen::Vector2d(u, v));
      double t = 1e9;
      bool person = false;
      if (dir.z() < 0) t = std::min(t, -centre.z() / dir.z());
      if (dir.y() > 0) t = std::min(t, (8.0 - centre.y()) / dir.y());
      if (dir.y() > 0) {
        const double tp = (4.0 - centre.y()) / dir.y();
        const Eigen::Vector3d hit = centre + tp * dir;
        if (std::abs(hit.x()) <= 0.4 && hit.z() >= 0 && hit.z() <= 1.8 && tp < t) t = tp, person = true;
      }
      s.image.at<cv::Vec3b>(v, u) = person ? cv::Vec3b(230, 20, 20) : Texture(centre + t * dir);
      if (person) s.person.at<uint16_t>(v, u) = 1;
    }
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> x(-4, 4), y(0.5, 8), z(0, 3);
  for (int i = 0; i < 20000; ++i) {
    const Eigen::Vector3d p = i % 2 ? Eigen::Vector3d(x(rng), y(rng), 0) : Eigen::Vector3d(x(rng), 8, z(rng));
    MapPoint point;
    point.point_in_world = p.cast<float>();
    const cv::Vec3b bgr = Texture(p);
    point.color << bgr[2], bgr[1], bgr[0];
    s.map.points.push_back(point);
  }
  return s;
}

template <typename F>
double MedianMs(int reps, F&& f) {
  std::vector<double> ms;
  f();  // warm-up
  for (int i = 0; i < reps; ++i) {
    Timer timer;
    f();
    ms.push_back(timer.ElapsedMs());
  }
  std::nth_element(ms.begin(), ms.begin() + ms.size() / 2, ms.end());
  return ms[ms.size() / 2];
}

}  // namespace
}  // namespace dnd

int main(int argc, char** argv) {
  using namespace dnd;
  int threads = 2, reps = 15;
  for (int i = 1; i + 1 < argc; ++i) {
    if (!std::strcmp(argv[i], "--threads")) threads = std::atoi(argv[++i]);
    else if (!std::strcmp(argv[i], "--reps")) reps = std::atoi(argv[++i]);
  }
  tbb::global_control control(tbb::global_control::max_allowed_parallelism, threads);
  cv::setNumThreads(threads);
  nlohmann::json out = {{"bench", "depth_baselines"}, {"threads", threads}, {"reps", reps},
                        {"map_points", 20000}, {"unit", "ms per frame (median)"}, {"baseline", "nearest"}};
  for (const auto& [w, h] : std::vector<std::pair<int, int>>{{320, 240}, {640, 480}}) {
    const Scene s = MakeScene(w, h);
    nlohmann::json row;
    SparsePrior prior;
    row["reproject"] = MedianMs(reps, [&] { prior = ReprojectMap(s.map, s.camera, s.cam_from_world); });
    OccluderFilterResult filtered;
    row["occluders_appearance"] = MedianMs(reps, [&] { filtered = FilterOccluders(prior, s.image, cv::Mat(), {}); });
    OccluderFilterOptions gt;
    gt.source = OccluderMaskSource::kGt;
    row["occluders_gt"] = MedianMs(reps, [&] { FilterOccluders(prior, s.image, s.person, gt); });
    row["prior_points"] = prior.num_points;
    row["prior_pixel_fraction"] = static_cast<double>(cv::countNonZero(prior.depth)) / (w * h);
    CompletionInput input;
    input.image = s.image;
    input.sparse_depth = filtered.depth;
    input.person_mask = s.person;
    input.camera = s.camera;
    input.cam_from_world = s.cam_from_world;
    input.floor_plane_in_world = Eigen::Vector4d(0, 0, 1, 0);
    double nearest_ms = 0;
    for (const std::string name : {"nearest", "ipbasic", "bilateral", "ground-contact"}) {
      CompletionOptions options;
      options.method = CompletionMethodFromString(name);
      const auto completer = DepthCompleter::Create(options);
      const double ms = MedianMs(reps, [&] { completer->Complete(input); });
      if (name == "nearest") nearest_ms = ms;
      row[name] = ms;
      row[name + "_vs_nearest"] = ms / nearest_ms;
    }
    out[std::to_string(w) + "x" + std::to_string(h)] = row;
  }
  std::printf("%s\n", out.dump(2).c_str());
  return 0;
}
