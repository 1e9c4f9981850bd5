// dnd serve --metrics (tools/serve_metrics.h): GET /metrics after known queries gives
// their counts by outcome, stage histograms whose buckets hold the fake pipeline's
// fixed stage times, and the queue gauges while queries wait; without the option
// /metrics is 404. Fake pipeline with a gate, so that "running" and "waiting" are
// states the test holds, not timings it hopes for.
#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <map>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "tools/query_server.h"
#include "tools/serve_metrics.h"

#include "tests/tools/raw_http.h"
#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

// Registers an image unless its first pixel is black; fixed stage times (ms); with
// `gated`, each query waits for Open() once it has started.
class GatedPipeline : public QueryPipeline {
 public:
  QueryResult Query(const cv::Mat& image, const Camera& camera, bool want_depth) const override {
    if (image.cols != camera.width || image.rows != camera.height) throw InputError("size");
    {
      std::unique_lock<std::mutex> lock(mutex_);
      ++started_;
      changed_.notify_all();
      changed_.wait(lock, [&] { return open_; });
    }
    QueryResult r;
    r.localization.registered = image.at<cv::Vec3b>(0, 0) != cv::Vec3b(0, 0, 0);
    if (!r.localization.registered) r.localization.reason = "fake: black corner";
    r.timing_ms = {
        {"localize", 40.0}, {"occluders.masks", 15.0}, {"reproject", 6.0}, {"complete", 120.0}, {"total", 170.0}};
    if (want_depth && r.registered()) r.depth = cv::Mat(image.size(), CV_32F, cv::Scalar(2.0f));
    return r;
  }
  QueryResult DepthAtPose(const cv::Mat& image, const Camera& camera, const Rigid3d&, const cv::Mat&, int,
                          uint64_t) const override {
    return Query(image, camera, true);
  }
  std::map<std::string, Camera> Cameras() const override {
    return {{"cam0", Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5)}};
  }
  nlohmann::json Describe() const override { return {{"method", "gated fake"}}; }

  void Close() {
    std::lock_guard<std::mutex> lock(mutex_);
    open_ = false;
  }
  void Open() {
    std::lock_guard<std::mutex> lock(mutex_);
    open_ = true;
    changed_.notify_all();
  }
  // Waits (at most 10 s) until `n` queries have started in all.
  bool WaitStarted(int n) const {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, std::chrono::seconds(10), [&] { return started_ >= n; });
  }

 private:
  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  mutable int started_ = 0;
  bool open_ = true;
};

struct MetricsServer {
  MetricsServer(bool metrics, int threads, int queue) : pipeline(std::make_shared<GatedPipeline>()) {
    QueryServerOptions options = test::LoopbackServerOptions();
    options.threads = threads;
    options.queue = queue;
    options.metrics = metrics;
    server = std::make_unique<QueryServer>(pipeline, options);
    port = server->Bind();
    thread = std::thread([this] { server->Run(); });
  }
  ~MetricsServer() {
    pipeline->Open();
    server->Stop();
    thread.join();
  }
  int Post(const std::string& target, const std::string& body) const {
    httplib::Client client("127.0.0.1", port);
    client.set_read_timeout(30, 0);
    const auto res = client.Post(target.c_str(), body, "image/png");
    return res ? res->status : -1;
  }
  // Every sample of GET /metrics: "name{labels}" -> value. Fails the test unless 200.
  std::map<std::string, double> Scrape() const {
    httplib::Client client("127.0.0.1", port);
    const auto res = client.Get("/metrics");
    EXPECT_TRUE(res && res->status == 200);
    if (!res) return {};
    EXPECT_EQ(res->get_header_value("Content-Type").rfind("text/plain; version=0.0.4", 0), 0u);
    return test::ParsePrometheusText(res->body);
  }
  std::shared_ptr<GatedPipeline> pipeline;
  std::unique_ptr<QueryServer> server;
  int port = 0;
  std::thread thread;
};

std::string Image(bool registers) {
  cv::Mat image(48, 64, CV_8UC3, cv::Scalar(90, 120, 200));
  if (!registers) image.at<cv::Vec3b>(0, 0) = cv::Vec3b(0, 0, 0);
  return test::EncodeImage(image, ".png");
}

std::string Stage(const std::string& name, const std::string& stage, const std::string& le = "") {
  return name + "{stage=\"" + stage + "\"" + (le.empty() ? "" : ",le=\"" + le + "\"") + "}";
}

TEST(ServeMetrics, ScrapeCountsQueriesByOutcomeAndStageTimesInTheirBuckets) {
  MetricsServer s(true, 1, 0);
  const std::string target = "/v1/query?camera=cam0";
  EXPECT_EQ(s.Post(target + "&depth=1", Image(true)), 200);
  EXPECT_EQ(s.Post(target, Image(true)), 200);
  EXPECT_EQ(s.Post(target, Image(false)), 200);
  EXPECT_EQ(s.Post(target + "&depth=1", Image(false)), 200);
  EXPECT_EQ(s.Post("/v1/query?camera=nope", Image(true)), 400);
  EXPECT_EQ(s.Post(target, ""), 400);
  // One query holds the only thread and the queue is 0: the next one is refused.
  s.pipeline->Close();
  std::thread held([&] { EXPECT_EQ(s.Post(target, Image(true)), 200); });
  ASSERT_TRUE(s.pipeline->WaitStarted(5));
  auto busy = s.Scrape();
  EXPECT_EQ(busy["dnd_queries_in_flight"], 1);
  EXPECT_EQ(busy["dnd_query_queue_depth"], 0);  // running, not waiting
  EXPECT_EQ(s.Post(target, Image(true)), 503);
  s.pipeline->Open();
  held.join();

  auto m = s.Scrape();
  EXPECT_EQ(m["dnd_queries_total{outcome=\"registered\"}"], 3);
  EXPECT_EQ(m["dnd_queries_total{outcome=\"not_registered\"}"], 2);
  EXPECT_EQ(m["dnd_queries_total{outcome=\"bad_request\"}"], 2);
  EXPECT_EQ(m["dnd_queries_total{outcome=\"rejected\"}"], 1);
  EXPECT_EQ(m["dnd_queries_total{outcome=\"failed\"}"], 0);
  EXPECT_EQ(m["dnd_queries_in_flight"], 0);
  EXPECT_EQ(m["dnd_query_queue_depth"], 0);
  EXPECT_EQ(m["dnd_query_threads"], 1);
  EXPECT_EQ(m["dnd_query_queue_capacity"], 0);

  // The fake's stage times: localize 40 ms lies in (25, 50] ms, complete 120 ms in
  // (100, 125] ms, for each of the 5 queries answered 200.
  const std::string h = "dnd_query_stage_seconds";
  EXPECT_EQ(m[Stage(h + "_count", "localize")], 5);
  EXPECT_EQ(m[Stage(h + "_bucket", "localize", "0.025")], 0);
  EXPECT_EQ(m[Stage(h + "_bucket", "localize", "0.05")], 5);
  EXPECT_NEAR(m[Stage(h + "_sum", "localize")], 5 * 0.040, 1e-9);
  EXPECT_EQ(m[Stage(h + "_bucket", "complete", "0.1")], 0);
  EXPECT_EQ(m[Stage(h + "_bucket", "complete", "0.125")], 5);
  EXPECT_NEAR(m[Stage(h + "_sum", "occluders.masks")], 5 * 0.015, 1e-9);
  EXPECT_EQ(m[Stage(h + "_count", "server_total")], 5);
  EXPECT_EQ(m[Stage(h + "_count", "decode")], 5);
  EXPECT_EQ(m[Stage(h + "_count", "encode")], 1);  // a depth answer only when registered
  // Every stage's buckets are cumulative and end in +Inf = _count.
  for (const std::string stage_name : {"localize", "server_total", "queue_wait"}) {
    double previous = 0;
    for (double le : ServeMetrics::StageBucketsSeconds()) {
      std::ostringstream text;
      text << le;
      const double count = m.at(Stage(h + "_bucket", stage_name, text.str()));
      EXPECT_GE(count, previous) << stage_name << " le " << le;
      previous = count;
    }
    EXPECT_EQ(m.at(Stage(h + "_bucket", stage_name, "+Inf")), m.at(Stage(h + "_count", stage_name))) << stage_name;
    EXPECT_GE(m.at(Stage(h + "_bucket", stage_name, "+Inf")), previous);
  }
  EXPECT_GE(m[Stage(h + "_sum", "server_total")], 0);
}

TEST(ServeMetrics, QueueDepthCountsTheQueriesWaitingForAThread) {
  MetricsServer s(true, 1, 2);
  const std::string target = "/v1/query?camera=cam0";
  s.pipeline->Close();
  std::vector<std::thread> clients;
  clients.emplace_back([&] { EXPECT_EQ(s.Post(target, Image(true)), 200); });
  ASSERT_TRUE(s.pipeline->WaitStarted(1));
  for (int i = 0; i < 2; ++i) clients.emplace_back([&] { EXPECT_EQ(s.Post(target, Image(true)), 200); });
  // Both are admitted and wait behind the first (polled, up to 10 s: they arrive on their own).
  std::map<std::string, double> m;
  for (int i = 0; i < 500 && m["dnd_queries_in_flight"] < 3; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    m = s.Scrape();
  }
  EXPECT_EQ(m["dnd_queries_in_flight"], 3);
  EXPECT_EQ(m["dnd_query_queue_depth"], 2);
  EXPECT_EQ(s.Post(target, Image(true)), 503);  // 1 thread + 2 waiting
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  s.pipeline->Open();
  for (auto& c : clients) c.join();
  m = s.Scrape();
  EXPECT_EQ(m["dnd_queries_total{outcome=\"registered\"}"], 3);
  EXPECT_EQ(m["dnd_queries_total{outcome=\"rejected\"}"], 1);
  EXPECT_EQ(m["dnd_query_queue_depth"], 0);
  // The two that waited did so for at least the 50 ms above.
  EXPECT_GE(m[Stage("dnd_query_stage_seconds_sum", "queue_wait")], 2 * 0.050);
}

TEST(ServeMetrics, WithoutTheOptionMetricsIsNotFound) {
  MetricsServer s(false, 1, 0);
  httplib::Client client("127.0.0.1", s.port);
  const auto res = client.Get("/metrics");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 404);
  EXPECT_NE(nlohmann::json::parse(res->body)["error"].get<std::string>().find("--metrics"), std::string::npos);
}

}  // namespace
}  // namespace dnd
