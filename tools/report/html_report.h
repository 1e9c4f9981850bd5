#pragma once
// The self-contained HTML report of `dnd demo`: one file, every image embedded as a
// base64 PNG, plots as inline SVG, no script, no stylesheet or font from outside, so
// it opens offline in any browser and can be mailed as it is.
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/core.hpp>

#include "core/fs.h"

namespace dnd {

struct ReportFrame {
  std::string name;  // image path of the query
  std::string caption;  // e.g. pose error and prior points
  std::vector<std::pair<std::string, cv::Mat>> panels;  // caption -> 8-bit BGR picture
};

struct ReportMethod {
  std::string name;      // "network", "ipbasic", ...
  nlohmann::json eval;   // `eval depth` object {"frames", "F+B", "F"}; null: did not run
  std::string note;      // why it did not run, or what it is
};

struct ReportStageTime {
  std::string stage;
  double total_s = 0;   // wall time of the stage
  int items = 0;        // frames processed (0 = not per-frame)
  std::string note;
};

struct ReportData {
  std::string title = "dnd report";
  std::string summary;  // one paragraph of plain text
  std::vector<std::pair<std::string, std::string>> facts;  // key -> value
  std::vector<std::string> problems;  // stages that failed or were skipped (shown first)
  std::vector<std::pair<std::string, cv::Mat>> map_pictures;
  std::vector<ReportMethod> methods;
  nlohmann::json pose_eval;  // `eval pose` object, null when poses were not evaluated
  std::vector<ReportStageTime> stage_times;
  std::vector<std::string> plots_svg;  // from RenderSvgPlot
  std::vector<ReportFrame> frames;
  std::string reproduce;  // shell commands that reproduce the run
};

// Renders the whole page. Deterministic: the same data gives the same bytes.
std::string RenderHtmlReport(const ReportData& data);
// Renders and writes atomically (core WriteTextFile).
void WriteHtmlReport(const fs::path& path, const ReportData& data);

}  // namespace dnd
