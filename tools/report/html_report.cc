#include "tools/report/html_report.h"

#include <cmath>
#include <limits>

#include <fmt/format.h>

#include "tools/report/base64.h"
#include "tools/report/svg_plot.h"

namespace dnd {
namespace {

const char kStyle[] = R"(
body{font-family:sans-serif;margin:24px;max-width:1400px;color:#222}
h1{margin-bottom:4px} h2{border-bottom:1px solid #ccc;padding-bottom:3px;margin-top:32px}
table{border-collapse:collapse;margin:8px 0} td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}
th{background:#eee} td.l,th.l{text-align:left} .best{font-weight:bold;background:#e6f4e6}
.problems{background:#fff3cd;border:1px solid #e0c060;padding:8px 14px}
.frame{margin:10px 0 18px 0} .strip{display:flex;flex-wrap:wrap;gap:4px} .strip img{display:block}
figure{margin:0} figcaption{font-size:12px;color:#444} pre{background:#f5f5f5;padding:8px;overflow-x:auto}
.plots{display:flex;flex-wrap:wrap;gap:12px}
)";

// Metric columns of the Eigen table: key, header, lower-is-better.
struct Column {
  const char* key;
  const char* header;
  bool lower_better;
};
const Column kColumns[] = {{"abs_rel", "AbsRel", true}, {"sq_rel", "SqRel", true},
                           {"rmse", "RMSE (m)", true},  {"rmse_log", "RMSElog", true},
                           {"d1", "&delta;&lt;1.25", false}, {"d2", "&delta;&lt;1.25&sup2;", false},
                           {"d3", "&delta;&lt;1.25&sup3;", false}, {"coverage", "coverage", false},
                           {"pixels", "pixels", false}};

bool GetNumber(const nlohmann::json& j, const char* key, double* v) {
  if (!j.is_object() || !j.contains(key) || !j[key].is_number()) return false;
  *v = j[key].get<double>();
  return std::isfinite(*v);
}

std::string EigenTable(const std::vector<ReportMethod>& methods, const char* part) {
  std::string html = "<table class=\"eigen\" data-part=\"" + std::string(part) + "\">\n<tr><th class=\"l\">method</th>";
  for (const auto& c : kColumns) html += fmt::format("<th>{}</th>", c.header);
  html += "</tr>\n";
  // Best value per column over methods with pixels (coverage and pixels are not ranked).
  std::vector<double> best(std::size(kColumns), std::numeric_limits<double>::quiet_NaN());
  for (const auto& m : methods) {
    if (!m.eval.is_object() || !m.eval.contains(part)) continue;
    const auto& e = m.eval[part];
    double pixels = 0;
    if (!GetNumber(e, "pixels", &pixels) || pixels <= 0) continue;
    for (size_t i = 0; i + 2 < std::size(kColumns); ++i) {
      double v;
      if (!GetNumber(e, kColumns[i].key, &v)) continue;
      if (std::isnan(best[i]) || (kColumns[i].lower_better ? v < best[i] : v > best[i])) best[i] = v;
    }
  }
  for (const auto& m : methods) {
    html += fmt::format("<tr><td class=\"l\">{}</td>", HtmlEscape(m.name));
    if (!m.eval.is_object() || !m.eval.contains(part)) {
      html += fmt::format("<td class=\"l\" colspan=\"{}\">not run{}</td></tr>\n", std::size(kColumns),
                          m.note.empty() ? "" : ": " + HtmlEscape(m.note));
      continue;
    }
    const auto& e = m.eval[part];
    double pixels = 0;
    GetNumber(e, "pixels", &pixels);
    for (size_t i = 0; i < std::size(kColumns); ++i) {
      double v;
      if (!GetNumber(e, kColumns[i].key, &v) || (pixels <= 0 && i + 1 < std::size(kColumns))) {
        html += "<td>&ndash;</td>";
        continue;
      }
      const bool is_best = i + 2 < std::size(kColumns) && v == best[i];
      const std::string text = kColumns[i].key == std::string("pixels")
                                   ? fmt::format("{:.0f}", v)
                                   : fmt::format("{:.3f}", v);
      html += fmt::format("<td{}>{}</td>", is_best ? " class=\"best\"" : "", text);
    }
    html += "</tr>\n";
  }
  html += "</table>\n";
  return html;
}

std::string Img(const cv::Mat& image, const std::string& alt) {
  if (image.empty()) return "<span>(no image)</span>";
  return fmt::format("<img src=\"{}\" alt=\"{}\" width=\"{}\" height=\"{}\">", PngDataUri(image),
                     HtmlEscape(alt), image.cols, image.rows);
}

std::string JsonNumber(const nlohmann::json& j, const char* key, const char* format) {
  double v;
  if (!GetNumber(j, key, &v)) return "&ndash;";
  return fmt::format(fmt::runtime(format), v);
}

}  // namespace

std::string RenderHtmlReport(const ReportData& data) {
  std::string html = "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n";
  html += fmt::format("<title>{}</title>\n<style>{}</style>\n</head>\n<body>\n", HtmlEscape(data.title), kStyle);
  html += fmt::format("<h1>{}</h1>\n", HtmlEscape(data.title));
  if (!data.summary.empty()) html += fmt::format("<p>{}</p>\n", HtmlEscape(data.summary));

  if (!data.problems.empty()) {
    html += "<div class=\"problems\" id=\"problems\"><b>Parts that did not run or failed:</b><ul>\n";
    for (const auto& p : data.problems) html += fmt::format("<li>{}</li>\n", HtmlEscape(p));
    html += "</ul></div>\n";
  }
  if (!data.facts.empty()) {
    html += "<h2 id=\"run\">Run</h2>\n<table class=\"facts\">\n";
    for (const auto& [k, v] : data.facts)
      html += fmt::format("<tr><th class=\"l\">{}</th><td class=\"l\">{}</td></tr>\n", HtmlEscape(k), HtmlEscape(v));
    html += "</table>\n";
  }

  html += "<h2 id=\"map\">Map</h2>\n<div class=\"strip\">\n";
  if (data.map_pictures.empty()) html += "<p>No map picture (the map was not built).</p>\n";
  for (const auto& [caption, image] : data.map_pictures)
    html += fmt::format("<figure class=\"map\">{}<figcaption>{}</figcaption></figure>\n",
                        Img(image, caption), HtmlEscape(caption));
  html += "</div>\n";

  html += "<h2 id=\"depth\">Depth accuracy</h2>\n";
  html += "<p>Eigen metrics over pixels with valid GT and a valid prediction; F+B = whole image, "
          "F = person pixels only. Best value per column in bold.</p>\n";
  html += "<h3>F+B (whole scene)</h3>\n" + EigenTable(data.methods, "F+B");
  html += "<h3>F (people only)</h3>\n" + EigenTable(data.methods, "F");
  for (const auto& m : data.methods)
    if (m.eval.is_object() && !m.note.empty())
      html += fmt::format("<p><b>{}</b>: {}</p>\n", HtmlEscape(m.name), HtmlEscape(m.note));

  if (!data.plots_svg.empty()) {
    html += "<h2 id=\"plots\">Plots</h2>\n<div class=\"plots\">\n";
    for (const auto& svg : data.plots_svg) html += svg;  // our own SVG, already escaped
    html += "</div>\n";
  }

  html += "<h2 id=\"pose\">Pose</h2>\n";
  if (data.pose_eval.is_object()) {
    const auto& p = data.pose_eval;
    const auto recall = p.value("recall", nlohmann::json::object());
    html += "<table class=\"pose\">\n<tr><th>queries</th><th>registered</th><th>median t (m)</th>"
            "<th>median R (&deg;)</th><th>recall 0.1 m, 1&deg;</th><th>recall 0.25 m, 2&deg;</th>"
            "<th>recall 1 m, 5&deg;</th></tr>\n";
    html += fmt::format("<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>\n</table>\n",
                        JsonNumber(p, "queries", "{:.0f}"), JsonNumber(p, "registered", "{:.0f}"),
                        JsonNumber(p, "median_t_m", "{:.4f}"), JsonNumber(p, "median_r_deg", "{:.3f}"),
                        JsonNumber(recall, "0.1m_1deg", "{:.3f}"), JsonNumber(recall, "0.25m_2deg", "{:.3f}"),
                        JsonNumber(recall, "1m_5deg", "{:.3f}"));
  } else {
    html += "<p>Poses were not evaluated (no localisation or no GT poses).</p>\n";
  }

  html += "<h2 id=\"time\">Time per stage</h2>\n<table class=\"time\">\n"
          "<tr><th class=\"l\">stage</th><th>total (s)</th><th>items</th><th>per item (ms)</th><th class=\"l\">note</th></tr>\n";
  for (const auto& t : data.stage_times) {
    html += fmt::format("<tr><td class=\"l\">{}</td><td>{:.2f}</td><td>{}</td><td>{}</td><td class=\"l\">{}</td></tr>\n",
                        HtmlEscape(t.stage), t.total_s, t.items > 0 ? std::to_string(t.items) : "&ndash;",
                        t.items > 0 ? fmt::format("{:.1f}", 1000.0 * t.total_s / t.items) : "&ndash;",
                        HtmlEscape(t.note));
  }
  html += "</table>\n";

  html += "<h2 id=\"frames\">Frames</h2>\n";
  if (data.frames.empty()) html += "<p>No frames to show.</p>\n";
  for (const auto& f : data.frames) {
    html += fmt::format("<div class=\"frame\"><h3>{}</h3>\n", HtmlEscape(f.name));
    if (!f.caption.empty()) html += fmt::format("<p>{}</p>\n", HtmlEscape(f.caption));
    html += "<div class=\"strip\">\n";
    for (const auto& [caption, image] : f.panels)
      html += fmt::format("<figure>{}<figcaption>{}</figcaption></figure>\n", Img(image, caption),
                          HtmlEscape(caption));
    html += "</div></div>\n";
  }
  if (!data.reproduce.empty())
    html += fmt::format("<h2 id=\"reproduce\">Reproduce</h2>\n<pre>{}</pre>\n", HtmlEscape(data.reproduce));
  html += "</body>\n</html>\n";
  return html;
}

void WriteHtmlReport(const fs::path& path, const ReportData& data) {
  WriteTextFile(path, RenderHtmlReport(data));
}

}  // namespace dnd
