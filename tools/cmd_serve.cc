// dnd serve: the per-frame query service (DESIGN.md §5).
#include <pthread.h>
#include <signal.h>

#include <iostream>
#include <map>
#include <thread>

#include "core/error.h"
#include "datasets/kapture.h"
#include "tools/commands.h"
#include "tools/query_cli.h"
#include "tools/query_server.h"
#include "tools/serve_cli.h"

namespace dnd {
namespace {

struct ServeFlags {
  std::string map, cameras, host = "0.0.0.0";
  int port = 8080, threads = 2;
  bool metrics = false;
  QueryServerOptions limits;  // --queue and the --max-* / --*-timeout flags (tools/serve_cli.h)
  PipelineFlags pipeline;
};

void RunServe(const ServeFlags& flags) {
  // SIGTERM/SIGINT are taken by one thread (sigwait) for a graceful stop; blocked
  // here, before any worker thread exists, so every thread inherits the mask.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  QueryServerOptions options = flags.limits;
  options.host = flags.host;
  options.port = flags.port;
  options.threads = flags.threads;
  options.metrics = flags.metrics;
  CheckServerOptionsAsFlags(options);  // before the map loads: a bad flag fails at once
  ApplyThreads(flags.threads);
  if (!fs::is_directory(flags.map)) throw InputError(flags.map, 0, "map bundle folder not found");
  if (!flags.cameras.empty()) {
    const Kapture k = ReadKapture(flags.cameras);
    for (const auto& [id, sensor] : k.sensors)
      if (sensor.type == "camera") options.extra_cameras[id] = sensor.camera;
  }
  std::cerr << "dnd serve: loading map " << flags.map << "\n";
  QueryPipelineOptions pipeline_options = PipelineOptionsFromFlags(flags.pipeline);
  pipeline_options.warm_up = true;  // the first requests are answered as fast as the rest
  std::shared_ptr<const QueryPipeline> pipeline = QueryPipeline::Load(flags.map, pipeline_options);
  QueryServer server(pipeline, options);
  const int port = server.Bind();

  std::thread waiter([&server, signals] {
    int sig = 0;
    sigwait(&signals, &sig);
    std::cerr << "dnd serve: signal " << sig << ", stopping\n";
    server.Stop();
  });
  std::map<std::string, Camera> all = pipeline->Cameras();
  for (const auto& [id, c] : options.extra_cameras) all[id] = c;
  std::string cams;
  for (const auto& [id, c] : all) cams += " " + id;
  std::cout << "dnd serve: listening on http://" << flags.host << ":" << port << " (map " << pipeline->Describe().dump()
            << "; cameras:" << cams << ")" << (options.metrics ? "; Prometheus metrics at /metrics" : "") << std::endl;
  server.Run();
  // Run returned (signal or error): wake the waiter if no signal arrived.
  pthread_kill(waiter.native_handle(), SIGTERM);
  waiter.join();
  const auto s = server.stats();
  std::cout << "dnd serve: stopped after " << s.queries << " queries (" << s.bad << " bad, "
            << s.rejected << " rejected, " << s.failed << " failed)" << std::endl;
}

}  // namespace

void AddServeCommand(CLI::App& app) {
  auto flags = std::make_shared<ServeFlags>();
  CLI::App* cmd =
      app.add_subcommand("serve",
                         "HTTP query service: the map and models load once (and run once on a grey frame per\n"
                         "completion slot, so that the first requests are as fast as the rest), then per frame\n"
                         "  GET  /v1/health\n"
                         "  POST /v1/query?camera=<sensor id>[&depth=1]   body: the JPEG or PNG image\n"
                         "answers {registered, pose (world->camera, qw first), inliers, timing_ms, depth_png\n"
                         "(base64 16-bit PNG, millimetres; with depth=1)}; bad input -> 400 {\"error\"};\n"
                         "a full queue -> 503. With --metrics, GET /metrics (Prometheus text). SIGTERM or\n"
                         "Ctrl-C stops it gracefully (running and waiting queries are answered first).\n"
                         "Example: dnd serve --map MAP --cameras DATA/query --port 8080 &\n"
                         "  curl -s -H 'Content-Type: image/png' --data-binary @frame.png \\\n"
                         "       'http://localhost:8080/v1/query?camera=cam0&depth=1'");
  cmd->add_option("--map", flags->map, "Map bundle folder (from dnd map)")->required();
  cmd->add_option("--port", flags->port, "TCP port (0 = any free port, printed)")->capture_default_str();
  cmd->add_option("--host", flags->host, "Interface to listen on")->capture_default_str();
  cmd->add_option("--threads", flags->threads, "Queries computed at once")->capture_default_str();
  cmd->add_flag("--metrics", flags->metrics,
                "Serve GET /metrics on the same port: Prometheus text with latency histograms per stage, "
                "queries by outcome (the registered rate), queue depth");
  AddServerLimitFlags(cmd, &flags->limits);
  cmd->add_option("--cameras", flags->cameras,
                  "Kapture folder whose sensors.txt adds query cameras (ids usable as ?camera=) "
                  "beyond the map's own");
  AddPipelineFlags(cmd, &flags->pipeline);
  cmd->callback([flags] { RunServe(*flags); });
}

}  // namespace dnd
