#include "tools/query_server.h"

#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <mutex>
#include <thread>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/depth_io.h"
#include "core/error.h"
#include "core/image_decode.h"
#include "core/task_threads.h"
#include "core/timer.h"
#include "tools/report/base64.h"
#include "tools/serve_metrics.h"

#include "tools/http_server.h"  // last: OpenSSL's headers (pulled in by httplib) break Eigen's

namespace dnd {
namespace {

constexpr std::size_t kMaxBufferedBodyBytes = HttpLimits{}.max_buffered_bytes;

// Each connection is a file descriptor: raises the soft limit towards the hard one when
// `wanted` (plus some for the map's files and the listener) does not fit, and returns
// how many connections fit.
int ConnectionsAllowedByFdLimit(int wanted) {
  constexpr rlim_t kReserve = 64;
  rlimit lim{};
  if (::getrlimit(RLIMIT_NOFILE, &lim) != 0) return wanted;
  const rlim_t need = static_cast<rlim_t>(wanted) + kReserve;
  if (lim.rlim_cur != RLIM_INFINITY && lim.rlim_cur < need) {
    rlimit raised = lim;
    raised.rlim_cur = lim.rlim_max == RLIM_INFINITY ? need : std::min(need, lim.rlim_max);
    if (::setrlimit(RLIMIT_NOFILE, &raised) == 0) lim = raised;
  }
  if (lim.rlim_cur == RLIM_INFINITY || lim.rlim_cur >= need) return wanted;
  return static_cast<int>(std::max<rlim_t>(1, lim.rlim_cur > kReserve ? lim.rlim_cur - kReserve : 1));
}
}  // namespace

bool QueryServerOptions::Check(std::string* why) const {
  auto fail = [&](const std::string& m) {
    if (why) *why = m;
    return false;
  };
  if (port < 0 || port > 65535) return fail("port must be in [0, 65535]");
  if (threads < 1 || threads > 256) return fail("threads must be in [1, 256]");
  if (queue < 0 || queue > 4096) return fail("queue must be in [0, 4096]");
  // Upper bounds: a body is held whole while it is received (HttpLimits::max_buffered_bytes,
  // 256 MB for all connections); OpenCV's own decode limit is 2^30 pixels.
  if (max_body_bytes < 1024 || max_body_bytes > kMaxBufferedBodyBytes)
    return fail("max_body_bytes must be in [1024, " + std::to_string(kMaxBufferedBodyBytes) + "]");
  if (max_image_pixels < 1 || max_image_pixels > (int64_t{1} << 30)) return fail("max_image_pixels must be in [1, 2^30]");
  if (read_timeout_s < 1) return fail("read_timeout_s must be >= 1");
  if (listen_backlog < 1 || listen_backlog > 65535) return fail("listen_backlog must be in [1, 65535]");
  if (max_header_bytes < 1024 || max_header_bytes > (std::size_t{16} << 20))
    return fail("max_header_bytes must be in [1024, 16777216]");
  if (max_headers < 1 || max_headers > 100000) return fail("max_headers must be in [1, 100000]");
  if (!(header_timeout_s > 0 && header_timeout_s <= 3600)) return fail("header_timeout_s must be in (0, 3600] seconds");
  if (!(body_timeout_s > 0 && body_timeout_s <= 3600)) return fail("body_timeout_s must be in (0, 3600] seconds");
  if (max_connections < 1 || max_connections > 1000000) return fail("max_connections must be in [1, 1000000]");
  return true;
}

struct QueryServer::Impl {
  std::shared_ptr<const QueryPipeline> pipeline;
  QueryServerOptions options;
  std::map<std::string, Camera> cameras;
  // The `threads` query threads. Declared before `server`, so that the connection
  // threads, which wait on them, are joined first.
  std::unique_ptr<TaskThreads> workers;
  HttpServer server;
  int port = -1;
  std::atomic<bool> stop_requested{false};
  std::atomic<bool> in_run{false};

  // Admission: `admitted` counts queries running or waiting on the query threads.
  std::mutex mutex;
  int admitted = 0;

  std::atomic<long long> n_ok{0}, n_rejected{0}, n_bad{0}, n_failed{0};
  std::atomic<int> running{0};            // admitted queries on a query thread now
  std::unique_ptr<ServeMetrics> metrics;  // with options.metrics

  // Messages quote what the client sent (a camera id, percent-decoded to any bytes):
  // invalid UTF-8 is replaced, not thrown on, so that a 400 stays a 400 (issue 23).
  static std::string Dump(const nlohmann::json& body) {
    return body.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  }
  static void Json(httplib::Response& res, int status, const nlohmann::json& body) {
    res.status = status;
    res.set_content(Dump(body), "application/json");
  }
  void Error(httplib::Response& res, int status, const std::string& message) {
    if (status == 400) ++n_bad;
    if (status == 503) ++n_rejected;
    if (status >= 500 && status != 503) ++n_failed;
    if (metrics)
      metrics->Count(status == 503   ? QueryOutcome::kRejected
                     : status >= 500 ? QueryOutcome::kFailed
                                     : QueryOutcome::kBadRequest);
    Json(res, status, {{"error", message}});
  }

  void Metrics(httplib::Response& res) {
    ServeMetrics::Load load;
    {
      std::lock_guard<std::mutex> lock(mutex);
      load.in_flight = admitted;
    }
    load.running = running.load();
    load.threads = options.threads;
    load.queue = options.queue;
    load.connections = server.counters().open;
    res.status = 200;
    res.set_content(metrics->Scrape(load), "text/plain; version=0.0.4; charset=utf-8");
  }

  void Health(httplib::Response& res) {
    nlohmann::json cams = nlohmann::json::array();
    for (const auto& [id, cam] : cameras)
      cams.push_back({{"id", id}, {"model", CameraModelToString(cam.model)}, {"width", cam.width}, {"height", cam.height}});
    int in_flight;
    {
      std::lock_guard<std::mutex> lock(mutex);
      in_flight = admitted;
    }
    Json(res, 200, {{"status", "ok"}, {"map", pipeline->Describe()}, {"cameras", cams},
                    {"threads", options.threads}, {"queue", options.queue}, {"in_flight", in_flight},
                    {"served", n_ok.load()}, {"rejected", n_rejected.load()},
                    {"connections", server.counters().open}});
  }

  // The encoded image of a query: the body as it is, or, for a multipart form (what
  // `curl -F image=@frame.jpg` sends), its part named "image", else its only file part
  // (httplib has parsed the parts, under the same body limit). Throws InputError.
  static const std::string& ImageBody(const httplib::Request& req) {
    if (!req.is_multipart_form_data()) return req.body;
    const auto image = req.files.find("image");
    if (image != req.files.end()) return image->second.content;
    const httplib::MultipartFormData* only = nullptr;
    int with_name = 0;
    for (const auto& [name, part] : req.files)
      if (!part.filename.empty()) {
        ++with_name;
        only = &part;
      }
    if (with_name == 1) return only->content;
    if (req.files.size() == 1) return req.files.begin()->second.content;
    throw InputError("multipart form with " + std::to_string(req.files.size()) +
                     " parts and none named 'image': send the image as -F image=@frame.jpg, or as the "
                     "raw body (--data-binary @frame.jpg -H 'Content-Type: image/jpeg')");
  }

  void Query(const httplib::Request& req, httplib::Response& res) {
    Timer total;
    if (!req.has_param("camera")) return Error(res, 400, "missing parameter: camera=<sensor id>");
    const std::string camera_id = req.get_param_value("camera");
    const auto cam = cameras.find(camera_id);
    if (cam == cameras.end()) {
      std::string known;
      for (const auto& [id, c] : cameras) known += (known.empty() ? "" : ", ") + id;
      return Error(res, 400, "unknown camera '" + camera_id.substr(0, 64) + "' (known: " + known + ")");
    }
    bool want_depth = false;
    if (req.has_param("depth")) {
      const std::string d = req.get_param_value("depth");
      if (d == "1" || d == "true") want_depth = true;
      else if (d == "0" || d == "false") want_depth = false;
      else return Error(res, 400, "depth must be 0 or 1");
    }
    const std::string& encoded = ImageBody(req);
    if (encoded.empty()) return Error(res, 400, "empty body: send the encoded image (JPEG or PNG)");

    Timer timer;
    // The header's format and size are checked before decoding (core/image_decode.h):
    // this runs on a connection thread, outside the admission limit, so a small body
    // declaring a huge image must cost nothing.
    ImageDecodeOptions decode;
    decode.expected_width = cam->second.width;
    decode.expected_height = cam->second.height;
    decode.max_pixels = options.max_image_pixels;
    const cv::Mat image =
        DecodeImage(reinterpret_cast<const unsigned char*>(encoded.data()), encoded.size(), decode,
                    "body (camera '" + camera_id.substr(0, 64) + "')");
    const double decode_ms = timer.ElapsedMs();

    // Admission control: a full queue answers at once instead of piling up work.
    {
      std::lock_guard<std::mutex> lock(mutex);
      if (admitted >= options.threads + options.queue)
        return Error(res, 503, "busy: " + std::to_string(admitted) + " queries in progress, retry later");
      ++admitted;
    }
    struct Release {
      Impl* impl;
      ~Release() {
        std::lock_guard<std::mutex> lock(impl->mutex);
        --impl->admitted;
      }
    } release{this};
    // On the query threads, not this connection thread: see core/task_threads.h.
    timer.Restart();
    double wait_ms = 0;
    QueryResult result = workers
                             ->Run([&] {
                               wait_ms = timer.ElapsedMs();
                               ++running;
                               struct Done {
                                 std::atomic<int>& running;
                                 ~Done() { --running; }
                               } done{running};
                               return pipeline->Query(image, cam->second, want_depth);
                             })
                             .get();
    nlohmann::json body = result.ToJson();
    body["camera"] = camera_id;
    body["timing_ms"]["decode"] = decode_ms;
    body["timing_ms"]["queue_wait"] = wait_ms;
    std::string depth_png;  // base64
    if (want_depth && result.registered() && !result.depth.empty()) {
      timer.Restart();
      depth_png = Base64Encode(EncodeDepthPng16(result.depth, 1000.0));
      body["depth_scale"] = 1000.0;  // PNG value / 1000 = metres (millimetres)
      body["timing_ms"]["encode"] = timer.ElapsedMs();
    }
    body["timing_ms"]["server_total"] = total.ElapsedMs();
    ++n_ok;
    if (metrics) {
      metrics->Count(result.registered() ? QueryOutcome::kRegistered : QueryOutcome::kNotRegistered);
      metrics->ObserveStages(body["timing_ms"].get<std::map<std::string, double>>());
    }
    std::string text = Dump(body);
    if (!depth_png.empty()) {
      // Spliced in rather than dumped: base64 needs no escaping, and the dumper's
      // check of each character took 2.3 ms on a 640x480 answer (340 kB).
      text.pop_back();  // the object's closing brace
      text.reserve(text.size() + depth_png.size() + 16);
      text += ",\"depth_png\":\"";
      text += depth_png;
      text += "\"}";
    }
    res.status = 200;
    res.set_content(text, "application/json");
  }
};

QueryServer::QueryServer(std::shared_ptr<const QueryPipeline> pipeline, const QueryServerOptions& options)
    : impl_(std::make_unique<Impl>()) {
  std::string why;
  if (!options.Check(&why)) throw InputError("serve: " + why);
  if (!pipeline) throw InputError("serve: no query pipeline");
  impl_->pipeline = std::move(pipeline);
  impl_->options = options;
  impl_->cameras = impl_->pipeline->Cameras();
  impl_->workers = std::make_unique<TaskThreads>(options.threads);
  for (const auto& [id, cam] : options.extra_cameras) impl_->cameras[id] = cam;

  Impl* impl = impl_.get();
  auto& server = impl->server;
  // Worker threads (complete requests only: heads and bodies are received by the
  // front's reader, see tools/http_server.h): enough for every admitted query plus
  // some to answer health checks and 503s while all query slots are busy.
  HttpLimits limits;
  limits.workers = std::min(512, options.threads + options.queue + 4);
  limits.max_head_bytes = options.max_header_bytes;
  limits.max_headers = options.max_headers;
  limits.head_timeout_s = options.header_timeout_s;
  limits.body_timeout_s = options.body_timeout_s;
  limits.read_timeout_s = options.read_timeout_s;
  limits.keep_alive_timeout_s = 5;
  limits.max_connections = ConnectionsAllowedByFdLimit(options.max_connections);
  limits.max_body_bytes = options.max_body_bytes;
  server.SetLimits(limits);
  // httplib's default socket options set SO_REUSEPORT, with which a second `dnd serve`
  // on the same port binds too and the kernel splits the queries between the two
  // (issue 23). SO_REUSEADDR alone still allows a restart while old connections sit
  // in TIME_WAIT, but not two listeners.
  server.set_socket_options([](socket_t sock) {
    int yes = 1;
    ::setsockopt(sock, SOL_SOCKET, SO_REUSEADDR, &yes, sizeof(yes));
  });

  server.Get("/v1/health", [impl](const httplib::Request&, httplib::Response& res) {
    try {
      impl->Health(res);
    } catch (const std::exception& e) {
      impl->Error(res, 500, std::string("internal error: ") + e.what());
    }
  });
  if (options.metrics) {
    impl->metrics = std::make_unique<ServeMetrics>();
    server.Get("/metrics", [impl](const httplib::Request&, httplib::Response& res) {
      try {
        impl->Metrics(res);
      } catch (const std::exception& e) {
        Impl::Json(res, 500, {{"error", std::string("internal error: ") + e.what()}});  // not a query's outcome
      }
    });
  }
  server.Post("/v1/query", [impl](const httplib::Request& req, httplib::Response& res) {
    try {
      impl->Query(req, res);
    } catch (const InputError& e) {
      impl->Error(res, 400, e.what());
    } catch (const cv::Exception& e) {
      impl->Error(res, 400, std::string("image could not be processed: ") + e.err);
    } catch (const std::exception& e) {
      impl->Error(res, 500, std::string("internal error: ") + e.what());
    } catch (...) {
      impl->Error(res, 500, "internal error");
    }
  });
  // Before the body is read (httplib routes after the headers): max_body_bytes only
  // bounds a Content-Length, while httplib inflates gzip/deflate/br bodies and reads
  // chunked ones without a limit (509 KB of gzip expanded to 512 MB). Images are
  // compressed already, so neither is needed.
  server.set_pre_routing_handler([impl](const httplib::Request& req, httplib::Response& res) {
    // `curl --data-binary @frame.jpg` declares a form-encoded body, which httplib would
    // parse into parameters and cap at 8 KB (413). No endpoint takes form fields: the
    // body is taken raw, whatever its declared type. (The request is httplib's own
    // non-const object, routed after this handler; only its header changes.)
    if (req.get_header_value("Content-Type").rfind("application/x-www-form-urlencoded", 0) == 0) {
      auto& headers = const_cast<httplib::Request&>(req).headers;
      headers.erase("Content-Type");
      headers.emplace("Content-Type", "application/octet-stream");
    }
    if (req.has_header("Content-Encoding") && req.get_header_value("Content-Encoding") != "identity") {
      impl->Error(res, 415,
                  "Content-Encoding " + req.get_header_value("Content-Encoding").substr(0, 32) +
                      " is not accepted: send the JPEG or PNG bytes as they are");
      return httplib::Server::HandlerResponse::Handled;
    }
    if (req.has_header("Transfer-Encoding")) {
      impl->Error(res, 411, "chunked bodies are not accepted: send the image with a Content-Length");
      return httplib::Server::HandlerResponse::Handled;
    }
    return httplib::Server::HandlerResponse::Unhandled;
  });
  server.set_exception_handler([impl](const httplib::Request&, httplib::Response& res, std::exception_ptr) {
    impl->Error(res, 500, "internal error");
  });
  // Unknown paths and HTTP-level errors get a JSON body too (when none was set).
  server.set_error_handler([impl](const httplib::Request& req, httplib::Response& res) {
    if (!res.body.empty()) return;
    std::string message = "HTTP " + std::to_string(res.status);
    if (res.status == 404) message = "no such endpoint: use GET /v1/health or POST /v1/query?camera=<id>";
    if (res.status == 404 && req.path == "/metrics") message = "no metrics: start dnd serve with --metrics";
    if (res.status == 413)
      message = "body larger than " + std::to_string(impl->options.max_body_bytes) +
                " bytes (the server's limit: dnd serve --max-body-bytes)";
    res.set_content(Impl::Dump(nlohmann::json{{"error", message}}), "application/json");
  });
}

QueryServer::~QueryServer() {
  if (impl_) impl_->server.stop();
}

int QueryServer::Bind() {
  auto& o = impl_->options;
  if (o.port == 0) {
    impl_->port = impl_->server.bind_to_any_port(o.host);
  } else {
    impl_->port = impl_->server.bind_to_port(o.host, o.port) ? o.port : -1;
  }
  if (impl_->port <= 0)
    throw InputError("serve: cannot listen on " + o.host + ":" + std::to_string(o.port) +
                     " (in use or not permitted)");
  if (!impl_->server.SetListenBacklog(o.listen_backlog))
    throw InputError("serve: cannot set the listen backlog of " + o.host + ":" + std::to_string(impl_->port) +
                     " to " + std::to_string(o.listen_backlog) + ": " + std::strerror(errno));
  return impl_->port;
}

void QueryServer::Run() {
  if (impl_->port <= 0) throw InternalError("QueryServer::Run before Bind");
  impl_->in_run = true;
  if (!impl_->stop_requested) impl_->server.listen_after_bind();
  impl_->in_run = false;
}

void QueryServer::Stop() {
  impl_->stop_requested = true;
  // httplib's stop() is a no-op until the accept loop runs; Run() checks the flag
  // before entering it, so wait for one of the two (bounded, in case Run never comes).
  for (int i = 0; i < 5000; ++i) {
    if (impl_->server.is_running()) {
      impl_->server.stop();
      return;
    }
    if (!impl_->in_run) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

int QueryServer::port() const { return impl_->port; }

std::string QueryServer::AnswerInMemory(const std::string& request) { return impl_->server.AnswerInMemory(request); }

QueryServer::Stats QueryServer::stats() const {
  return {impl_->n_ok.load(), impl_->n_rejected.load(), impl_->n_bad.load(), impl_->n_failed.load()};
}

}  // namespace dnd
