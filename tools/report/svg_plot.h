#pragma once
// Small SVG line/scatter plots drawn by us, so the HTML report needs no script or
// external resource (every browser renders inline SVG).
#include <string>
#include <vector>

namespace dnd {

struct PlotSeries {
  std::string name;
  std::vector<double> x, y;  // same length; non-finite points are skipped
  bool lines = true;         // connect points in x order (false: scatter)
};

struct PlotOptions {
  std::string title;
  std::string x_label;
  std::string y_label;
  int width = 560;   // SVG user units (CSS pixels)
  int height = 340;
  bool log_x = false;   // logarithmic x axis (x <= 0 skipped)
  double y_min = 0.0;   // y axis starts here; the top is the data maximum (padded)
};

// Returns a standalone <svg> element with axes, ticks, labels, a legend and one
// colour per series. An empty plot (no finite point) says so inside the frame.
std::string RenderSvgPlot(const std::vector<PlotSeries>& series, const PlotOptions& options);

// Escapes &, <, >, " and ' for HTML/SVG text and attributes.
std::string HtmlEscape(const std::string& text);

}  // namespace dnd
