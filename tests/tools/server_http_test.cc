// The query service over real HTTP, with a fake pipeline (fast, deterministic) so
// that the HTTP contract, concurrency, admission control and robustness to hostile
// clients are tested on their own; the real pipeline is in query_e2e_test.cc.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <random>
#include <thread>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "tools/query_server.h"
#include "tools/report/base64.h"

#include "tests/tools/raw_http.h"
#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

// Registers every image; depth = 2 m everywhere. Optionally slow, to fill the queue.
class FakePipeline : public QueryPipeline {
 public:
  explicit FakePipeline(int delay_ms = 0) : delay_ms_(delay_ms) {}
  QueryResult Query(const cv::Mat& image, const Camera& camera, bool want_depth) const override {
    if (image.cols != camera.width || image.rows != camera.height) throw InputError("size");
    if (delay_ms_ > 0) std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms_));
    ++calls;
    QueryResult r;
    r.localization.registered = true;
    r.localization.num_inliers = 123;
    r.localization.cam_from_world.translation = Eigen::Vector3d(1, 2, 3);
    r.timing_ms["localize"] = 1.0;
    if (want_depth) r.depth = cv::Mat(image.size(), CV_32F, cv::Scalar(2.0f));
    return r;
  }
  QueryResult DepthAtPose(const cv::Mat& image, const Camera& camera, const Rigid3d&, const cv::Mat&, int,
                          uint64_t) const override {
    return Query(image, camera, true);
  }
  std::map<std::string, Camera> Cameras() const override {
    return {{"cam0", Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5)}};
  }
  nlohmann::json Describe() const override { return {{"points", 0}, {"method", "fake"}}; }
  mutable std::atomic<int> calls{0};

 private:
  int delay_ms_;
};

struct RunningServer {
  explicit RunningServer(std::shared_ptr<const QueryPipeline> pipeline, int threads = 2, int queue = 32) {
    QueryServerOptions options = test::LoopbackServerOptions();
    options.threads = threads;
    options.queue = queue;
    options.read_timeout_s = 2;
    server = std::make_unique<QueryServer>(pipeline, options);
    port = server->Bind();
    thread = std::thread([this] { server->Run(); });
  }
  ~RunningServer() {
    server->Stop();
    thread.join();
  }
  httplib::Client Client() const {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(30, 0);
    return c;
  }
  std::unique_ptr<QueryServer> server;
  int port = 0;
  std::thread thread;
};

TEST(QueryServer, HealthAnswersOk) {
  RunningServer s(std::make_shared<FakePipeline>());
  auto res = s.Client().Get("/v1/health");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
  const auto j = nlohmann::json::parse(res->body);
  EXPECT_EQ(j["status"], "ok");
  EXPECT_EQ(j["cameras"][0]["id"], "cam0");
  EXPECT_EQ(j["threads"], 2);
}

TEST(QueryServer, QueryReturnsPoseAndDepthPngInMillimetres) {
  RunningServer s(std::make_shared<FakePipeline>());
  auto res = s.Client().Post("/v1/query?camera=cam0&depth=1", test::NoiseImage(64, 48), "image/png");
  ASSERT_TRUE(res);
  ASSERT_EQ(res->status, 200) << res->body;
  const auto j = nlohmann::json::parse(res->body);
  EXPECT_TRUE(j["registered"]);
  EXPECT_EQ(j["inliers"], 123);
  EXPECT_DOUBLE_EQ(j["pose"]["tz"].get<double>(), 3.0);
  EXPECT_DOUBLE_EQ(j["pose"]["qw"].get<double>(), 1.0);
  EXPECT_TRUE(j["timing_ms"].contains("localize"));
  EXPECT_TRUE(j["timing_ms"].contains("server_total"));
  std::vector<unsigned char> png;
  ASSERT_TRUE(Base64Decode(j["depth_png"].get<std::string>(), &png));
  const cv::Mat depth = cv::imdecode(png, cv::IMREAD_UNCHANGED);
  ASSERT_EQ(depth.type(), CV_16U);
  EXPECT_EQ(depth.cols, 64);
  EXPECT_EQ(depth.at<uint16_t>(10, 10), 2000);  // 2 m in millimetres

  auto no_depth = s.Client().Post("/v1/query?camera=cam0", test::NoiseImage(64, 48), "image/png");
  ASSERT_TRUE(no_depth);
  EXPECT_EQ(no_depth->status, 200);
  EXPECT_FALSE(nlohmann::json::parse(no_depth->body).contains("depth_png"));
}

void ExpectJsonError(const httplib::Result& res, int status, const std::string& needle) {
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, status) << res->body;
  const auto j = nlohmann::json::parse(res->body, nullptr, false);
  ASSERT_TRUE(j.is_object()) << res->body;
  ASSERT_TRUE(j.contains("error"));
  EXPECT_NE(j["error"].get<std::string>().find(needle), std::string::npos) << j["error"];
}

TEST(QueryServer, BadInputGets400WithJsonError) {
  auto pipeline = std::make_shared<FakePipeline>();
  RunningServer s(pipeline);
  auto c = s.Client();
  ExpectJsonError(c.Post("/v1/query?camera=cam0", "this is not an image", "image/png"), 400, "decodable");
  ExpectJsonError(c.Post("/v1/query?camera=cam0", "", "image/png"), 400, "empty");
  ExpectJsonError(c.Post("/v1/query?camera=nope", test::NoiseImage(64, 48), "image/png"), 400, "unknown camera");
  ExpectJsonError(c.Post("/v1/query", test::NoiseImage(64, 48), "image/png"), 400, "camera");
  ExpectJsonError(c.Post("/v1/query?camera=cam0", test::NoiseImage(32, 48), "image/png"), 400, "32x48");
  ExpectJsonError(c.Post("/v1/query?camera=cam0&depth=maybe", test::NoiseImage(64, 48), "image/png"), 400, "depth");
  const std::string png = test::NoiseImage(64, 48);
  ExpectJsonError(c.Post("/v1/query?camera=cam0", png.substr(0, png.size() / 2), "image/png"), 400, "decodable");
  ExpectJsonError(c.Get("/v1/nothing"), 404, "no such endpoint");
  // curl --data-binary without -H declares a form type: the body is still taken raw
  // (not parsed as form fields, not capped at httplib's 8 KB for forms), so this one
  // reaches the decoder.
  ExpectJsonError(c.Post("/v1/query?camera=cam0", std::string(20000, 'x'), "application/x-www-form-urlencoded"),
                  400, "decodable");
  EXPECT_EQ(pipeline->calls, 0);  // nothing bad reached the pipeline
  EXPECT_EQ(s.server->stats().bad, 8);
}

TEST(QueryServer, TwentyFourConcurrentQueriesAllAnswered) {
  auto pipeline = std::make_shared<FakePipeline>(20);
  RunningServer s(pipeline, 2, 32);
  const std::string png = test::NoiseImage(64, 48);
  std::atomic<int> ok{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < 24; ++i) {
    clients.emplace_back([&] {
      // One try each: the listen backlog holds the whole burst (see the next test).
      auto res = s.Client().Post("/v1/query?camera=cam0&depth=1", png, "image/png");
      if (res && res->status == 200 && nlohmann::json::parse(res->body).contains("depth_png")) ++ok;
    });
  }
  for (auto& t : clients) t.join();
  EXPECT_EQ(ok, 24);
  EXPECT_EQ(pipeline->calls, 24);
}

// httplib's compiled-in backlog is 5: with it, a burst of connects to a server that
// has not accepted yet overflows the queue and the kernel drops the rest (they would
// never connect here, as nothing accepts). The server raises it once bound.
TEST(QueryServer, ListenBacklogQueuesABurstOfConnectsBeforeAnyIsAccepted) {
  QueryServerOptions options = test::LoopbackServerOptions();
  options.listen_backlog = 128;
  QueryServer server(std::make_shared<FakePipeline>(), options);
  const int port = server.Bind();  // listening, but Run() (the accept loop) never starts
  constexpr int kConnects = 64;
  std::vector<int> fds;
  for (int i = 0; i < kConnects; ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_NONBLOCK, 0);
    ASSERT_GE(fd, 0);
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    const int rc = ::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr));
    ASSERT_TRUE(rc == 0 || errno == EINPROGRESS) << std::strerror(errno);
    fds.push_back(fd);
  }
  // A dropped SYN is retried after 1 s and 3 s and dropped again: the deadline only
  // bounds the wait for connects that would never complete.
  int connected = 0;
  std::vector<char> done(kConnects, 0);
  for (auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
       connected < kConnects && std::chrono::steady_clock::now() < deadline;) {
    for (int i = 0; i < kConnects; ++i) {
      if (done[i]) continue;
      pollfd p{fds[i], POLLOUT, 0};
      if (::poll(&p, 1, 0) == 1) {
        int error = -1;
        socklen_t len = sizeof(error);
        ::getsockopt(fds[i], SOL_SOCKET, SO_ERROR, &error, &len);
        EXPECT_EQ(error, 0) << std::strerror(error);
        done[i] = 1;
        ++connected;
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_EQ(connected, kConnects);
  for (int fd : fds) ::close(fd);
}

TEST(QueryServer, FullQueueAnswers503AndRecovers) {
  auto pipeline = std::make_shared<FakePipeline>(300);
  RunningServer s(pipeline, 1, 0);  // one running, none waiting
  const std::string png = test::NoiseImage(64, 48);
  std::atomic<int> ok{0}, busy{0};
  std::vector<std::thread> clients;
  for (int i = 0; i < 4; ++i) {
    clients.emplace_back([&] {
      auto res = s.Client().Post("/v1/query?camera=cam0", png, "image/png");
      if (res && res->status == 200) ++ok;
      if (res && res->status == 503 && nlohmann::json::parse(res->body).contains("error")) ++busy;
    });
  }
  for (auto& t : clients) t.join();
  EXPECT_GE(ok, 1);
  EXPECT_GE(busy, 1);
  EXPECT_EQ(ok + busy, 4);
  auto after = s.Client().Post("/v1/query?camera=cam0", png, "image/png");
  ASSERT_TRUE(after);
  EXPECT_EQ(after->status, 200);
}

// Sends raw bytes on a fresh TCP connection and reads whatever comes back.
void SendRaw(int port, const std::string& bytes) {
  const int fd = test::ConnectLoopback(port);
  if (fd < 0) return;
  timeval tv{0, 200000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  ::send(fd, bytes.data(), bytes.size(), MSG_NOSIGNAL);
  ::shutdown(fd, SHUT_WR);
  char buffer[4096];
  while (::recv(fd, buffer, sizeof(buffer), 0) > 0) {  // until closed or 200 ms of silence
  }
  ::close(fd);
}

TEST(QueryServer, ThousandMalformedRequestsLeaveItAlive) {
  auto pipeline = std::make_shared<FakePipeline>();
  RunningServer s(pipeline, 2, 8);
  std::mt19937 rng(1234);
  const std::string png = test::NoiseImage(64, 48);
  auto random_bytes = [&](size_t n) {
    std::string b(n, '\0');
    for (auto& c : b) c = static_cast<char>(rng() & 255);
    return b;
  };
  for (int i = 0; i < 1000; ++i) {
    std::string request;
    switch (i % 5) {
      case 0:  // random bytes, no HTTP at all
        request = random_bytes(1 + rng() % 2000);
        break;
      case 1: {  // a truncated image with a lying Content-Length
        const std::string body = png.substr(0, rng() % png.size());
        request = "POST /v1/query?camera=cam0&depth=1 HTTP/1.1\r\nHost: x\r\nContent-Length: " +
                  std::to_string(png.size()) + "\r\n\r\n" + body;
        break;
      }
      case 2:  // a huge header
        request = "GET /v1/health HTTP/1.1\r\nHost: x\r\nX-Big: " + std::string(100000 + rng() % 50000, 'a') + "\r\n\r\n";
        break;
      case 3: {  // a well-formed request whose body is random bytes
        const std::string body = random_bytes(rng() % 5000);
        request = "POST /v1/query?camera=cam0 HTTP/1.1\r\nHost: x\r\nContent-Length: " +
                  std::to_string(body.size()) + "\r\nConnection: close\r\n\r\n" + body;
        break;
      }
      default:  // garbage request line / header syntax / absurd lengths
        request = (rng() % 2 ? "POST /v1/query?camera=%ZZ%00 HTTP/9.9\r\n" : "\x01\x02 / HTTP/1.1\r\n") +
                  std::string("Content-Length: 99999999999999999999\r\n\r\n") + random_bytes(rng() % 100);
    }
    SendRaw(s.port, request);
  }
  auto health = s.Client().Get("/v1/health");
  ASSERT_TRUE(health);
  EXPECT_EQ(health->status, 200);
  auto query = s.Client().Post("/v1/query?camera=cam0&depth=1", png, "image/png");
  ASSERT_TRUE(query);
  EXPECT_EQ(query->status, 200);
  EXPECT_EQ(s.server->stats().failed, 0);
}

TEST(QueryServer, InvalidOptionsAndUnusableAddressAreInputErrors) {
  QueryServerOptions bad;
  bad.threads = 0;
  EXPECT_THROW(QueryServer(std::make_shared<FakePipeline>(), bad), InputError);
  QueryServerOptions no_backlog;
  no_backlog.listen_backlog = 0;
  EXPECT_THROW(QueryServer(std::make_shared<FakePipeline>(), no_backlog), InputError);
  QueryServerOptions nowhere;
  nowhere.host = "256.0.0.1";  // not an address
  nowhere.port = 0;
  QueryServer server(std::make_shared<FakePipeline>(), nowhere);
  EXPECT_THROW(server.Bind(), InputError);
}

TEST(QueryServer, StopBeforeRunReturnsAtOnce) {
  QueryServer server(std::make_shared<FakePipeline>(), test::LoopbackServerOptions());
  server.Bind();
  server.Stop();
  server.Run();  // must not block
  SUCCEED();
}

}  // namespace
}  // namespace dnd
