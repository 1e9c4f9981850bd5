#pragma once
// What the localisation benchmarks share: a dataset's query images with their
// ground truth (pose, and depth when the GT kapture has it), pose accuracy with the
// thresholds of `dnd eval pose`, and small statistics.
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/camera.h"
#include "core/fs.h"
#include "core/rigid3.h"

namespace dnd::bench {

struct BenchQuery {
  std::string name;       // the record path in DIR/query (e.g. q00/000000.png)
  std::string sensor_id;  // the query kapture's camera sensor
  fs::path image_path;    // absolute
  cv::Mat image;          // 8-bit BGR
  Camera camera;
  Rigid3d gt;     // cam_from_world
  cv::Mat depth;  // GT z-depth (CV_32FC1 metres) when loaded and present, else empty
};

// The queries of DIR/query that have a GT pose in DIR/query_gt (others are
// skipped), in records order; with `with_depth`, their GT depth maps too. Throws
// InputError when a folder is not a kapture or an image cannot be read.
std::vector<BenchQuery> LoadDatasetQueries(const fs::path& dataset, bool with_depth);

// Thresholds for a wrong pose: a registered pose off by more than either.
inline constexpr double kWrongPoseM = 0.5;
inline constexpr double kWrongPoseDeg = 5.0;

// Accuracy of estimates (one per query, empty = not registered): {"registered",
// "wrong" (> 0.5 m or > 5 deg), "median_t_m", "median_r_deg" (over registered),
// "recall": {"0.1m_1deg", "0.25m_2deg", "1m_5deg"} (over all queries)}.
nlohmann::json PoseAccuracy(const std::vector<std::optional<Rigid3d>>& est, const std::vector<BenchQuery>& queries);

double Median(std::vector<double> v);
double Mean(const std::vector<double>& v);
double LoadAverage();  // 1-minute load average, -1 when unavailable
// CPU time (user + system, all threads), ms: of this process, and of its waited-for
// children (COLMAP's commands). Less sensitive than wall time to other processes
// on a loaded machine.
double CpuMs();
double ChildrenCpuMs();

}  // namespace dnd::bench
