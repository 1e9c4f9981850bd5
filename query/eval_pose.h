#pragma once
// Pose evaluation (DESIGN.md §5 and §7): per query, the distance between estimated
// and GT camera centres (metres) and the angle between rotations (degrees); median
// over registered queries; recall at (0.1 m, 1 deg), (0.25 m, 2 deg), (1 m, 5 deg)
// over ALL queries (a query missing from the estimate counts as not registered).
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "core/rigid3.h"
#include "datasets/kapture.h"

namespace dnd {

// (timestamp, sensor id) -> cam_from_world, as in a kapture trajectories.txt (read
// with ReadKaptureTrajectories).
using Trajectories = KaptureTrajectories;

struct PoseQueryError {
  int64_t timestamp = 0;
  std::string sensor_id;
  std::string image;        // the query's image path
  bool registered = false;  // present in the estimate
  double t_m = 0;           // centre distance, metres (registered only)
  double r_deg = 0;         // rotation angle, degrees (registered only)
};

struct PoseEvalResult {
  int queries = 0;
  int registered = 0;
  int unknown_estimates = 0;           // estimated poses that match no GT query
  std::optional<double> median_t_m;    // over registered queries; empty if none
  std::optional<double> median_r_deg;
  double recall_01m_1deg = 0, recall_025m_2deg = 0, recall_1m_5deg = 0;  // fractions of queries
  std::vector<PoseQueryError> rows;

  // {"queries","registered","median_t_m","median_r_deg",
  //  "recall": {"0.1m_1deg","0.25m_2deg","1m_5deg"}, "unknown_estimates"}
  // (medians null when none registered)
  nlohmann::json ToJson() const;
  std::string ToMarkdown() const;
  std::string ToCsv() const;
};

// The queries are GT's camera records that have a GT pose; the estimate is looked
// up by (timestamp, sensor id). Estimates of unknown queries are ignored.
PoseEvalResult EvaluatePoses(const Kapture& gt, const Trajectories& estimate);

}  // namespace dnd
