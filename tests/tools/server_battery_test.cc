// The malformed-request battery of issue 23: a server on 127.0.0.1 with the tiny
// synthetic map (or, where the dnd binary is not built, a fake pipeline with one
// camera) takes 2,000+ malformed requests of every kind the issue lists, from 4
// clients at once, then 100 slow connections. Checked: nothing crashes (the test
// process holds the server), no 5xx but 503, the process stays under 1 GB RSS,
// valid queries still answer 200 afterwards, and /v1/health answers within 1 s while
// the 100 slow connections are open. Seeded, bounded in count and time (~15 s).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <map>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "datasets/kapture.h"
#include "tests/test_util.h"
#include "tools/query_server.h"
#include "tests/tools/fake_query_pipeline.h"
#include "tests/tools/raw_http.h"

#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

using Clock = std::chrono::steady_clock;

using FakePipeline = test::RegisteringFakePipeline;

long RssKb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

// Sends `request`, half-closes (so that an incomplete request ends at once instead of
// at the head deadline) and returns the status of the answer: 0 when the server
// closed without one (it may: a request it cannot parse), -1 when it did not answer
// within `timeout_s`.
int Send(int port, const std::string& request, double timeout_s = 5.0) {
  const int fd = test::ConnectLoopback(port);
  if (fd < 0) return -2;
  timeval tv{0, 200000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  size_t sent = 0;
  while (sent < request.size()) {
    const ssize_t n = ::send(fd, request.data() + sent, request.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) break;  // the server closed on us (refused early)
    sent += static_cast<size_t>(n);
  }
  ::shutdown(fd, SHUT_WR);
  std::string answer;
  char buffer[8192];
  const auto end = Clock::now() + std::chrono::duration<double>(timeout_s);
  bool closed = false;
  while (Clock::now() < end) {
    const ssize_t got = ::recv(fd, buffer, sizeof(buffer), 0);
    if (got > 0) {
      answer.append(buffer, static_cast<size_t>(got));
      if (answer.size() > 12) break;  // the status line is all we need
      continue;
    }
    if (got == 0 || (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)) {
      closed = true;
      break;
    }
  }
  ::close(fd);
  if (answer.size() >= 12 && answer.rfind("HTTP/1.", 0) == 0) return std::atoi(answer.substr(9, 3).c_str());
  return closed ? 0 : -1;
}


struct Battery {
  std::vector<std::string> requests;
  std::vector<std::string> kinds;  // one per request
  void Add(const std::string& kind, std::string request) {
    kinds.push_back(kind);
    requests.push_back(std::move(request));
  }
};

// 2,000+ malformed requests, seeded: `camera` is a known camera id, `valid` an image it
// accepts (PNG), `wrong_size` one it does not.
Battery MakeBattery(const std::string& camera, const std::string& valid, const std::string& wrong_size) {
  std::mt19937 rng(23);
  auto random_bytes = [&](size_t n) {
    std::string s(n, '\0');
    for (auto& c : s) c = static_cast<char>(rng() & 0xff);
    return s;
  };
  auto pick = [&](const std::vector<std::string>& v) { return v[rng() % v.size()]; };
  const std::string q = "/v1/query?camera=" + camera;
  Battery b;

  // Request lines.
  const std::vector<std::string> lines = {
      "GET", "GET /v1/health", "GET /v1/health HTTP/9.9", "GET  /v1/health  HTTP/1.1", "get /v1/health HTTP/1.1",
      "GET v1/health HTTP/1.1", "GET /v1/health HTTP/1.1 extra", "\x01\x02\x03", "GET /%00 HTTP/1.1",
      "GET /v1/health\0 HTTP/1.1", "GET /" + std::string(9000, 'a') + " HTTP/1.1", "HTTP/1.1 200 OK",
      "GET http://127.0.0.1/v1/health HTTP/1.1", "GET * HTTP/1.1", "GET /v1/health?" + std::string(5000, '&') + " HTTP/1.1"};
  for (int i = 0; i < 300; ++i) {
    if (i % 3 == 0) b.Add("request line: random bytes", random_bytes(1 + rng() % 300));
    else b.Add("request line", pick(lines) + "\r\nHost: x\r\n\r\n");
  }
  // Headers.
  const std::vector<std::string> headers = {
      "NoColonHere\r\n", ": empty name\r\n", "X-Long: " + std::string(9000, 'h') + "\r\n",
      "Content-Length: -5\r\n", "Content-Length: 12abc\r\n", "Content-Length: 99999999999999999999\r\n",
      "Content-Length: 10\r\nContent-Length: 20\r\n", "Transfer-Encoding: chunked\r\n",
      "Transfer-Encoding: gzip, chunked\r\n", "Content-Encoding: gzip\r\n", "Content-Encoding: br\r\n",
      "Expect: 100-continue\r\n", "Range: bytes=0-1,5-\r\n", "Connection: upgrade\r\nUpgrade: h2c\r\n",
      " folded: header\r\n", "X-Nul: a\0b\r\n", "Host: \xff\xfe\r\n"};
  for (int i = 0; i < 400; ++i) {
    std::string extra;
    if (i % 10 == 0) {
      for (int k = 0; k < 150; ++k) extra += "X-Many-" + std::to_string(k) + ": 1\r\n";
    } else if (i % 10 == 1) {
      extra = "X-Huge: " + std::string(70000, 'z') + "\r\n";
    } else {
      extra = pick(headers);
    }
    const std::string body = i % 2 ? valid : "";
    b.Add("headers", "POST " + q + " HTTP/1.1\r\nHost: x\r\n" + extra + "\r\n" + body);
  }
  // Query strings and camera ids.
  const std::vector<std::string> targets = {
      "/v1/query", "/v1/query?", "/v1/query?camera", "/v1/query?camera=", "/v1/query?camera=nope",
      "/v1/query?camera=%ff%fe", "/v1/query?camera=%zz", "/v1/query?camera=%", "/v1/query?&&&&",
      "/v1/query?camera=" + camera + "&depth=2", "/v1/query?camera=" + camera + "&depth=",
      "/v1/query?camera=" + camera + "&depth=yes", "/v1/query?camera=" + std::string(4000, 'c'),
      "/v1/query?camera=" + camera + "%00", "/v1/query?camera=../../etc/passwd", "/v1/query?camera=%c3%28",
      "/v1/query?camera=" + camera + "&camera=other", "/v1/query?=" + camera, "/v1/query?camera=\xe2\x82",
      "/v1/query#camera=" + camera};
  for (int i = 0; i < 400; ++i) b.Add("query string", test::RawPngPost(pick(targets), valid));
  // Bodies.
  for (int i = 0; i < 500; ++i) {
    std::string body;
    switch (i % 10) {
      case 0: body = ""; break;
      case 1: body = random_bytes(1 + rng() % 2000); break;
      case 2: body = valid.substr(0, 1 + rng() % (valid.size() - 1)); break;  // truncated
      case 3: body = wrong_size; break;
      case 4: body = valid.substr(0, 8); break;  // the PNG signature only
      case 5: {  // a PNG whose IHDR declares 32768x32767 (CRC not fixed: refused either way)
        body = valid;
        const unsigned char huge[8] = {0, 0, 0x80, 0, 0, 0, 0x7f, 0xff};
        for (int k = 0; k < 8; ++k) body[16 + k] = static_cast<char>(huge[k]);
        break;
      }
      case 6: body = "\xff\xd8\xff\xe0" + random_bytes(200); break;  // a JPEG start, then noise
      case 7: body = "BM" + random_bytes(100); break;
      case 8: {  // bytes flipped in a valid image
        body = valid;
        for (int k = 0; k < 5; ++k) body[rng() % body.size()] ^= static_cast<char>(1 + rng() % 255);
        break;
      }
      default: body = std::string(1000, '\0'); break;
    }
    b.Add("body", test::RawPngPost(q, body));
  }
  // Declared bodies larger than the limit, or longer than what is sent.
  for (int i = 0; i < 100; ++i) {
    const std::string length = i % 2 ? "40000000" : std::to_string(valid.size() + 1000);
    b.Add("declared size", "POST " + q + " HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\nContent-Length: " +
                               length + "\r\n\r\n" + valid.substr(0, valid.size() / 2));
  }
  // Methods and paths.
  const std::vector<std::string> methods = {"PUT", "DELETE", "PATCH", "OPTIONS", "HEAD", "TRACE", "CONNECT", "PRI",
                                            "GET", "POST", "BREW"};
  const std::vector<std::string> paths = {"/v1/query?camera=" + camera, "/v1/health", "/", "/v1", "/v2/query",
                                          "/v1/health/../query", "/../../etc/passwd", "/v1/health?x=1"};
  for (int i = 0; i < 350; ++i) {
    const std::string method = pick(methods), path = pick(paths);
    if ((method == "GET" && path.rfind("/v1/health", 0) == 0) || (method == "POST" && path == paths[0])) continue;
    const std::string body = i % 2 ? valid : "";
    b.Add("method", method + " " + path + " HTTP/1.1\r\nHost: x\r\nContent-Length: " + std::to_string(body.size()) +
                        "\r\n\r\n" + body);
  }
  return b;
}

TEST(ServerBattery, TwoThousandMalformedRequestsAndAHundredSlowClients) {
  // The tiny synthetic map when the dnd binary is built (the queries then run the
  // whole pipeline), else a fake pipeline.
  std::shared_ptr<const QueryPipeline> pipeline;
  QueryServerOptions options = test::LoopbackServerOptions();
  std::string camera, valid;
  int width = 64, height = 48;
  const test::DndWorld world =
      test::CachedDndWorld("e2e_tiny7", "--preset tiny --seed 7 --threads 2", "--threads 2");
  if (world.skip.empty() && world.fail.empty()) {
    QueryPipelineOptions pipeline_options;
    pipeline_options.depth.completion.method = CompletionMethod::kIpBasic;  // no network needed
    pipeline = QueryPipeline::Load(world.map, pipeline_options);
    const Kapture query = ReadKapture(world.dataset / "query");
    options = test::LoopbackServerOptions(&query);
    const auto& record = query.records_camera.front();
    camera = record.sensor_id;
    valid = ReadTextFile(RecordPath(world.dataset / "query", record));
    const Camera& cam = options.extra_cameras.at(camera);
    width = cam.width;
    height = cam.height;
    std::printf("battery on the tiny map (camera %s, %dx%d)\n", camera.c_str(), width, height);
  } else {
    std::printf("battery on a fake pipeline: %s\n", (world.skip + world.fail).substr(0, 200).c_str());
    pipeline = std::make_shared<FakePipeline>();
    camera = "cam0";
    cv::Mat image(height, width, CV_8UC3);
    cv::randu(image, 0, 255);
    valid = test::EncodeImage(image, ".png");
  }
  cv::Mat wrong(height + 1, width, CV_8UC3, cv::Scalar(90, 120, 200));
  const std::string wrong_size = test::EncodeImage(wrong, ".png");

  QueryServer server(pipeline, options);
  const int port = server.Bind();
  std::thread run([&] { server.Run(); });
  const long rss_start = RssKb();

  const Battery battery = MakeBattery(camera, valid, wrong_size);
  ASSERT_GE(battery.requests.size(), 2000u);
  std::mutex mutex;
  std::map<std::string, std::map<int, int>> statuses;  // kind -> status -> count
  std::vector<std::string> bad;                         // 5xx other than 503, or no answer in time
  std::atomic<size_t> next{0};
  std::atomic<long> rss_peak{rss_start};
  const auto start = Clock::now();
  std::vector<std::thread> clients;
  for (int t = 0; t < 4; ++t)
    clients.emplace_back([&] {
      for (size_t i; (i = next++) < battery.requests.size();) {
        if (Clock::now() - start > std::chrono::seconds(45)) break;  // bounded, whatever happens
        const int status = Send(port, battery.requests[i]);
        if (i % 50 == 0) {
          const long rss = RssKb();
          long seen = rss_peak.load();
          while (rss > seen && !rss_peak.compare_exchange_weak(seen, rss)) {
          }
        }
        std::lock_guard<std::mutex> lock(mutex);
        ++statuses[battery.kinds[i]][status];
        if ((status >= 500 && status != 503) || status < 0)
          bad.push_back(battery.kinds[i] + " #" + std::to_string(i) + " -> " + std::to_string(status) + ": " +
                        nlohmann::json(battery.requests[i].substr(0, 120))
                            .dump(-1, ' ', false, nlohmann::json::error_handler_t::replace));
      }
    });
  for (auto& c : clients) c.join();
  const double battery_s = std::chrono::duration<double>(Clock::now() - start).count();
  size_t sent = 0;
  for (const auto& [kind, by_status] : statuses) {
    std::string line;
    for (const auto& [status, n] : by_status) {
      line += " " + std::to_string(status) + ":" + std::to_string(n);
      sent += static_cast<size_t>(n);
    }
    std::printf("  %-26s%s\n", kind.c_str(), line.c_str());
  }
  std::printf("%zu malformed requests in %.1f s (0 = closed without an answer)\n", sent, battery_s);
  EXPECT_EQ(sent, battery.requests.size()) << "the battery ran out of time";
  EXPECT_TRUE(bad.empty()) << bad.size() << " bad answers, first: " << bad.front();
  EXPECT_EQ(server.stats().failed, 0);

  // 100 slow connections (a header byte every 2 s), health meanwhile.
  std::vector<int> slow;
  for (int i = 0; i < 100; ++i) {
    const int fd = test::ConnectLoopback(port);
    ASSERT_GE(fd, 0);
    slow.push_back(fd);
  }
  const std::string head = "GET /v1/health HTTP/1.1\r\nHost: x\r\n";
  double worst_health_s = 0;
  int health_ok = 0;
  const auto slow_start = Clock::now();
  size_t k = 0;
  auto last_byte = Clock::now() - std::chrono::seconds(2);
  while (Clock::now() - slow_start < std::chrono::seconds(5)) {
    if (Clock::now() - last_byte >= std::chrono::seconds(2) && k < head.size()) {
      for (int fd : slow) ::send(fd, &head[k], 1, MSG_NOSIGNAL);
      ++k;
      last_byte = Clock::now();
    }
    const auto t0 = Clock::now();
    const int status = Send(port, "GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n", 2.0);
    worst_health_s = std::max(worst_health_s, std::chrono::duration<double>(Clock::now() - t0).count());
    health_ok += status == 200;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::printf("health with 100 slow connections open: %d answers, slowest %.1f ms\n", health_ok,
              worst_health_s * 1e3);
  EXPECT_GE(health_ok, 20);
  EXPECT_LT(worst_health_s, 1.0);

  // Valid queries still answer 200.
  for (int i = 0; i < 3; ++i) {
    httplib::Client client("127.0.0.1", port);
    client.set_read_timeout(60, 0);
    auto res = client.Post(("/v1/query?camera=" + camera).c_str(), valid, "image/png");
    ASSERT_TRUE(res) << "no answer to a valid query";
    EXPECT_EQ(res->status, 200) << res->body.substr(0, 300);
  }
  for (int fd : slow) ::close(fd);
  const long rss_end = RssKb();
  rss_peak = std::max(rss_peak.load(), rss_end);
  std::printf("RSS: %ld kB at start, %ld kB peak (sampled), %ld kB at the end\n", rss_start, rss_peak.load(),
              rss_end);
  EXPECT_LT(rss_peak.load(), 1024L * 1024) << "kB";
  EXPECT_EQ(server.stats().failed, 0);
  server.Stop();
  run.join();
}

}  // namespace
}  // namespace dnd
