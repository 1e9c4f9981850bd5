// The dnd import / eval commands end to end: exit codes, one-line errors naming
// the bad file, nothing written on failure, and the real TUM sequence.
#include <gtest/gtest.h>

#include <fstream>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/depth_io.h"
#include "core/fs.h"
#include "datasets/colmap_model.h"
#include "datasets/kapture.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

struct CliRun {
  int code = 0;
  std::string stdout_text, stderr_text;
};

CliRun Dnd(const std::string& args) {
  const auto dir = test::MakeTempDir("cli");
  CliRun run;
  std::string out;
  run.code = test::RunCommand("( " + test::DndBinary().string() + " " + args + " > " + (dir / "out").string() +
                              " 2> " + (dir / "err").string() + " )", &out);
  run.stdout_text = ReadTextFile(dir / "out");
  run.stderr_text = ReadTextFile(dir / "err");
  fs::remove_all(dir);
  return run;
}

int Lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

// A tiny TUM folder (4 frames, 8x6).
fs::path TinyTum() {
  const auto dir = test::MakeTempDir("cli_tum");
  fs::create_directories(dir / "rgb");
  fs::create_directories(dir / "depth");
  std::ofstream assoc(dir / "associations.txt"), gt(dir / "groundtruth.txt");
  for (int i = 0; i < 4; ++i) {
    const std::string t = "10." + std::to_string(i);
    WriteImage((dir / "rgb" / (t + ".png")).string(), cv::Mat(6, 8, CV_8UC3, cv::Scalar(10 * i, 0, 0)));
    cv::Mat d(6, 8, CV_16UC1, cv::Scalar(5000 + 1000 * i));
    cv::imwrite((dir / "depth" / (t + ".png")).string(), d);
    assoc << t << " rgb/" << t << ".png " << t << " depth/" << t << ".png\n";
  }
  for (int k = 0; k <= 10; ++k) gt << 9.95 + 0.05 * k << " " << 0.01 * k << " 0 0 0 0 0 1\n";
  std::ofstream(dir / "camera.txt") << "PINHOLE 8 6 5 5 3.5 2.5\n";
  return dir;
}

TEST(ImportCli, HelpTeachesTheLayout) {
  const CliRun r = Dnd("import tum --help");
  EXPECT_EQ(r.code, 0);
  EXPECT_NE(r.stdout_text.find("--query-every"), std::string::npos);
  EXPECT_NE(r.stdout_text.find("query_gt"), std::string::npos);
  const CliRun e = Dnd("eval depth --help");
  EXPECT_EQ(e.code, 0);
  EXPECT_NE(e.stdout_text.find("--median-scale"), std::string::npos);
}

TEST(ImportCli, TinySequenceImportsAndEvaluates) {
  const auto in = TinyTum();
  const auto out = test::MakeTempDir("cli_out") / "ds";
  const CliRun r = Dnd("import tum --in " + in.string() + " --out " + out.string() + " --query-every 2");
  ASSERT_EQ(r.code, 0) << r.stderr_text;
  EXPECT_EQ(ReadKapture(out / "query").records_camera.size(), 2u);  // frames 1, 3
  EXPECT_EQ(ReadKapture(out / "mapping").records_camera.size(), 2u);
  // GT against itself through the CLI: zero error, JSON keys and CSV beside it.
  const auto json = out.parent_path() / "depth.json";
  const CliRun e = Dnd("eval depth --gt " + (out / "query_gt").string() + " --pred " + (out / "query_gt").string() +
                    " --json " + json.string());
  ASSERT_EQ(e.code, 0) << e.stderr_text;
  const auto j = nlohmann::json::parse(ReadTextFile(json));
  EXPECT_EQ(j["frames"], 2);
  EXPECT_EQ(j["F+B"]["abs_rel"].get<double>(), 0.0);
  EXPECT_EQ(j["F+B"]["pixels"], 2 * 8 * 6);
  EXPECT_EQ(j["F"]["pixels"], 0);
  EXPECT_TRUE(fs::exists(out.parent_path() / "depth.csv"));
  EXPECT_NE(e.stdout_text.find("| F+B |"), std::string::npos);
  const auto pjson = out.parent_path() / "pose.json";
  const CliRun p = Dnd("eval pose --gt " + (out / "query_gt").string() + " --est " +
                    (out / "query_gt" / "sensors" / "trajectories.txt").string() + " --json " + pjson.string());
  ASSERT_EQ(p.code, 0) << p.stderr_text;
  const auto pj = nlohmann::json::parse(ReadTextFile(pjson));
  EXPECT_EQ(pj["queries"], 2);
  EXPECT_EQ(pj["registered"], 2);
  EXPECT_EQ(pj["recall"]["0.1m_1deg"].get<double>(), 1.0);
}

TEST(ImportCli, BadInputGivesOneLineNamingTheFileAndWritesNothing) {
  const auto in = TinyTum();
  const auto parent = test::MakeTempDir("cli_bad");
  const auto out = parent / "ds";
  // Missing folder.
  CliRun r = Dnd("import tum --in " + (in / "absent").string() + " --out " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_EQ(Lines(r.stderr_text), 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find((in / "absent").string()), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(out));
  // Unknown camera model.
  std::ofstream(in / "camera.txt") << "FISHEYE 8 6 5 5 3.5 2.5\n";
  r = Dnd("import tum --in " + in.string() + " --out " + out.string());
  EXPECT_NE(r.code, 0);
  EXPECT_EQ(Lines(r.stderr_text), 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("camera.txt:1"), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("FISHEYE"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(out));
  std::ofstream(in / "camera.txt") << "PINHOLE 8 6 5 5 3.5 2.5\n";
  // Depth PNG of the wrong size (fails mid-way, inside the staging folder).
  cv::imwrite((in / "depth" / "10.2.png").string(), cv::Mat(3, 4, CV_16UC1, cv::Scalar(1)));
  r = Dnd("import tum --in " + in.string() + " --out " + out.string() + " --query-every 2");
  EXPECT_NE(r.code, 0);
  EXPECT_EQ(Lines(r.stderr_text), 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("10.2.png"), std::string::npos) << r.stderr_text;
  EXPECT_TRUE(fs::is_empty(parent));
  cv::imwrite((in / "depth" / "10.2.png").string(), cv::Mat(6, 8, CV_16UC1, cv::Scalar(1)));
  ASSERT_EQ(Dnd("import tum --in " + in.string() + " --out " + out.string() + " --query-every 2").code, 0);

  // Malformed kapture line in the GT: eval fails naming file:line, no JSON.
  const auto json = parent / "e.json";
  const fs::path records = out / "query_gt" / "sensors" / "records_depth.txt";
  std::ofstream(records, std::ios::app) << "12, cam0_depth\n";
  r = Dnd("eval depth --gt " + (out / "query_gt").string() + " --pred " + (out / "query_gt").string() +
          " --json " + json.string());
  EXPECT_NE(r.code, 0);
  EXPECT_EQ(Lines(r.stderr_text), 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find(records.string() + ":"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(json));
  // Depth file of the wrong size in the prediction.
  const auto pred = parent / "pred";
  fs::copy(out / "mapping", pred, fs::copy_options::recursive);
  const Kapture mapping = ReadKapture(pred);
  fs::resize_file(RecordPath(pred, mapping.records_depth[0]), 7);
  r = Dnd("eval depth --gt " + (out / "mapping").string() + " --pred " + pred.string() + " --json " + json.string());
  EXPECT_NE(r.code, 0);
  EXPECT_EQ(Lines(r.stderr_text), 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find(mapping.records_depth[0].path), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(json));
  // Malformed estimate file.
  std::ofstream(parent / "est.txt") << "1, cam0, 1, 0, 0\n";
  r = Dnd("eval pose --gt " + (out / "mapping").string() + " --est " + (parent / "est.txt").string() +
          " --json " + json.string());
  EXPECT_NE(r.code, 0);
  EXPECT_EQ(Lines(r.stderr_text), 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("est.txt:1"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(json));
}

TEST(ImportCli, ColmapModelBecomesMappingKapture) {
  const auto dir = test::MakeTempDir("cli_colmap");
  ColmapModel model;
  model.cameras[2] = {2, Camera::Pinhole(8, 6, 5, 5, 3.5, 2.5)};
  const Rigid3d pose(Eigen::Quaterniond(Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX())), Eigen::Vector3d(1, 2, 3));
  model.images[4] = {4, 2, "a/img.png", pose, {}, {}};
  WriteColmapModel(dir / "sparse", model, ColmapFormat::kBinary);
  WriteImage((dir / "images" / "a" / "img.png").string(), cv::Mat(6, 8, CV_8UC3, cv::Scalar(1, 2, 3)));
  const auto out = dir / "ds";
  const CliRun r = Dnd("import colmap --model " + (dir / "sparse").string() + " --images " +
                       (dir / "images").string() + " --out " + out.string());
  ASSERT_EQ(r.code, 0) << r.stderr_text;
  const Kapture k = ReadKapture(out / "mapping");
  ASSERT_EQ(k.records_camera.size(), 1u);
  EXPECT_TRUE(fs::is_regular_file(RecordPath(out / "mapping", k.records_camera[0])));
  const auto back = k.CamFromWorld(k.records_camera[0]);
  ASSERT_TRUE(back.has_value());
  EXPECT_LT(back->rotation.angularDistance(pose.rotation), 1e-12);
  EXPECT_NEAR(k.Sensor(k.records_camera[0].sensor_id).camera.PrincipalX(), 3.5, 1e-12);
  // Missing image: error naming it, nothing written.
  fs::remove(dir / "images" / "a" / "img.png");
  const CliRun bad = Dnd("import colmap --model " + (dir / "sparse").string() + " --images " +
                         (dir / "images").string() + " --out " + (dir / "ds2").string());
  EXPECT_NE(bad.code, 0);
  EXPECT_NE(bad.stderr_text.find("img.png"), std::string::npos) << bad.stderr_text;
  EXPECT_FALSE(fs::exists(dir / "ds2"));
}

TEST(ImportCli, RealTumSequenceGives119Frames) {
  const fs::path data = test::SharedDataDir();
  DND_REQUIRE_SHARED_DATA(data);
  const auto out = test::MakeTempDir("cli_real") / "ds";
  const CliRun r = Dnd("import tum --in " + (data / "tum_fr1_rpy_dev").string() + " --out " + out.string() +
                    " --query-every 5");
  ASSERT_EQ(r.code, 0) << r.stderr_text;
  EXPECT_NE(r.stdout_text.find("119 frames"), std::string::npos) << r.stdout_text;
  const Kapture mapping = ReadKapture(out / "mapping");
  const Kapture query = ReadKapture(out / "query");
  const Kapture query_gt = ReadKapture(out / "query_gt");
  EXPECT_EQ(mapping.records_camera.size() + query.records_camera.size(), 119u);
  EXPECT_FALSE(query.HasTrajectories());
  EXPECT_FALSE(query.HasDepth());
  EXPECT_EQ(query_gt.trajectories.size(), query.records_camera.size());
  EXPECT_EQ(query_gt.records_depth.size(), query.records_camera.size());
  fs::remove_all(out.parent_path());
}

}  // namespace
}  // namespace dnd
