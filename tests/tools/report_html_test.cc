// The report generator: base64, SVG plots, the HTML page, and the page rendered by a
// real browser (headless Chromium) with every image and table present.
#include <gtest/gtest.h>

#include <fstream>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "tests/test_util.h"
#include "tools/report/base64.h"
#include "tools/report/figures.h"
#include "tools/report/html_report.h"
#include "tools/report/map_picture.h"
#include "tools/report/svg_plot.h"

namespace dnd {
namespace {

TEST(Base64, KnownAnswersAndRoundTrip) {
  // RFC 4648 section 10 test vectors.
  const std::pair<std::string, std::string> vectors[] = {
      {"", ""}, {"f", "Zg=="}, {"fo", "Zm8="}, {"foo", "Zm9v"},
      {"foob", "Zm9vYg=="}, {"fooba", "Zm9vYmE="}, {"foobar", "Zm9vYmFy"}};
  for (const auto& [plain, encoded] : vectors) {
    EXPECT_EQ(Base64Encode(reinterpret_cast<const unsigned char*>(plain.data()), plain.size()), encoded);
    std::vector<unsigned char> back;
    ASSERT_TRUE(Base64Decode(encoded, &back));
    EXPECT_EQ(std::string(back.begin(), back.end()), plain);
  }
  std::vector<unsigned char> all(256);
  for (int i = 0; i < 256; ++i) all[i] = static_cast<unsigned char>(i);
  std::vector<unsigned char> back;
  ASSERT_TRUE(Base64Decode(Base64Encode(all), &back));
  EXPECT_EQ(back, all);
  EXPECT_FALSE(Base64Decode("Zm9", &back));    // bad length
  EXPECT_FALSE(Base64Decode("Zm9*", &back));   // bad character
  EXPECT_FALSE(Base64Decode("Zg==Zg==", &back));  // padding inside
}

TEST(SvgPlot, DrawsSeriesAxesAndLegend) {
  PlotSeries a{"network", {1, 2, 3}, {0.1, 0.2, 0.15}, true};
  PlotSeries b{"ipbasic", {1, 2, 3}, {0.3, 0.35, std::nan("")}, false};
  PlotOptions options;
  options.title = "AbsRel <vs> depth";
  const std::string svg = RenderSvgPlot({a, b}, options);
  EXPECT_EQ(svg.rfind("<svg", 0), 0u);
  EXPECT_NE(svg.find("</svg>"), std::string::npos);
  EXPECT_NE(svg.find("<polyline"), std::string::npos);
  EXPECT_NE(svg.find(">network<"), std::string::npos);
  EXPECT_NE(svg.find(">ipbasic<"), std::string::npos);
  EXPECT_NE(svg.find("AbsRel &lt;vs&gt; depth"), std::string::npos);  // escaped
  // 3 + 2 finite points (the NaN is skipped).
  size_t circles = 0;
  for (size_t p = svg.find("<circle"); p != std::string::npos; p = svg.find("<circle", p + 1)) ++circles;
  EXPECT_EQ(circles, 5u);
  const std::string empty = RenderSvgPlot({}, options);
  EXPECT_NE(empty.find("no data"), std::string::npos);
}

TEST(Figures, AbsRelByDepthBinsKnownErrors) {
  cv::Mat gt(2, 2, CV_32F), pred(2, 2, CV_32F);
  gt.at<float>(0, 0) = 1.0f;  pred.at<float>(0, 0) = 1.1f;   // 0.1, bin [0.1, 1.1)
  gt.at<float>(0, 1) = 3.0f;  pred.at<float>(0, 1) = 3.6f;   // 0.2, bin [2.1, 3.1)
  gt.at<float>(1, 0) = 3.05f; pred.at<float>(1, 0) = 0.0f;   // no prediction: skipped
  gt.at<float>(1, 1) = 50.f;  pred.at<float>(1, 1) = 1.0f;   // beyond max: skipped
  AbsRelByDepth bins(0.1, 10.0, 1.0);
  bins.Add(gt, pred);
  ASSERT_EQ(bins.BinCenters().size(), 2u);
  EXPECT_NEAR(bins.BinCenters()[0], 0.6, 1e-9);
  EXPECT_NEAR(bins.BinCenters()[1], 2.6, 1e-9);
  EXPECT_NEAR(bins.MeanAbsRel()[0], 0.1, 1e-6);
  EXPECT_NEAR(bins.MeanAbsRel()[1], 0.2, 1e-6);
}

MapBundle PlaneMap() {
  // A floor (z = 0) with a box, seen by cameras looking along +x at 1.5 m height.
  MapBundle map;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 30; ++j) {
      MapPoint p;
      p.point_in_world = Eigen::Vector3f(i * 0.25f, j * 0.25f, (i > 15 && i < 25 && j > 10 && j < 20) ? 1.0f : 0.0f);
      p.color << 200, 100, 50;
      map.points.push_back(p);
    }
  for (int k = 0; k < 5; ++k) {
    MapImage image;
    // Camera looking along world +x, image-down = world -z: R rows = (0,-1,0), (0,0,-1), (1,0,0).
    Eigen::Matrix3d R;
    R << 0, -1, 0, 0, 0, -1, 1, 0, 0;
    const Eigen::Vector3d centre(k * 2.0, 3.0, 1.5);
    image.cam_from_world = Rigid3d::FromMatrix(R, -R * centre);
    map.images.push_back(image);
  }
  return map;
}

TEST(MapPicture, UpAxisFromCamerasAndNonEmptyPicture) {
  const MapBundle map = PlaneMap();
  EXPECT_GT(EstimateUpAxis(map).dot(Eigen::Vector3d::UnitZ()), 0.999);
  MapPictureOptions options;
  options.width = 320;
  options.height = 240;
  options.color_by_height = false;
  const cv::Mat picture = RenderMapPicture(map, options);
  ASSERT_EQ(picture.type(), CV_8UC3);
  EXPECT_EQ(picture.cols, 320);
  // Point colour (BGR 50,100,200) covers a good part of the picture.
  cv::Mat hit;
  cv::inRange(picture, cv::Scalar(50, 100, 200), cv::Scalar(50, 100, 200), hit);
  EXPECT_GT(cv::countNonZero(hit), 320 * 240 / 10);
  options.color_by_height = true;
  EXPECT_FALSE(RenderMapPicture(map, options).empty());
  EXPECT_FALSE(RenderMapPicture(MapBundle(), options).empty());  // says "no points"
}

ReportData SampleReport() {
  ReportData data;
  data.title = "test report";
  data.summary = "summary <b>not bold</b>";
  data.facts = {{"dataset", "tiny"}};
  data.problems = {"mapping failed"};
  data.map_pictures = {{"map", RenderMapPicture(PlaneMap())}};
  nlohmann::json m = {{"abs_rel", 0.1}, {"sq_rel", 0.02}, {"rmse", 0.3}, {"rmse_log", 0.12},
                      {"d1", 0.9}, {"d2", 0.97}, {"d3", 0.99}, {"pixels", 1000}, {"coverage", 1.0}};
  nlohmann::json worse = m;
  worse["abs_rel"] = 0.2;
  data.methods = {{"network", {{"frames", 3}, {"F+B", m}, {"F", m}}, ""},
                  {"ipbasic", {{"frames", 3}, {"F+B", worse}, {"F", worse}}, ""},
                  {"bilateral", nullptr, "model missing"}};
  data.pose_eval = {{"queries", 3}, {"registered", 3}, {"median_t_m", 0.01}, {"median_r_deg", 0.2},
                    {"recall", {{"0.1m_1deg", 1.0}, {"0.25m_2deg", 1.0}, {"1m_5deg", 1.0}}}};
  data.stage_times = {{"localise", 1.5, 3, ""}};
  data.plots_svg = {RenderSvgPlot({{"network", {1, 2}, {0.1, 0.2}, true}}, PlotOptions{})};
  cv::Mat depth(60, 80, CV_32F, cv::Scalar(2.0f));
  cv::Mat image(60, 80, CV_8UC3, cv::Scalar(10, 200, 30));
  ReportFrame frame;
  frame.name = "query/0001.png";
  frame.panels = {{"query", image}, {"prior", DepthPreview(depth, 0, 5)}, {"prediction", DepthPreview(depth, 0, 5)},
                  {"GT", DepthPreview(depth, 0, 5)}, {"error", ErrorMapPreview(depth * 1.1, depth)}};
  data.frames = {frame};
  return data;
}

size_t Count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

TEST(HtmlReport, SelfContainedWithTablesImagesAndPlots) {
  const std::string html = RenderHtmlReport(SampleReport());
  EXPECT_EQ(html, RenderHtmlReport(SampleReport()));  // deterministic
  EXPECT_EQ(Count(html, "<img src=\"data:image/png;base64,"), 6u);  // 1 map + 5 panels
  EXPECT_EQ(Count(html, "<table class=\"eigen\""), 2u);              // F+B and F
  EXPECT_EQ(Count(html, "<svg"), 1u);
  EXPECT_NE(html.find("summary &lt;b&gt;not bold"), std::string::npos);
  EXPECT_NE(html.find("mapping failed"), std::string::npos);
  EXPECT_NE(html.find("not run: model missing"), std::string::npos);
  EXPECT_NE(html.find("<td class=\"best\">0.100</td>"), std::string::npos);  // best AbsRel marked
  // No external resource: nothing fetched over the network or from files.
  EXPECT_EQ(html.find("http://"), std::string::npos);
  EXPECT_EQ(html.find("https://"), std::string::npos);
  EXPECT_EQ(html.find("src=\"file"), std::string::npos);
  EXPECT_EQ(html.find("<script"), std::string::npos);
  EXPECT_EQ(html.find("<link"), std::string::npos);
  // Every embedded PNG decodes.
  const std::string prefix = "data:image/png;base64,";
  int decoded = 0;
  for (size_t p = html.find(prefix); p != std::string::npos; p = html.find(prefix, p + 1)) {
    const size_t begin = p + prefix.size();
    const size_t end = html.find('"', begin);
    ASSERT_NE(end, std::string::npos);
    std::vector<unsigned char> bytes;
    ASSERT_TRUE(Base64Decode(html.substr(begin, end - begin), &bytes));
    EXPECT_FALSE(cv::imdecode(bytes, cv::IMREAD_UNCHANGED).empty());
    ++decoded;
  }
  EXPECT_EQ(decoded, 6);
}

TEST(HtmlReport, OpensInHeadlessChromiumWithAllImagesAndTables) {
  const fs::path dir = test::MakeTempDir("report_chromium");
  const fs::path path = dir / "report.html";
  WriteHtmlReport(path, SampleReport());
  std::string why;
  if (!test::ChromiumAvailable()) GTEST_SKIP() << "/usr/bin/chromium is absent (apt-get install chromium)";
  const std::string dom = test::ChromiumDom(path, &why);
  ASSERT_FALSE(dom.empty()) << why;
  // The browser parsed the page into the expected elements.
  EXPECT_NE(dom.find("<h1>test report</h1>"), std::string::npos);
  EXPECT_EQ(Count(dom, "<img src=\"data:image/png;base64,"), 6u);
  EXPECT_EQ(Count(dom, "<table class=\"eigen\""), 2u);
  EXPECT_GE(Count(dom, "<svg"), 1u);
  EXPECT_NE(dom.find("id=\"frames\""), std::string::npos);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dnd
