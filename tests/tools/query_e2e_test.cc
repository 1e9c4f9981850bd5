// End to end on the synthetic `tiny` venue (seed 7, the demo's): dnd synth and
// dnd map run once and are cached between test processes (keyed by the dnd
// binary), then the demo, the query command, the robustness study and the service
// run on them. While a stage is not implemented (exit 3), the tests skip and say so.
#include <gtest/gtest.h>

#include <chrono>
#include <iostream>
#include <regex>
#include <thread>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "core/depth_io.h"
#include "core/fs.h"
#include "datasets/kapture.h"
#include "query/robustness.h"
#include "tests/test_util.h"
#include "tests/tools/child_process.h"
#include "tools/query_server.h"
#include "tools/report/base64.h"

#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

const test::DndWorld& World() {
  static const test::DndWorld world =
      test::CachedDndWorld("e2e_tiny7", "--preset tiny --seed 7 --threads 2", "--threads 2");
  return world;
}

#define DND_REQUIRE_TINY_WORLD() DND_REQUIRE_WORLD(World())

bool ShippedModelPresent() { return fs::exists(test::SourceDir() / "models" / "dnd_small.pt"); }

TEST(QueryEndToEnd, DemoWritesACompleteReport) {
  DND_REQUIRE_TINY_WORLD();
  const fs::path out = test::MakeTempDir("demo");
  std::string log;
  const int code = test::RunCommand(test::DndBinary().string() + " demo --threads 2 --frames 3 --input " +
                                        World().dataset.string() + " --map " + World().map.string() +
                                        " --out " + out.string(), &log);
  ASSERT_TRUE(fs::exists(out / "report.html")) << log;
  if (!ShippedModelPresent()) {
    // Honest about it: non-zero exit, and the report names the part that did not run.
    EXPECT_NE(code, 0);
    const std::string html = ReadTextFile(out / "report.html");
    EXPECT_NE(html.find("id=\"problems\""), std::string::npos);
    EXPECT_NE(html.find("network completion could not start"), std::string::npos);
    GTEST_SKIP() << "models/dnd_small.pt is not shipped yet; the demo reported the missing network";
  }
  EXPECT_EQ(code, 0) << test::Tail(log);
  EXPECT_NE(log.find("report: "), std::string::npos);
  const std::string html = ReadTextFile(out / "report.html");
  EXPECT_EQ(html.find("id=\"problems\""), std::string::npos) << "the report lists parts that did not run";
  EXPECT_NE(html.find("<table class=\"eigen\" data-part=\"F+B\""), std::string::npos);
  EXPECT_NE(html.find("<table class=\"eigen\" data-part=\"F\""), std::string::npos);
  // Map pictures + 3 frames x 5 panels.
  size_t images = 0;
  for (size_t p = html.find("data:image/png;base64,"); p != std::string::npos; p = html.find("data:image/png;base64,", p + 1)) ++images;
  EXPECT_GE(images, 2u + 3u * 5u);
  const auto eval = nlohmann::json::parse(ReadTextFile(out / "eval_depth.json"));
  for (const char* dense : {"network", "ipbasic", "nearest"}) {
    ASSERT_TRUE(eval.contains(dense)) << eval.dump();
    EXPECT_GT(eval[dense]["F+B"]["coverage"].get<double>(), 0.8) << dense;
  }
  const auto pose = nlohmann::json::parse(ReadTextFile(out / "eval_pose.json"));
  EXPECT_GE(pose["registered"].get<int>(), pose["queries"].get<int>() / 2);
  // The browser sees the same page.
  if (test::ChromiumAvailable()) {
    std::string why;
    const std::string dom = test::ChromiumDom(out / "report.html", &why);
    EXPECT_NE(dom.find("<table class=\"eigen\" data-part=\"F\""), std::string::npos) << why;
    EXPECT_NE(dom.find("<svg"), std::string::npos);
  }
  fs::remove_all(out);
}

TEST(QueryEndToEnd, QueryCommandWritesDepthAndPoses) {
  DND_REQUIRE_TINY_WORLD();
  const fs::path out = test::MakeTempDir("query") / "pred";
  std::string log;
  const int code = test::RunCommand(test::DndBinary().string() + " query --threads 2 --method ipbasic --map " +
                                        World().map.string() + " --input " + (World().dataset / "query").string() +
                                        " --out " + out.string(), &log);
  ASSERT_EQ(code, 0) << test::Tail(log);
  const Kapture pred = ReadKapture(out);
  const Kapture query = ReadKapture(World().dataset / "query");
  EXPECT_GE(pred.records_depth.size(), query.records_camera.size() * 8 / 10);
  EXPECT_EQ(pred.trajectories.size(), pred.records_depth.size());
  EXPECT_TRUE(fs::exists(out / "query_log.json"));
  fs::remove_all(out.parent_path());
}

// The localiser flags of dnd localize (tools/localizer_cli.h) reach dnd query's
// localiser: its pipeline line says the setting, and its log shows --top-k applied.
TEST(QueryEndToEnd, QueryRunsTheLocalizerSettingItIsGiven) {
  DND_REQUIRE_TINY_WORLD();
  const fs::path dir = test::MakeTempDir("query_localizer"), out = dir / "pred";
  std::string log;
  const int code = test::RunCommand(
      test::DndBinary().string() + " query --threads 2 --method ipbasic --no-doubled-octave-retry --no-rival " +
          "--rival-slide 2 --min-inliers 18 --top-k 4 --min-confidence 0.95 --map " + World().map.string() + " --input " +
          (World().dataset / "query").string() + " --out " + out.string(),
      &log);
  ASSERT_EQ(code, 0) << test::Tail(log);
  const std::string tag = "dnd query: pipeline ";
  const size_t at = log.find(tag);
  ASSERT_NE(at, std::string::npos) << test::Tail(log);
  const size_t from = at + tag.size();
  const nlohmann::json localizer = nlohmann::json::parse(log.substr(from, log.find('\n', from) - from))["localizer"];
  EXPECT_EQ(localizer["top_k"], 4) << localizer.dump();
  EXPECT_EQ(localizer["min_inliers"], 18) << localizer.dump();
  EXPECT_EQ(localizer["min_confidence"], 0.95) << localizer.dump();
  EXPECT_EQ(localizer["rival"], false) << localizer.dump();
  EXPECT_EQ(localizer["rival_slide_m"], 2.0) << localizer.dump();
  EXPECT_EQ(localizer["doubled_octave_retry"], false) << localizer.dump();
  // Each frame retrieved --top-k images (the default's 5 would show; 20 only on a
  // frame the wider fallback tried). A refused pose names the threshold given, a
  // registered one passed it (tiny seed 7 has none under 0.95 with --no-rival, so
  // these only guard the wiring; the localiser's tests refuse poses).
  int with_top_k = 0;
  for (const auto& entry : nlohmann::json::parse(ReadTextFile(out / "query_log.json"))) {
    const size_t retrieved = entry["retrieved"].size();
    EXPECT_NE(retrieved, 5u) << entry.dump();
    if (retrieved == 4) ++with_top_k;
    const std::string reason = entry.value("reason", "");
    if (reason.find("low confidence") != std::string::npos)
      EXPECT_NE(reason.find("(< 0.95)"), std::string::npos) << reason;
    if (entry["registered"].get<bool>()) EXPECT_GE(entry["confidence"].get<double>(), 0.95) << entry.dump();
  }
  EXPECT_GT(with_top_k, 0);
  fs::remove_all(dir);
}

// dnd serve takes the same flags, and its health answer says the setting.
TEST(QueryEndToEnd, ServeRunsTheLocalizerSettingItIsGiven) {
  DND_REQUIRE_TINY_WORLD();
  const fs::path dir = test::MakeTempDir("serve_localizer");
  test::ChildProcess serve({test::DndBinary().string(), "serve", "--map", World().map.string(), "--host", "127.0.0.1",
                            "--port", "0", "--threads", "1", "--method", "ipbasic", "--no-doubled-octave-retry",
                            "--no-rival", "--rival-slide", "2", "--min-confidence", "0.7"},
                           dir / "serve.out", dir / "serve.err");
  int port = -1;
  const std::regex listening("listening on http://127\\.0\\.0\\.1:([0-9]+)");
  for (const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(120);
       std::chrono::steady_clock::now() < end && port < 0 && serve.Running();) {
    std::smatch m;
    const std::string text = serve.Stdout();
    if (std::regex_search(text, m, listening)) port = std::stoi(m[1]);
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_GT(port, 0) << test::Tail(serve.Stderr(), 1500);
  httplib::Client client("127.0.0.1", port);
  const auto res = client.Get("/v1/health");
  ASSERT_TRUE(res && res->status == 200) << (res ? res->body.substr(0, 300) : "no answer");
  const nlohmann::json localizer = nlohmann::json::parse(res->body)["map"]["localizer"];
  EXPECT_EQ(localizer["min_confidence"], 0.7) << localizer.dump();
  EXPECT_EQ(localizer["rival"], false) << localizer.dump();
  EXPECT_EQ(localizer["rival_slide_m"], 2.0) << localizer.dump();
  EXPECT_EQ(localizer["doubled_octave_retry"], false) << localizer.dump();
  EXPECT_EQ(localizer["top_k"], LocalizerOptions{}.retrieval.top_k) << localizer.dump();
  serve.Stop();
  fs::remove_all(dir);
}

TEST(QueryEndToEnd, RobustnessIsReproducibleAndNoiseHurts) {
  DND_REQUIRE_TINY_WORLD();
  QueryPipelineOptions options;
  options.depth.completion.method = CompletionMethod::kIpBasic;
  options.depth.occluders.source = OccluderMaskSource::kGt;
  auto pipeline = QueryPipeline::Load(World().map, options);
  RobustnessOptions study;
  study.noise_deg = {10};
  study.points = {50};
  study.seed = 3;
  const auto a = RunRobustness(*pipeline, World().dataset / "query", World().dataset / "query_gt", study);
  const auto b = RunRobustness(*pipeline, World().dataset / "query", World().dataset / "query_gt", study);
  EXPECT_EQ(a.ToJson().dump(), b.ToJson().dump());
  ASSERT_EQ(a.noise.size(), 2u);
  EXPECT_EQ(a.noise[0].noise_deg, 0.0);
  EXPECT_EQ(a.noise[1].noise_deg, 10.0);
  EXPECT_GT(a.noise[1].eval.fb.abs_rel, a.noise[0].eval.fb.abs_rel);
  ASSERT_EQ(a.budget.size(), 1u);
  EXPECT_LE(a.budget[0].mean_prior_points, 50.0);
  const std::string md = a.ToMarkdown();
  EXPECT_NE(md.find("| 10 deg |"), std::string::npos);
  EXPECT_NE(md.find(" / "), std::string::npos);
}

// The product's depth targets (issue: metric dense depth) on the demo's venue, the
// built-in `tiny` seed 7 with the dense map `dnd demo` builds: `dnd query` with the
// shipped models is dense, F+B AbsRel <= 0.12, F AbsRel <= 0.20, and its F at least
// 20 % better than IP-Basic's at the same poses (at the last measurement 0.109,
// 0.191 and 1.418).
TEST(QueryEndToEnd, ShippedModelsMeetTheDepthTargetsOnTheDemoVenue) {
  const test::DndWorld world =
      test::CachedDndWorld("e2e_tiny7_dense", "--preset tiny --seed 7 --threads 2", "--dense --threads 2");
  DND_REQUIRE_WORLD(world);
  if (!ShippedModelPresent()) GTEST_SKIP() << "models/dnd_small.pt is not shipped";
  const fs::path out = test::MakeTempDir("targets");
  const std::string dnd = test::DndBinary().string();
  const std::string map = world.map.string(), query = (world.dataset / "query").string();
  const std::string gt = (world.dataset / "query_gt").string();
  std::string log;
  ASSERT_EQ(test::RunCommand(dnd + " query --threads 2 --map " + map + " --input " + query + " --out " +
                                 (out / "net").string(), &log), 0) << test::Tail(log);
  ASSERT_EQ(test::RunCommand(dnd + " depth --threads 2 --method ipbasic --map " + map + " --input " + query +
                                 " --poses " + (out / "net" / "sensors" / "trajectories.txt").string() + " --out " +
                                 (out / "ipbasic").string(), &log), 0) << test::Tail(log);
  auto evaluate = [&](const std::string& name) {
    std::string eval_log;
    EXPECT_EQ(test::RunCommand(dnd + " eval depth --gt " + gt + " --pred " + (out / name).string() + " --json " +
                                   (out / (name + ".json")).string(), &eval_log), 0) << test::Tail(eval_log);
    return nlohmann::json::parse(ReadTextFile(out / (name + ".json")));
  };
  const nlohmann::json net = evaluate("net"), ipbasic = evaluate("ipbasic");
  const double fb = net["F+B"]["abs_rel"], f = net["F"]["abs_rel"], f_ipbasic = ipbasic["F"]["abs_rel"];
  std::printf("dnd query, tiny seed 7 (dense map): F+B %.4f, F %.4f; IP-Basic F %.4f\n", fb, f, f_ipbasic);
  EXPECT_EQ(net["F+B"]["coverage"].get<double>(), 1.0);
  EXPECT_LE(fb, 0.12);
  EXPECT_LE(f, 0.20);
  EXPECT_LE(f, 0.8 * f_ipbasic);
  fs::remove_all(out);
}

// The warm-up runs every pooled depth pipeline once at load (what `dnd serve` does);
// it must leave the answers as they are.
TEST(QueryEndToEnd, WarmUpAtLoadChangesNoAnswer) {
  DND_REQUIRE_TINY_WORLD();
  QueryPipelineOptions cold;
  if (!ShippedModelPresent()) cold.depth.completion.method = CompletionMethod::kIpBasic;
  QueryPipelineOptions warm = cold;
  warm.warm_up = true;
  const auto a = QueryPipeline::Load(World().map, cold);
  const auto b = QueryPipeline::Load(World().map, warm);
  const Kapture query = ReadKapture(World().dataset / "query");
  const auto& record = query.records_camera.at(2);
  const cv::Mat image = ReadImage(RecordPath(World().dataset / "query", record).string());
  const Camera& camera = query.Sensor(record.sensor_id).camera;
  const QueryResult ra = a->Query(image, camera, true), rb = b->Query(image, camera, true);
  ASSERT_TRUE(ra.registered()) << ra.localization.reason;
  ASSERT_TRUE(rb.registered());
  EXPECT_LT((ra.localization.cam_from_world.translation - rb.localization.cam_from_world.translation).norm(), 1e-12);
  ASSERT_FALSE(ra.depth.empty());
  ASSERT_EQ(ra.depth.size(), rb.depth.size());
  EXPECT_EQ(cv::norm(ra.depth, rb.depth, cv::NORM_INF), 0.0);
}

// Finding the person masks on a side thread while the frame is localised must not
// change the answer, also when more callers than pooled pipelines share one pipeline
// (those fall back to one stage after the other).
TEST(QueryEndToEnd, OverlappedOccludersChangeNoAnswer) {
  DND_REQUIRE_TINY_WORLD();
  QueryPipelineOptions serial;
  if (!ShippedModelPresent()) serial.depth.completion.method = CompletionMethod::kIpBasic;
  serial.overlap_occluders = false;
  QueryPipelineOptions overlapped = serial;
  overlapped.overlap_occluders = true;
  const auto a = QueryPipeline::Load(World().map, serial);
  const auto b = QueryPipeline::Load(World().map, overlapped);
  const Kapture query = ReadKapture(World().dataset / "query");
  const auto& record = query.records_camera.at(2);
  const cv::Mat image = ReadImage(RecordPath(World().dataset / "query", record).string());
  const Camera& camera = query.Sensor(record.sensor_id).camera;
  const QueryResult expected = a->Query(image, camera, true);
  ASSERT_TRUE(expected.registered()) << expected.localization.reason;
  ASSERT_FALSE(expected.depth.empty());
  ASSERT_FALSE(expected.occluder_mask.empty());
  ASSERT_GT(cv::countNonZero(expected.occluder_mask), 0) << "the frame should show people";
  // Each person found is reported with the depth it was given and why.
  ASSERT_FALSE(expected.people.empty());
  int painted = 0;
  for (const PersonDepth& person : expected.people) {
    EXPECT_GT(person.pixels, 0);
    EXPECT_FALSE(person.source.empty());
    if (person.depth_m > 0) ++painted;
  }
  EXPECT_GT(painted, 0);
  EXPECT_EQ(expected.ToJson()["people"].size(), expected.people.size());

  std::vector<QueryResult> results(4);
  std::vector<std::thread> callers;
  for (auto& r : results) callers.emplace_back([&] { r = b->Query(image, camera, true); });
  for (auto& t : callers) t.join();
  for (const QueryResult& r : results) {
    ASSERT_TRUE(r.registered());
    EXPECT_LT((r.localization.cam_from_world.translation - expected.localization.cam_from_world.translation).norm(),
              1e-12);
    ASSERT_EQ(r.depth.size(), expected.depth.size());
    EXPECT_EQ(cv::norm(r.depth, expected.depth, cv::NORM_INF), 0.0);
    EXPECT_EQ(cv::norm(r.occluder_mask, expected.occluder_mask, cv::NORM_INF), 0.0);
    EXPECT_EQ(r.removed_pixels, expected.removed_pixels);
    ASSERT_EQ(r.people.size(), expected.people.size());
    for (size_t k = 0; k < r.people.size(); ++k) {
      EXPECT_EQ(r.people[k].instance, expected.people[k].instance);
      EXPECT_EQ(r.people[k].depth_m, expected.people[k].depth_m);
      EXPECT_EQ(r.people[k].source, expected.people[k].source);
    }
    EXPECT_GT(r.timing_ms.at("occluders.masks"), 0.0);
  }
}

TEST(QueryEndToEnd, ServerAnswersARealQueryWithPoseAndDepth) {
  DND_REQUIRE_TINY_WORLD();
  QueryPipelineOptions options;  // the shipped network, else a classical completion
  if (!ShippedModelPresent()) options.depth.completion.method = CompletionMethod::kIpBasic;
  std::shared_ptr<const QueryPipeline> pipeline = QueryPipeline::Load(World().map, options);
  const Kapture query = ReadKapture(World().dataset / "query");
  const Kapture gt = ReadKapture(World().dataset / "query_gt");
  QueryServer server(pipeline, test::LoopbackServerOptions(&query));
  const int port = server.Bind();
  std::thread thread([&] { server.Run(); });

  int registered = 0, tried = 0;
  for (size_t i = 0; i < query.records_camera.size() && tried < 3; i += 4, ++tried) {
    const auto& record = query.records_camera[i];
    const std::string body = ReadTextFile(RecordPath(World().dataset / "query", record));
    httplib::Client client("127.0.0.1", port);
    client.set_read_timeout(120, 0);
    auto res = client.Post(("/v1/query?depth=1&camera=" + record.sensor_id).c_str(), body, "image/png");
    ASSERT_TRUE(res);
    ASSERT_EQ(res->status, 200) << res->body;
    const auto j = nlohmann::json::parse(res->body);
    if (!j["registered"].get<bool>()) continue;
    const auto& p = j["pose"];
    const Rigid3d est = CamFromWorldFromKapture(p["qw"], p["qx"], p["qy"], p["qz"], p["tx"], p["ty"], p["tz"]);
    const auto truth = gt.CamFromWorld(record);
    ASSERT_TRUE(truth);
    // The localiser's measured recall on tiny is 0.85-0.93 (tests/localize), so one
    // sampled frame may come back registered but off; the service must still return
    // the localiser's pose unchanged, and at least two of the three must be right.
    // Depth is judged only at a right pose (at a wrong one it is wrong by design).
    const double center_m = CenterErrorM(est, *truth), rotation_deg = RotationErrorDeg(est, *truth);
    if (center_m >= 0.25 || rotation_deg >= 2.0) {
      std::cout << "[ INFO ] " << record.path << " registered off by " << center_m << " m, " << rotation_deg
                << " deg (localiser recall < 1)\n";
      continue;
    }
    ++registered;
    std::vector<unsigned char> png;
    ASSERT_TRUE(Base64Decode(j["depth_png"].get<std::string>(), &png));
    const cv::Mat depth_mm = cv::imdecode(png, cv::IMREAD_UNCHANGED);
    const Camera& camera = query.Sensor(record.sensor_id).camera;
    ASSERT_EQ(depth_mm.type(), CV_16U);
    ASSERT_EQ(depth_mm.cols, camera.width);
    const KaptureRecord* gt_record = gt.DepthRecordFor(record);
    ASSERT_NE(gt_record, nullptr);
    const cv::Mat gt_depth = ReadKaptureDepth(RecordPath(World().dataset / "query_gt", *gt_record).string(),
                                              camera.width, camera.height);
    // Dense and metric: the median ratio to GT is near 1 (robust to the few frames'
    // outliers, which the depth tests judge).
    std::vector<double> ratios;
    int valid = 0;
    for (int k = 0; k < gt_depth.rows * gt_depth.cols; ++k) {
      const double g = gt_depth.at<float>(k), d = depth_mm.at<uint16_t>(k) / 1000.0;
      if (d > 0) ++valid;
      if (g > 0.1 && g < 10 && d > 0) ratios.push_back(d / g);
    }
    EXPECT_GT(valid, gt_depth.rows * gt_depth.cols * 9 / 10);
    ASSERT_FALSE(ratios.empty());
    std::nth_element(ratios.begin(), ratios.begin() + ratios.size() / 2, ratios.end());
    EXPECT_GT(ratios[ratios.size() / 2], 0.8);
    EXPECT_LT(ratios[ratios.size() / 2], 1.25);
  }
  EXPECT_GE(registered, 2);
  server.Stop();
  thread.join();
}

}  // namespace
}  // namespace dnd
