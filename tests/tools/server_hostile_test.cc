// The query service against a hostile client (issue 23): each test replays one
// defect found by hand and checks the answer the contract asks for, with a fake
// pipeline (server_http_test.cc covers the ordinary contract).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <fstream>
#include <chrono>
#include <cstring>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <zlib.h>

#include "core/error.h"
#include "tools/query_server.h"
#include "tests/tools/fake_query_pipeline.h"
#include "tests/tools/raw_http.h"

#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

using FakePipeline = test::RegisteringFakePipeline;

struct RunningServer {
  explicit RunningServer(QueryServerOptions options = test::LoopbackServerOptions()) {
    pipeline = std::make_shared<FakePipeline>();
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
    c.set_read_timeout(10, 0);
    return c;
  }
  std::shared_ptr<FakePipeline> pipeline;
  std::unique_ptr<QueryServer> server;
  int port = 0;
  std::thread thread;
};

// Expects `status` and a JSON {"error"} holding `what`.
void ExpectError(const httplib::Result& res, int status, const std::string& what) {
  ASSERT_TRUE(res) << "no answer";
  EXPECT_EQ(res->status, status) << res->body;
  const nlohmann::json body = nlohmann::json::parse(res->body, nullptr, false);
  ASSERT_TRUE(body.is_object() && body.contains("error")) << res->body;
  EXPECT_NE(body["error"].get<std::string>().find(what), std::string::npos) << res->body;
}

TEST(ServerHostile, InvalidUtf8CameraIdIs400Not500) {
  RunningServer s;
  auto c = s.Client();
  ExpectError(c.Post("/v1/query?camera=%ff%fe", test::NoiseImage(64, 48, ".png"), "image/png"), 400, "unknown camera");
  ExpectError(c.Post("/v1/query?camera=%c3%28&depth=1", test::NoiseImage(64, 48, ".png"), "image/png"), 400, "unknown camera");
  EXPECT_EQ(s.server->stats().failed, 0);
  EXPECT_EQ(s.server->stats().bad, 2);
}

TEST(ServerHostile, SecondServerOnTheSamePortFailsWithInUse) {
  RunningServer first;
  QueryServerOptions options = test::LoopbackServerOptions();
  options.port = first.port;
  QueryServer second(first.pipeline, options);
  try {
    second.Bind();
    ADD_FAILURE() << "a second server bound port " << first.port;
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("in use"), std::string::npos) << e.what();
  }
  // The first still answers every query (none went to the second).
  for (int i = 0; i < 5; ++i) {
    auto res = first.Client().Get("/v1/health");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200);
  }
}

TEST(ServerHostile, HugeDeclaredPngIsRefusedBeforeDecoding) {
  // A 64x48 PNG whose IHDR now says 32768x32767 (CRC fixed): the header is all the
  // server may look at.
  std::string png = test::NoiseImage(64, 48, ".png");
  const unsigned char huge[8] = {0, 0, 0x80, 0, 0, 0, 0x7f, 0xff};
  std::memcpy(&png[16], huge, 8);
  const uint32_t crc = crc32(0, reinterpret_cast<const unsigned char*>(&png[12]), 17);
  for (int i = 0; i < 4; ++i) png[29 + i] = static_cast<char>(crc >> (24 - 8 * i));
  RunningServer s;
  const auto start = std::chrono::steady_clock::now();
  ExpectError(s.Client().Post("/v1/query?camera=cam0", png, "image/png"), 400, "32768x32767");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 2.0);
  EXPECT_EQ(s.pipeline->calls, 0);
}

TEST(ServerHostile, OtherFormatsAndTruncatedJpegsAre400NamingWhy) {
  RunningServer s;
  auto c = s.Client();
  for (const auto& [ext, name] : {std::pair{".bmp", "BMP"}, std::pair{".tiff", "TIFF"}, std::pair{".ppm", "PNM"}}) {
    const std::string bytes = test::NoiseImage(64, 48, ext);
    if (bytes.empty()) continue;  // codec not built into this OpenCV
    ExpectError(c.Post("/v1/query?camera=cam0", bytes, "application/octet-stream"), 400, name);
  }
  const std::string jpg = test::NoiseImage(64, 48, ".jpg");
  ExpectError(c.Post("/v1/query?camera=cam0", jpg.substr(0, jpg.size() * 2 / 3), "image/jpeg"), 400, "truncated");
  auto ok = c.Post("/v1/query?camera=cam0", jpg, "image/jpeg");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200) << ok->body;
  EXPECT_EQ(s.pipeline->calls, 1);
  EXPECT_EQ(s.server->stats().failed, 0);
}

// Sends `request` on a fresh connection and returns what comes back within
// `timeout_s` (the connection stays open from our side: no body follows).
std::string Exchange(int port, const std::string& request, double timeout_s) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  timeval tv{static_cast<time_t>(timeout_s), static_cast<suseconds_t>((timeout_s - int(timeout_s)) * 1e6)};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  std::string answer;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0) {
    ::send(fd, request.data(), request.size(), MSG_NOSIGNAL);
    char buffer[4096];
    ssize_t got;
    // Until the answer's body (JSON) has come, the peer closes, or the timeout.
    while (answer.find("\r\n\r\n{") == std::string::npos || answer.back() != '}') {
      if ((got = ::recv(fd, buffer, sizeof(buffer), 0)) <= 0) break;
      answer.append(buffer, static_cast<size_t>(got));
    }
  }
  ::close(fd);
  return answer;
}

TEST(ServerHostile, CompressedAndChunkedBodiesAreRefusedBeforeTheyAreRead) {
  QueryServerOptions options = test::LoopbackServerOptions();
  options.read_timeout_s = 5;
  RunningServer s(options);
  // Only the headers are sent: an answer within a second means the body was not awaited.
  for (const auto& [header, status] : {std::pair{"Content-Encoding: gzip\r\nContent-Length: 10000000", "415"},
                                       std::pair{"Content-Encoding: br\r\nContent-Length: 999", "415"},
                                       std::pair{"Transfer-Encoding: chunked", "411"}}) {
    SCOPED_TRACE(header);
    const auto start = std::chrono::steady_clock::now();
    const std::string answer = Exchange(
        s.port, std::string("POST /v1/query?camera=cam0 HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n") +
                    header + "\r\n\r\n",
        3.0);
    EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 1.0);
    EXPECT_EQ(answer.substr(0, 12), std::string("HTTP/1.1 ") + status) << answer;
    EXPECT_NE(answer.find("\"error\""), std::string::npos) << answer;
  }
  // Identity is the same as no encoding.
  httplib::Headers identity = {{"Content-Encoding", "identity"}};
  auto ok = s.Client().Post("/v1/query?camera=cam0", identity, test::NoiseImage(64, 48, ".png"), "image/png");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200) << ok->body;
  EXPECT_EQ(s.pipeline->calls, 1);
}

long RssKb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return -1;
}

int Count(const std::string& text, const std::string& what) {
  int n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

TEST(ServerHostile, HeaderFloodIsRefusedWithoutGrowingMemory) {
  RunningServer s;
  const long rss_before = RssKb();
  if (rss_before < 0) GTEST_SKIP() << "no /proc/self/status";
  // One header of 64 MB, sent as fast as the server takes it.
  const int fd = test::ConnectLoopback(s.port);
  ASSERT_GE(fd, 0);
  timeval tv{5, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof(tv));
  std::string head = "GET /v1/health HTTP/1.1\r\nHost: x\r\nX-Flood: ";
  ::send(fd, head.data(), head.size(), MSG_NOSIGNAL);
  const std::string chunk(1 << 20, 'a');
  size_t sent = 0;
  for (int i = 0; i < 64; ++i) {
    const ssize_t n = ::send(fd, chunk.data(), chunk.size(), MSG_NOSIGNAL);
    if (n <= 0) break;  // refused and closed by the server
    sent += static_cast<size_t>(n);
  }
  const std::string answer = test::ReadAnswer(fd, 3.0);
  ::close(fd);
  const long rss_after = RssKb();
  std::printf("header flood: %zu bytes taken before the server closed; RSS %ld -> %ld kB\n", sent, rss_before,
              rss_after);
  EXPECT_LT(sent, size_t{16} << 20) << "the server kept reading the flood";
  if (!answer.empty()) EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 431") << answer.substr(0, 200);
  EXPECT_LT(rss_after - rss_before, 8 * 1024) << "kB";
  EXPECT_EQ(s.server->stats().failed, 0);
  // Still serving.
  auto res = s.Client().Get("/v1/health");
  ASSERT_TRUE(res);
  EXPECT_EQ(res->status, 200);
}

TEST(ServerHostile, TooManyOrTooLargeHeadersAre431) {
  RunningServer s;
  std::string many = "GET /v1/health HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 150; ++i) many += "X-H" + std::to_string(i) + ": 1\r\n";
  std::string answer = Exchange(s.port, many + "\r\n", 3.0);
  EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 431") << answer.substr(0, 200);
  EXPECT_NE(answer.find("header lines"), std::string::npos) << answer;
  answer = Exchange(s.port, "GET /v1/health HTTP/1.1\r\nX-Big: " + std::string(70000, 'b') + "\r\n\r\n", 3.0);
  EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 431") << answer.substr(0, 200);
  // 100 header lines and 60 KB are still fine (httplib's own limit of 8 KB per line
  // stays: a longer line is 400).
  std::string fine = "GET /v1/health HTTP/1.1\r\nHost: x\r\n";
  for (int i = 0; i < 8; ++i) fine += "X-Big" + std::to_string(i) + ": " + std::string(7500, 'b') + "\r\n";
  for (int i = 0; i < 91; ++i) fine += "X-H" + std::to_string(i) + ": 1\r\n";
  ASSERT_GT(fine.size(), 60000u);
  answer = Exchange(s.port, fine + "\r\n", 3.0);
  EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 200") << answer.substr(0, 200);
}

TEST(ServerHostile, HealthAnswersWithinASecondWhileAHundredSlowClientsAreOpen) {
  QueryServerOptions options = test::LoopbackServerOptions();
  options.header_timeout_s = 4;  // the default is 10: shorter, to see the 408s soon
  RunningServer s(options);     // 2 threads + 32 queue + 4 = 38 workers: fewer than the slow clients
  std::vector<int> slow;
  for (int i = 0; i < 100; ++i) {
    const int fd = test::ConnectLoopback(s.port);
    ASSERT_GE(fd, 0);
    slow.push_back(fd);
  }
  const std::string head = "GET /v1/health HTTP/1.1\r\nHost: x\r\n";
  std::atomic<bool> done{false};
  // One byte every 2 s on each, from one thread.
  std::thread sender([&] {
    for (size_t k = 0; k < head.size() && !done; ++k) {
      for (int fd : slow) ::send(fd, &head[k], 1, MSG_NOSIGNAL);
      for (int t = 0; t < 20 && !done; ++t) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  double worst_s = 0;
  int answered = 0;
  const auto start = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - start < std::chrono::milliseconds(3000)) {
    const auto t0 = std::chrono::steady_clock::now();
    auto res = s.Client().Get("/v1/health");
    const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    worst_s = std::max(worst_s, took);
    if (res && res->status == 200) {
      ++answered;
      const auto body = nlohmann::json::parse(res->body, nullptr, false);
      if (body.is_object() && body.contains("connections")) EXPECT_GE(body["connections"].get<int>(), 100);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  std::printf("health with 100 slow clients open: %d answers, slowest %.1f ms\n", answered, worst_s * 1e3);
  EXPECT_GE(answered, 10);
  EXPECT_LT(worst_s, 1.0);
  // Past the head deadline each slow client gets 408 and is closed.
  int timed_out = 0;
  for (int fd : slow) {
    const std::string answer = test::ReadAnswer(fd, 3.0);
    if (answer.rfind("HTTP/1.1 408", 0) == 0) ++timed_out;
  }
  done = true;
  sender.join();
  for (int fd : slow) ::close(fd);
  EXPECT_EQ(timed_out, 100);
}

TEST(ServerHostile, KeepAlivePipeliningAndBodiesInPiecesStillWork) {
  QueryServerOptions options = test::LoopbackServerOptions();
  options.body_timeout_s = 1;
  RunningServer s(options);
  // Two pipelined requests in one write: two answers, then the close asked for.
  int fd = test::ConnectLoopback(s.port);
  ASSERT_GE(fd, 0);
  const std::string two = "GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\nGET /v1/health HTTP/1.1\r\nHost: x\r\n"
                          "Connection: close\r\n\r\n";
  ::send(fd, two.data(), two.size(), MSG_NOSIGNAL);
  std::string answer = test::ReadAnswer(fd, 3.0);
  ::close(fd);
  EXPECT_EQ(Count(answer, "HTTP/1.1 200"), 2) << answer;
  // A body in three pieces, 200 ms apart.
  const std::string png = test::NoiseImage(64, 48, ".png");
  fd = test::ConnectLoopback(s.port);
  ASSERT_GE(fd, 0);
  const std::string head = "POST /v1/query?camera=cam0 HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
                           "Content-Length: " + std::to_string(png.size()) + "\r\nConnection: close\r\n\r\n";
  const std::string whole = head + png;
  for (size_t part = 0; part < 3; ++part) {
    const size_t from = whole.size() * part / 3, to = whole.size() * (part + 1) / 3;
    ::send(fd, whole.data() + from, to - from, MSG_NOSIGNAL);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  answer = test::ReadAnswer(fd, 3.0);
  ::close(fd);
  EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 200") << answer.substr(0, 300);
  // A declared body that never comes: 408 after body_timeout_s.
  fd = test::ConnectLoopback(s.port);
  ASSERT_GE(fd, 0);
  const std::string partial = "POST /v1/query?camera=cam0 HTTP/1.1\r\nHost: x\r\nContent-Type: image/png\r\n"
                              "Content-Length: 100000\r\n\r\n" + png.substr(0, 100);
  ::send(fd, partial.data(), partial.size(), MSG_NOSIGNAL);
  const auto t0 = std::chrono::steady_clock::now();
  answer = test::ReadAnswer(fd, 4.0);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  ::close(fd);
  EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 408") << answer.substr(0, 300);
  EXPECT_LT(took, 2.5);
  // A keep-alive client does several queries on one connection.
  auto c = s.Client();
  c.set_keep_alive(true);
  for (int i = 0; i < 5; ++i) {
    auto res = c.Post("/v1/query?camera=cam0", png, "image/png");
    ASSERT_TRUE(res);
    EXPECT_EQ(res->status, 200) << res->body;
  }
  EXPECT_EQ(s.pipeline->calls, 6);
  EXPECT_EQ(s.server->stats().failed, 0);
}

TEST(ServerHostile, ConnectionsPastTheLimitAre503) {
  QueryServerOptions options = test::LoopbackServerOptions();
  options.max_connections = 5;
  RunningServer s(options);
  std::vector<int> held;
  for (int i = 0; i < 5; ++i) held.push_back(test::ConnectLoopback(s.port));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const std::string answer = Exchange(s.port, "GET /v1/health HTTP/1.1\r\nHost: x\r\n\r\n", 3.0);
  EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 503") << answer;
  for (int fd : held) ::close(fd);
  // Closed ones free their places.
  bool ok = false;
  for (int i = 0; i < 20 && !ok; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    auto res = s.Client().Get("/v1/health");
    ok = res && res->status == 200;
  }
  EXPECT_TRUE(ok);
}

}  // namespace
}  // namespace dnd
