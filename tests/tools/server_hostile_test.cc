// The query service against a hostile client (issue 23): each test replays one
// defect found by hand and checks the answer the contract asks for, with a fake
// pipeline (server_http_test.cc covers the ordinary contract).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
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

#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

class FakePipeline : public QueryPipeline {
 public:
  QueryResult Query(const cv::Mat& image, const Camera& camera, bool) const override {
    if (image.cols != camera.width || image.rows != camera.height) throw InputError("size");
    ++calls;
    QueryResult r;
    r.localization.registered = true;
    return r;
  }
  QueryResult DepthAtPose(const cv::Mat& image, const Camera& camera, const Rigid3d&, const cv::Mat&, int,
                          uint64_t) const override {
    return Query(image, camera, false);
  }
  std::map<std::string, Camera> Cameras() const override {
    return {{"cam0", Camera::Pinhole(64, 48, 50, 50, 31.5, 23.5)}};
  }
  nlohmann::json Describe() const override { return {{"method", "fake"}}; }
  mutable std::atomic<int> calls{0};
};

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

std::string Encode(const std::string& ext, int w, int h) {
  cv::Mat image(h, w, CV_8UC3);
  cv::randu(image, 0, 255);
  std::vector<unsigned char> bytes;
  if (!cv::imencode(ext, image, bytes)) return "";
  return std::string(bytes.begin(), bytes.end());
}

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
  ExpectError(c.Post("/v1/query?camera=%ff%fe", Encode(".png", 64, 48), "image/png"), 400, "unknown camera");
  ExpectError(c.Post("/v1/query?camera=%c3%28&depth=1", Encode(".png", 64, 48), "image/png"), 400, "unknown camera");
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
  std::string png = Encode(".png", 64, 48);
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
    const std::string bytes = Encode(ext, 64, 48);
    if (bytes.empty()) continue;  // codec not built into this OpenCV
    ExpectError(c.Post("/v1/query?camera=cam0", bytes, "application/octet-stream"), 400, name);
  }
  const std::string jpg = Encode(".jpg", 64, 48);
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
  auto ok = s.Client().Post("/v1/query?camera=cam0", identity, Encode(".png", 64, 48), "image/png");
  ASSERT_TRUE(ok);
  EXPECT_EQ(ok->status, 200) << ok->body;
  EXPECT_EQ(s.pipeline->calls, 1);
}

}  // namespace
}  // namespace dnd
