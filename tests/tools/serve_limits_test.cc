// dnd serve's limit flags (tools/serve_cli.h) and its form uploads (issue 23): each
// flag changes the limit the server enforces, a bad value is refused naming its flag,
// and a multipart form (`curl -F image=@frame.png`) or a body declared form-encoded
// (`curl --data-binary @frame.png`) is answered like the raw image. Fake pipeline.
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/error.h"
#include "core/fs.h"
#include "tests/test_util.h"
#include "tests/tools/fake_query_pipeline.h"
#include "tests/tools/raw_http.h"
#include "tools/query_server.h"
#include "tools/serve_cli.h"

#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

using Clock = std::chrono::steady_clock;

// A raw POST of `body` as cam0's image.
std::string QueryPost(const std::string& body, const std::string& headers = "") {
  return test::RawPngPost("/v1/query?camera=cam0", body, headers);
}

// The options `flags` (a command line of dnd serve's limit flags) give.
QueryServerOptions Parse(const std::string& flags) {
  QueryServerOptions options = test::LoopbackServerOptions();
  CLI::App app;
  AddServerLimitFlags(&app, &options);
  app.parse(flags, false);
  return options;
}

// The status of the in-memory answer to `request` by a server with `options`.
int Status(const QueryServerOptions& options, const std::string& request) {
  QueryServer server(std::make_shared<test::RegisteringFakePipeline>(), options);
  const std::string answer = server.AnswerInMemory(request);
  if (answer.size() < 12 || answer.rfind("HTTP/1.", 0) != 0) return 0;
  return std::atoi(answer.substr(9, 3).c_str());
}


struct RunningServer {
  explicit RunningServer(const QueryServerOptions& options)
      : pipeline(std::make_shared<test::RegisteringFakePipeline>()), server(pipeline, options) {
    port = server.Bind();
    thread = std::thread([this] { server.Run(); });
  }
  ~RunningServer() {
    server.Stop();
    thread.join();
  }
  std::shared_ptr<test::RegisteringFakePipeline> pipeline;
  QueryServer server;
  int port = 0;
  std::thread thread;
};

TEST(ServeLimits, DefaultsAreTheOptionsDefaults) {
  const QueryServerOptions parsed = Parse(""), defaults;
  EXPECT_EQ(parsed.queue, defaults.queue);
  EXPECT_EQ(parsed.max_body_bytes, 32u << 20);
  EXPECT_EQ(parsed.max_image_pixels, int64_t{1} << 26);
  EXPECT_EQ(parsed.max_header_bytes, 64u << 10);
  EXPECT_EQ(parsed.max_headers, 100);
  EXPECT_EQ(parsed.header_timeout_s, 10);
  EXPECT_EQ(parsed.body_timeout_s, 30);
  EXPECT_EQ(parsed.max_connections, 1024);
  EXPECT_NO_THROW(CheckServerOptionsAsFlags(parsed));
  const QueryServerOptions units = Parse("--max-body-bytes 2MB --max-header-bytes 8KB");
  EXPECT_EQ(units.max_body_bytes, 2u << 20);
  EXPECT_EQ(units.max_header_bytes, 8u << 10);
}

TEST(ServeLimits, EachFlagChangesTheEnforcedLimit) {
  const QueryServerOptions defaults = Parse("");
  const std::string png = test::NoiseImage(64, 48);  // 3,072 pixels, the fake camera's size

  const std::string long_head = QueryPost(png, "X-Pad: " + std::string(3000, 'p') + "\r\n");
  EXPECT_EQ(Status(defaults, long_head), 200);
  EXPECT_EQ(Status(Parse("--max-header-bytes 2048"), long_head), 431);

  std::string many;
  for (int i = 0; i < 5; ++i) many += "X-H" + std::to_string(i) + ": 1\r\n";
  EXPECT_EQ(Status(defaults, QueryPost(png, many)), 200);
  EXPECT_EQ(Status(Parse("--max-headers 4"), QueryPost(png, many)), 431);

  const std::string padded = png + std::string(4096, '\0');  // PNG readers stop at IEND
  EXPECT_EQ(Status(defaults, QueryPost(padded)), 200);
  EXPECT_EQ(Status(Parse("--max-body-bytes 4096"), QueryPost(padded)), 413);

  EXPECT_EQ(Status(defaults, QueryPost(png)), 200);
  EXPECT_EQ(Status(Parse("--max-image-pixels 3000"), QueryPost(png)), 400);

  // Through a socket: the head deadline and the connection count.
  {
    RunningServer s(Parse("--header-timeout 0.5 --max-connections 2"));
    const int slow = test::ConnectLoopback(s.port);
    ASSERT_GE(slow, 0);
    ::send(slow, "GET /v1/he", 10, MSG_NOSIGNAL);
    const auto t0 = Clock::now();
    const std::string answer = test::ReadAnswer(slow, 5.0, 12);
    const double took = std::chrono::duration<double>(Clock::now() - t0).count();
    EXPECT_EQ(answer.substr(0, 12), "HTTP/1.1 408") << answer;
    EXPECT_LT(took, 2.0) << "the default head deadline is 10 s";
    ::close(slow);

    std::this_thread::sleep_for(std::chrono::milliseconds(100));  // the 408'd connection is closed
    const int a = test::ConnectLoopback(s.port), b = test::ConnectLoopback(s.port);
    std::this_thread::sleep_for(std::chrono::milliseconds(200));  // both accepted
    const int c = test::ConnectLoopback(s.port);
    ASSERT_GE(c, 0);
    EXPECT_EQ(test::ReadAnswer(c, 3.0, 12).substr(0, 12), "HTTP/1.1 503");
    ::close(a);
    ::close(b);
    ::close(c);
  }
  {  // the default keeps an incomplete head open past 0.5 s
    RunningServer s(defaults);
    const int slow = test::ConnectLoopback(s.port);
    ::send(slow, "GET /v1/he", 10, MSG_NOSIGNAL);
    EXPECT_EQ(test::ReadAnswer(slow, 1.0, 12), "");
    ::close(slow);
  }
}

TEST(ServeLimits, BadValuesAreRefusedNamingTheFlag) {
  for (const std::string flags :
       {"--queue -1", "--queue 5000", "--max-body-bytes 100", "--max-body-bytes 1GB", "--max-image-pixels 0",
        "--max-header-bytes 10", "--max-headers 0", "--header-timeout 0", "--header-timeout -2",
        "--header-timeout nan", "--body-timeout 1e9", "--max-connections 0"}) {
    const std::string flag = flags.substr(0, flags.find(' '));
    std::string message;
    try {
      CheckServerOptionsAsFlags(Parse(flags));
    } catch (const InputError& e) {
      message = e.what();
    } catch (const CLI::ParseError& e) {
      message = e.what();
    }
    EXPECT_NE(message.find(flag), std::string::npos) << flags << ": '" << message << "'";
  }
  // Not a number: CLI11's own message, naming the flag too.
  for (const std::string flags : {"--max-body-bytes -5", "--max-headers many", "--header-timeout soon"}) {
    try {
      Parse(flags);
      ADD_FAILURE() << flags << " was accepted";
    } catch (const CLI::ParseError& e) {
      EXPECT_NE(std::string(e.what()).find(flags.substr(0, flags.find(' '))), std::string::npos) << e.what();
    }
  }
}

TEST(ServeLimits, CommandRefusesABadFlagBeforeLoadingTheMapAndListsTheFlags) {
  const fs::path dnd = test::DndBinary();
  if (!fs::exists(dnd)) GTEST_SKIP() << dnd << " is not built";
  std::string err;
  EXPECT_EQ(test::RunCommand(dnd.string() + " serve --map /nonexistent --max-headers 0", &err), 2) << err;
  EXPECT_NE(err.find("--max-headers"), std::string::npos) << err;
  EXPECT_EQ(err.find("nonexistent"), std::string::npos) << "checked after the map: " << err;
  std::string help;
  EXPECT_EQ(test::RunCommand(dnd.string() + " serve --help", &help), 0);
  for (const char* flag : {"--queue", "--max-body-bytes", "--max-image-pixels", "--max-header-bytes", "--max-headers",
                           "--header-timeout", "--body-timeout", "--max-connections"})
    EXPECT_NE(help.find(flag), std::string::npos) << flag;
  EXPECT_NE(help.find("33554432"), std::string::npos) << "the body default is shown";
}

// The status and JSON body of `res`.
std::pair<int, nlohmann::json> Answer(const httplib::Result& res) {
  if (!res) return {-1, {}};
  return {res->status, nlohmann::json::parse(res->body, nullptr, false)};
}

TEST(ServeForms, MultipartUploadIsAnsweredLikeTheRawImage) {
  RunningServer s(test::LoopbackServerOptions());
  httplib::Client client("127.0.0.1", s.port);
  client.set_read_timeout(10, 0);
  const std::string png = test::NoiseImage(64, 48);
  auto [status, body] = Answer(client.Post("/v1/query?camera=cam0", httplib::MultipartFormDataItems{
                                                                       {"image", png, "frame.png", "image/png"}}));
  EXPECT_EQ(status, 200) << body.dump();
  EXPECT_EQ(body.value("registered", false), true) << body.dump();
  // Another name, beside a plain field: the only file part.
  std::tie(status, body) = Answer(client.Post(
      "/v1/query?camera=cam0",
      httplib::MultipartFormDataItems{{"note", "hello", "", ""}, {"frame", png, "f.png", "image/png"}}));
  EXPECT_EQ(status, 200) << body.dump();
  // Two files, neither named image: which one is meant is unknown.
  std::tie(status, body) = Answer(client.Post(
      "/v1/query?camera=cam0",
      httplib::MultipartFormDataItems{{"a", png, "a.png", "image/png"}, {"b", png, "b.png", "image/png"}}));
  EXPECT_EQ(status, 400);
  EXPECT_NE(body.value("error", "").find("-F image=@"), std::string::npos) << body.dump();
  // A form whose image part is not an image.
  std::tie(status, body) = Answer(
      client.Post("/v1/query?camera=cam0", httplib::MultipartFormDataItems{{"image", "not a png", "x.png", ""}}));
  EXPECT_EQ(status, 400);
  EXPECT_EQ(s.server.stats().failed, 0);
}

TEST(ServeForms, CurlsDefaultUploadsAreAccepted) {
  if (std::system("command -v curl >/dev/null 2>&1") != 0) GTEST_SKIP() << "curl is not installed";
  RunningServer s(test::LoopbackServerOptions());
  const fs::path dir = test::MakeTempDir("serve_forms");
  const std::string png = test::NoiseImage(64, 48) + std::string(20000, '\0');  // past httplib's 8 KB form cap
  WriteTextFile(dir / "frame.png", png);
  const std::string url = "'http://127.0.0.1:" + std::to_string(s.port) + "/v1/query?camera=cam0'";
  for (const std::string how : {"-F image=@" + (dir / "frame.png").string(),
                                "--data-binary @" + (dir / "frame.png").string()}) {
    const std::string out = (dir / "answer.txt").string();
    const int rc = std::system(("curl -s -o " + out + " -w '%{http_code}' " + how + " " + url + " > " +
                                (dir / "code.txt").string())
                                   .c_str());
    ASSERT_EQ(rc, 0) << how;
    EXPECT_EQ(ReadTextFile(dir / "code.txt"), "200") << how << ": " << ReadTextFile(out);
  }
  EXPECT_EQ(s.pipeline->calls, 2);
}

}  // namespace
}  // namespace dnd
