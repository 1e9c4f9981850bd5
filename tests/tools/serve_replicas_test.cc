// Replicated serving (issue 22): two real `dnd serve` processes on the tiny synthetic
// map behind HAProxy (deploy/haproxy/dnd.cfg with their ports), all on 127.0.0.1.
// Four clients send bounded load through HAProxy and one replica is stopped a third of
// the way through: SIGKILL (a crash: the queries it holds are lost and HAProxy sends
// them again) or SIGTERM (a scale-down: it answers what it holds and stops). Checked: every
// request is answered, with 200 (a 503 would be right only with both replicas' queues
// full, which 4 clients cannot do against threads + queue = 34 each), and every answer
// (pose, inliers, confidence, people, the depth PNG) equals what a single server gave
// for the same image before the load. Skips when haproxy is not installed. CTest
// label serve-replicas (`ctest -L replicas`).
#include <gtest/gtest.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <mutex>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "datasets/kapture.h"
#include "tests/test_util.h"
#include "tests/tools/child_process.h"
#include "tests/tools/raw_http.h"

#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

using Clock = std::chrono::steady_clock;

fs::path HaproxyBinary() {
  for (const char* path : {"/usr/sbin/haproxy", "/usr/bin/haproxy", "/usr/local/sbin/haproxy"})
    if (fs::exists(path)) return path;
  return {};
}

// A port nothing listens on now (the kernel's pick; HAProxy binds it right after).
int FreePort() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof(addr);
  int port = -1;
  if (::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof(addr)) == 0 &&
      ::getsockname(fd, reinterpret_cast<sockaddr*>(&addr), &len) == 0)
    port = ntohs(addr.sin_port);
  ::close(fd);
  return port;
}

struct TempDir {
  fs::path path = test::MakeTempDir("serve_replicas");
  ~TempDir() { fs::remove_all(path); }
};

// A `dnd serve` replica on a port of its own choosing, read from its first line.
struct Replica {
  Replica(const test::DndWorld& world, const fs::path& dir, const std::string& name)
      : process(
            {test::DndBinary().string(), "serve", "--map", world.map.string(), "--cameras",
             (world.dataset / "query").string(), "--host", "127.0.0.1", "--port", "0", "--threads", "2", "--metrics"},
            dir / (name + ".out"), dir / (name + ".err")) {}
  // The port once it listens; -1 (with the reason in *why) when it exits or takes 120 s.
  int WaitListening(std::string* why) {
    const std::regex listening("listening on http://127\\.0\\.0\\.1:([0-9]+)");
    for (const auto end = Clock::now() + std::chrono::seconds(120); Clock::now() < end;) {
      std::smatch m;
      const std::string out = process.Stdout();
      if (std::regex_search(out, m, listening)) return port = std::stoi(m[1]);
      if (!process.Running()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    *why = "dnd serve did not listen: " + test::Tail(process.Stderr(), 1500);
    return -1;
  }
  test::ChildProcess process;
  int port = -1;
};

// deploy/haproxy/dnd.cfg with its `bind` line and `server` lines replaced, as
// scripts/serve_replicas.sh does.
std::string HaproxyConfig(int front_port, const std::vector<int>& replica_ports) {
  std::ifstream in(test::SourceDir() / "deploy" / "haproxy" / "dnd.cfg");
  std::ostringstream out;
  bool servers_written = false;
  const std::regex bind_line("^\\s*bind\\s.*"), server_line("^\\s*server\\s.*");
  for (std::string line; std::getline(in, line);) {
    if (std::regex_match(line, bind_line)) {
      out << "    bind 127.0.0.1:" << front_port << "\n";
    } else if (std::regex_match(line, server_line)) {
      if (!servers_written)
        for (size_t i = 0; i < replica_ports.size(); ++i)
          out << "    server dnd" << i + 1 << " 127.0.0.1:" << replica_ports[i] << " maxconn 34\n";
      servers_written = true;
    } else {
      out << line << "\n";
    }
  }
  return out.str();
}

// A Prometheus text page as "name{labels}" -> value.
std::map<std::string, double> Scrape(int port, const std::string& path) {
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(10, 0);
  const auto res = client.Get(path.c_str());
  if (!res || res->status != 200) return {};
  return test::ParsePrometheusText(res->body);
}

// What must be equal between servers: the answer without its timings, the depth PNG
// as a hash (the text stays short in failure messages).
std::string Canonical(const std::string& body) {
  nlohmann::json j = nlohmann::json::parse(body, nullptr, false);
  if (j.is_discarded()) return "not JSON: " + body.substr(0, 200);
  j.erase("timing_ms");
  if (j.contains("depth_png"))
    j["depth_png"] = "hash " + std::to_string(std::hash<std::string>()(j["depth_png"].get<std::string>()));
  return j.dump();
}

struct Answer {
  int status = 0;  // -1: no answer
  std::string canonical;
  size_t image = 0;  // index into the images sent
  double ms = 0;
  bool after_stop = false;
};

double Percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<size_t>(p * v.size()))];
}

double Served(const std::map<std::string, double>& dnd_metrics) {
  double n = 0;
  for (const char* outcome : {"registered", "not_registered"}) {
    const auto it = dnd_metrics.find("dnd_queries_total{outcome=\"" + std::string(outcome) + "\"}");
    if (it != dnd_metrics.end()) n += it->second;
  }
  return n;
}

// HAProxy on `cfg`, once its checks see replicas dnd1..dnd`replicas` up; port -1 when not
// within 20 s.
struct Proxy {
  Proxy(const fs::path& haproxy, const fs::path& cfg, int front, int replicas)
      : process({haproxy.string(), "-db", "-f", cfg.string()}, cfg.parent_path() / "haproxy.out",
                cfg.parent_path() / "haproxy.err") {
    for (const auto end = Clock::now() + std::chrono::seconds(20); Clock::now() < end && process.Running();) {
      const auto m = Scrape(front, "/haproxy/metrics");
      int up = 0;
      for (int i = 1; i <= replicas; ++i) {
        const auto it = m.find("haproxy_server_status{proxy=\"dnd_replicas\",server=\"dnd" + std::to_string(i) +
                               "\",state=\"UP\"}");
        up += it != m.end() && it->second == 1;
      }
      if (up == replicas) {
        port = front;
        return;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }
  test::ChildProcess process;
  int port = -1;
};

// `clients` threads, each on its own keep-alive connection, send `per_client` POSTs of
// `target` to `port`, client c starting at image 4c; `stop` runs once a third are
// answered (on a thread of its own, while the load goes on).
std::vector<Answer> SendLoad(int port, const std::string& target, const std::vector<std::string>& images, int clients,
                             int per_client, const std::function<void()>& stop) {
  const int total = clients * per_client;
  std::vector<Answer> answers(total);
  std::atomic<int> done{0};
  std::atomic<bool> stopped{false};
  std::thread stopper([&] {
    const auto end = Clock::now() + std::chrono::seconds(120);
    while (done.load() < total / 3 && Clock::now() < end) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    stop();
    stopped = true;
  });
  std::vector<std::thread> threads;
  for (int c = 0; c < clients; ++c)
    threads.emplace_back([&, c] {
      httplib::Client client("127.0.0.1", port);
      client.set_keep_alive(true);
      client.set_read_timeout(60, 0);
      for (int k = 0; k < per_client; ++k) {
        Answer& answer = answers[c * per_client + k];
        answer.image = (c * 4 + k) % images.size();
        const auto t0 = Clock::now();
        const auto res = client.Post(target.c_str(), images[answer.image], "image/png");
        answer.ms = std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
        answer.after_stop = stopped.load();
        answer.status = res ? res->status : -1;
        if (res) answer.canonical = res->status == 200 ? Canonical(res->body) : res->body.substr(0, 300);
        ++done;
      }
    });
  for (auto& t : threads) t.join();
  stopper.join();
  return answers;
}

// The test, with replica 2 sent `stop_signal` a third of the way through.
void ExpectEveryRequestAnsweredAsByOneServer(int stop_signal) {
  const fs::path haproxy = HaproxyBinary();
  if (haproxy.empty()) GTEST_SKIP() << "haproxy is not installed (apt-get install haproxy); skipping";
  const test::DndWorld world = test::CachedDndWorld("e2e_tiny7", "--preset tiny --seed 7 --threads 2", "--threads 2");
  DND_REQUIRE_WORLD(world);
  const Kapture query = ReadKapture(world.dataset / "query");
  std::vector<std::string> images;
  const std::string camera = query.records_camera.front().sensor_id;
  for (const auto& record : query.records_camera)
    if (record.sensor_id == camera) images.push_back(ReadTextFile(RecordPath(world.dataset / "query", record)));
  ASSERT_GE(images.size(), 8u);
  const std::string target = "/v1/query?camera=" + camera + "&depth=1";

  TempDir dir;
  Replica a(world, dir.path, "replica1"), b(world, dir.path, "replica2");  // loading side by side
  std::string why;
  ASSERT_GT(a.WaitListening(&why), 0) << why;
  ASSERT_GT(b.WaitListening(&why), 0) << why;

  // A single server's answers, one image at a time.
  std::vector<std::string> expected;
  {
    httplib::Client client("127.0.0.1", a.port);
    client.set_read_timeout(60, 0);
    for (const auto& image : images) {
      const auto res = client.Post(target.c_str(), image, "image/png");
      ASSERT_TRUE(res && res->status == 200) << (res ? res->body.substr(0, 300) : "no answer");
      expected.push_back(Canonical(res->body));
    }
  }

  const int front = FreePort();
  ASSERT_GT(front, 0);
  {
    std::ofstream cfg(dir.path / "haproxy.cfg");
    cfg << HaproxyConfig(front, {a.port, b.port});
  }
  Proxy proxy(haproxy, dir.path / "haproxy.cfg", front, 2);
  ASSERT_GT(proxy.port, 0) << "HAProxy did not see both replicas up: " << test::Tail(proxy.process.Stderr());

  constexpr int kClients = 4, kPerClient = 10;
  double b_served_before_stop = 0;
  const auto load_start = Clock::now();
  const std::vector<Answer> answers = SendLoad(proxy.port, target, images, kClients, kPerClient, [&] {
    b_served_before_stop = Served(Scrape(b.port, "/metrics"));
    b.process.Signal(stop_signal);
  });
  const double load_s = std::chrono::duration<double>(Clock::now() - load_start).count();

  int after_stop = 0;
  std::vector<double> ms;
  for (size_t i = 0; i < answers.size(); ++i) {
    const Answer& answer = answers[i];
    EXPECT_EQ(answer.status, 200) << "request " << i << " (image " << answer.image << "): " << answer.canonical;
    if (answer.status == 200) EXPECT_EQ(answer.canonical, expected[answer.image]) << "request " << i;
    after_stop += answer.after_stop;
    ms.push_back(answer.ms);
  }
  auto proxy_metrics = Scrape(front, "/haproxy/metrics");
  std::printf(
      "%s: %zu requests through HAProxy in %.1f s (%.1f/s), p50 %.0f ms, p95 %.0f ms; replica 2 answered %.0f "
      "before the signal, %d were answered after it; HAProxy retries %.0f, redispatches %.0f; replica 1 answered "
      "%.0f (with the %zu single-server ones)\n",
      strsignal(stop_signal), answers.size(), load_s, answers.size() / load_s, Percentile(ms, 0.5),
      Percentile(ms, 0.95), b_served_before_stop, after_stop,
      proxy_metrics["haproxy_backend_retry_warnings_total{proxy=\"dnd_replicas\"}"],
      proxy_metrics["haproxy_backend_redispatch_warnings_total{proxy=\"dnd_replicas\"}"],
      Served(Scrape(a.port, "/metrics")), images.size());
  EXPECT_GT(b_served_before_stop, 0) << "the load never reached replica 2";
  EXPECT_GE(after_stop, kClients * kPerClient / 3) << "the stop was not mid-run";
  for (const auto end = Clock::now() + std::chrono::seconds(10); b.process.Running() && Clock::now() < end;)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));  // SIGTERM: answers what it holds first
  EXPECT_FALSE(b.process.Running());
  EXPECT_TRUE(a.process.Running());
  EXPECT_TRUE(proxy.process.Running()) << test::Tail(proxy.process.Stderr());
  if (::testing::Test::HasFailure())
    std::printf("haproxy log:\n%s\n", test::Tail(proxy.process.Stderr(), 6000).c_str());
}

TEST(ServeReplicas, EveryRequestIsAnsweredAsByOneServerWhenAReplicaIsKilledMidRun) {
  ExpectEveryRequestAnsweredAsByOneServer(SIGKILL);
}

TEST(ServeReplicas, EveryRequestIsAnsweredAsByOneServerWhenAReplicaIsStoppedMidRun) {
  ExpectEveryRequestAnsweredAsByOneServer(SIGTERM);
}

}  // namespace
}  // namespace dnd
