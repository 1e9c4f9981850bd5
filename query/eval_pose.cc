#include "query/eval_pose.h"

#include <algorithm>
#include <set>

#include <fmt/format.h>

#include "core/error.h"

namespace dnd {
namespace {

std::optional<double> Median(std::vector<double> v) {
  if (v.empty()) return std::nullopt;
  const size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + mid, v.end());
  double m = v[mid];
  if (v.size() % 2 == 0) m = 0.5 * (m + *std::max_element(v.begin(), v.begin() + mid));
  return m;
}

nlohmann::json OrNull(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(); }

struct Threshold {
  double t_m, r_deg;
};
constexpr Threshold kThresholds[3] = {{0.1, 1.0}, {0.25, 2.0}, {1.0, 5.0}};

}  // namespace

PoseEvalResult EvaluatePoses(const Kapture& gt, const Trajectories& estimate) {
  PoseEvalResult result;
  std::vector<double> t_errors, r_errors;
  int hits[3] = {0, 0, 0};
  std::set<std::pair<int64_t, std::string>> query_keys;
  for (const auto& record : gt.records_camera) {
    const std::optional<Rigid3d> gt_pose = gt.CamFromWorld(record);
    if (!gt_pose) continue;
    const auto key = std::make_pair(record.timestamp, record.sensor_id);
    if (!query_keys.insert(key).second) continue;
    PoseQueryError row;
    row.timestamp = record.timestamp;
    row.sensor_id = record.sensor_id;
    row.image = record.path;
    auto it = estimate.find(key);
    if (it != estimate.end()) {
      row.registered = true;
      row.t_m = CenterErrorM(it->second, *gt_pose);
      row.r_deg = RotationErrorDeg(it->second, *gt_pose);
      t_errors.push_back(row.t_m);
      r_errors.push_back(row.r_deg);
      for (int k = 0; k < 3; ++k) hits[k] += row.t_m <= kThresholds[k].t_m && row.r_deg <= kThresholds[k].r_deg;
      ++result.registered;
    }
    result.rows.push_back(row);
  }
  for (const auto& [key, pose] : estimate) result.unknown_estimates += !query_keys.count(key);
  result.queries = static_cast<int>(result.rows.size());
  result.median_t_m = Median(t_errors);
  result.median_r_deg = Median(r_errors);
  if (result.queries > 0) {
    result.recall_01m_1deg = static_cast<double>(hits[0]) / result.queries;
    result.recall_025m_2deg = static_cast<double>(hits[1]) / result.queries;
    result.recall_1m_5deg = static_cast<double>(hits[2]) / result.queries;
  }
  return result;
}

nlohmann::json PoseEvalResult::ToJson() const {
  return {{"queries", queries},
          {"registered", registered},
          {"median_t_m", OrNull(median_t_m)},
          {"median_r_deg", OrNull(median_r_deg)},
          {"recall", {{"0.1m_1deg", recall_01m_1deg}, {"0.25m_2deg", recall_025m_2deg}, {"1m_5deg", recall_1m_5deg}}},
          {"unknown_estimates", unknown_estimates}};
}

std::string PoseEvalResult::ToMarkdown() const {
  auto cell = [](const std::optional<double>& v, const char* f) {
    return v ? fmt::format(fmt::runtime(f), *v) : std::string("-");
  };
  std::string md = fmt::format("Pose evaluation: {} queries, {} registered ({:.1f}%)", queries, registered,
                               queries ? 100.0 * registered / queries : 0.0);
  if (unknown_estimates) md += fmt::format(", {} estimates match no query", unknown_estimates);
  md += "\n\n| registered | median t (m) | median R (deg) | (0.1 m, 1 deg) | (0.25 m, 2 deg) | (1 m, 5 deg) |\n";
  md += "|---|---|---|---|---|---|\n";
  md += fmt::format("| {}/{} | {} | {} | {:.3f} | {:.3f} | {:.3f} |\n", registered, queries,
                    cell(median_t_m, "{:.4f}"), cell(median_r_deg, "{:.3f}"), recall_01m_1deg, recall_025m_2deg,
                    recall_1m_5deg);
  return md;
}

std::string PoseEvalResult::ToCsv() const {
  std::string csv = "timestamp,sensor_id,image,registered,t_m,r_deg\n";
  for (const auto& r : rows) {
    csv += fmt::format("{},{},{},{},{},{}\n", r.timestamp, r.sensor_id, r.image, r.registered ? 1 : 0,
                       r.registered ? fmt::format("{}", r.t_m) : "", r.registered ? fmt::format("{}", r.r_deg) : "");
  }
  return csv;
}

}  // namespace dnd
