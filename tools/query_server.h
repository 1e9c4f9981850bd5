#pragma once
// The per-frame query service (DESIGN.md §5) over HTTP (cpp-httplib; no HTTP type
// leaks through this header):
//   GET  /v1/health                          -> 200 {"status":"ok", "map": {...}, "cameras": [...], ...}
//   POST /v1/query?camera=<id>[&depth=1]     body: the encoded image (JPEG or PNG), whatever
//        its declared type (a form-encoded one is not parsed as fields), or a multipart form
//        (`curl -F image=@frame.jpg`) whose part named "image", else only file part, holds it
//        -> 200 {"registered", "pose", "inliers", "timing_ms", ["depth_png", "depth_scale"]}
//        -> 400 {"error": "..."} for an empty or undecodable body, a missing or unknown
//           camera, an image whose size differs from the camera (read from the PNG/JPEG
//           header, before decoding), another format than JPEG/PNG (named), a
//           truncated image, a bad parameter
//        -> 411 / 415 {"error": "..."} for a chunked or Content-Encoding (gzip, ...) body,
//           refused before it is read: the body limit holds for Content-Length only
//        -> 503 {"error": "..."} when `threads` queries run and `queue` more wait
//   GET  /metrics (with `metrics`; else 404)  -> 200 Prometheus text: stage latency
//        histograms, queries by outcome, queue depth (tools/serve_metrics.h)
//   Any request: 431 for a head over max_header_bytes or max_headers lines, 408 for one
//   not complete within header_timeout_s (body: body_timeout_s), 503 past
//   max_connections; slow clients hold no thread (tools/http_server.h).
// The map and model load once (the QueryPipeline); queries run concurrently, at most
// `threads` at a time. Nothing a client sends may crash the server: every handler
// catches, and malformed HTTP is answered (or dropped) by the HTTP layer.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <string>

#include <nlohmann/json.hpp>

#include "core/camera.h"
#include "query/query_pipeline.h"

namespace dnd {

struct QueryServerOptions {
  std::string host = "0.0.0.0";  // interface to listen on
  int port = 8080;               // 0 = any free port (see QueryServer::port())
  int threads = 2;               // queries computed at once
  int queue = 32;                // queries allowed to wait for a thread; beyond: 503
  std::size_t max_body_bytes = 32u << 20;  // larger bodies are refused (413 by the HTTP layer);
                                           // at most 256 MB (all bodies being received)
  // Images whose header declares more pixels are refused before decoding (400), as
  // are those whose size differs from the camera's, other formats than JPEG/PNG and
  // truncated data.
  int64_t max_image_pixels = int64_t{1} << 26;  // at most 2^30 (OpenCV's own limit)
  int read_timeout_s = 5;        // a worker's wait for one read or write of a client
  // Request heads (request line + headers) larger than this, or with more header
  // lines, are refused (431) as they arrive, before httplib parses them.
  std::size_t max_header_bytes = 64u << 10;
  int max_headers = 100;
  double header_timeout_s = 10;  // a request head not complete by then: 408 and close
  double body_timeout_s = 30;    // a declared body not received by then: 408; also the
                                 // most an answer's write may take
  int max_connections = 1024;    // open at once; beyond, 503 and close (capped by the
                                 // file descriptor limit, see Bind)
  int listen_backlog = 1024;     // connections the kernel queues before they are accepted
                                 // (capped by net.core.somaxconn); beyond, connects fail
  // Serves GET /metrics on the query port (tools/serve_metrics.h). The same port, not
  // a second listener: a scrape passes the same connection limits as any client, is
  // answered by the workers kept for health checks while every query slot is busy,
  // and one port per replica is all a balancer and a scraper need to know.
  bool metrics = false;
  // Cameras beyond the map's (e.g. the query rig's sensors.txt), by sensor id.
  std::map<std::string, Camera> extra_cameras;
  bool Check(std::string* why) const;
};

class QueryServer {
 public:
  // Throws InputError when the options are invalid.
  QueryServer(std::shared_ptr<const QueryPipeline> pipeline, const QueryServerOptions& options);
  ~QueryServer();
  QueryServer(const QueryServer&) = delete;
  QueryServer& operator=(const QueryServer&) = delete;

  // Binds the listening socket; throws InputError when the port cannot be bound.
  // Returns the bound port (useful with port 0).
  int Bind();
  // Serves until Stop() is called (from any thread). Bind() must have succeeded.
  void Run();
  // Stops accepting, lets running handlers finish, and makes Run() return.
  void Stop();
  int port() const;
  // For fuzzing and tests: the HTTP answer to `request` (the bytes a client sends on a
  // connection) without a socket, through the same limits, parsing and handlers.
  // Works without Bind().
  std::string AnswerInMemory(const std::string& request);

  // Counters for health answers and tests.
  struct Stats {
    long long queries = 0;    // answered 200
    long long rejected = 0;   // answered 503
    long long bad = 0;        // answered 400
    long long failed = 0;     // answered 500
  };
  Stats stats() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dnd
