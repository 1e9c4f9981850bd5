#include "bench/common/bench_queries.h"

#include <algorithm>
#include <cstdlib>
#include <ctime>
#include <numeric>

#include <sys/resource.h>

#include <opencv2/imgcodecs.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "datasets/kapture.h"

namespace dnd::bench {

std::vector<BenchQuery> LoadDatasetQueries(const fs::path& dataset, bool with_depth) {
  const fs::path query_dir = dataset / "query", gt_dir = dataset / "query_gt";
  const Kapture query = ReadKapture(query_dir), gt = ReadKapture(gt_dir);
  std::vector<BenchQuery> queries;
  for (const KaptureRecord& record : query.records_camera) {
    // The GT kapture keys poses and depth by (timestamp, sensor), as the query's records are.
    const std::optional<Rigid3d> gt_pose = gt.CamFromWorld(record);
    if (!gt_pose) continue;
    BenchQuery q;
    q.name = record.path;
    q.sensor_id = record.sensor_id;
    q.camera = query.Sensor(record.sensor_id).camera;
    q.gt = *gt_pose;
    q.image_path = RecordPath(query_dir, record);
    q.image = cv::imread(q.image_path.string(), cv::IMREAD_COLOR);
    if (q.image.empty()) throw InputError(q.image_path.string(), 0, "cannot read the query image");
    if (with_depth) {
      if (const KaptureRecord* d = gt.DepthRecordFor(record))
        q.depth = ReadKaptureDepth(RecordPath(gt_dir, *d).string(), q.camera.width, q.camera.height);
    }
    queries.push_back(std::move(q));
  }
  return queries;
}

nlohmann::json PoseAccuracy(const std::vector<std::optional<Rigid3d>>& est, const std::vector<BenchQuery>& queries) {
  if (est.size() != queries.size())
    throw InternalError("PoseAccuracy: " + std::to_string(est.size()) + " estimates for " +
                        std::to_string(queries.size()) + " queries");
  std::vector<double> t_err, r_err;
  int within[3] = {0, 0, 0}, wrong = 0;
  const double t_max[3] = {0.1, 0.25, 1.0}, r_max[3] = {1.0, 2.0, 5.0};
  for (size_t i = 0; i < queries.size(); ++i) {
    if (!est[i]) continue;
    const double t = CenterErrorM(*est[i], queries[i].gt);
    const double r = RotationErrorDeg(*est[i], queries[i].gt);
    t_err.push_back(t);
    r_err.push_back(r);
    for (int k = 0; k < 3; ++k) within[k] += (t <= t_max[k] && r <= r_max[k]);
    wrong += (t > kWrongPoseM || r > kWrongPoseDeg);
  }
  const double n = std::max<size_t>(1, queries.size());
  return {{"registered", t_err.size()},
          {"wrong", wrong},
          {"median_t_m", Median(t_err)},
          {"median_r_deg", Median(r_err)},
          {"recall", {{"0.1m_1deg", within[0] / n}, {"0.25m_2deg", within[1] / n}, {"1m_5deg", within[2] / n}}}};
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

double Mean(const std::vector<double>& v) {
  return v.empty() ? 0.0 : std::accumulate(v.begin(), v.end(), 0.0) / v.size();
}

double LoadAverage() {
  double load[1] = {0};
  return getloadavg(load, 1) == 1 ? load[0] : -1.0;
}

namespace {
double UsageMs(int who) {
  rusage usage{};
  getrusage(who, &usage);
  return (usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) * 1e3 +
         (usage.ru_utime.tv_usec + usage.ru_stime.tv_usec) / 1e3;
}
}  // namespace

double CpuMs() {
  timespec ts;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}
double ChildrenCpuMs() { return UsageMs(RUSAGE_CHILDREN); }

}  // namespace dnd::bench
