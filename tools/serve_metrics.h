#pragma once
// The Prometheus metrics of `dnd serve --metrics` (issue 22), kept in a prometheus-cpp
// registry and written in the text exposition format (0.0.4) on GET /metrics of the
// query port (tools/query_server.h). No prometheus-cpp type leaks through this header.
//   dnd_query_stage_seconds{stage}      histogram: each stage of a query answered 200, by
//                                       its key in the answer's timing_ms ("decode",
//                                       "queue_wait", "localize", "localize.features",
//                                       ..., "occluders.masks", "reproject", "complete",
//                                       "encode", "total" = the pipeline's, "server_total"
//                                       = the whole request in the server), in seconds
//   dnd_queries_total{outcome}          counter: "registered", "not_registered" (200),
//                                       "bad_request" (400, 411, 415), "rejected" (503, a
//                                       full queue), "failed" (500)
//   dnd_query_queue_depth               gauge: admitted queries waiting for a query thread
//   dnd_queries_in_flight               gauge: admitted queries, running or waiting
//   dnd_query_threads, dnd_query_queue_capacity   gauges: --threads and --queue
//   dnd_http_connections_open           gauge: client connections open
// The registered rate is rate(dnd_queries_total{outcome="registered"}) over the rate of
// outcome=~"registered|not_registered".
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace dnd {

enum class QueryOutcome { kRegistered, kNotRegistered, kBadRequest, kRejected, kFailed };
// "registered", "not_registered", "bad_request", "rejected", "failed": the label values.
const char* QueryOutcomeToString(QueryOutcome outcome);

class ServeMetrics {
 public:
  // The histograms' upper bounds in seconds: fine below 10 ms for the small stages,
  // every 25-50 ms around a 100-300 ms query, up to 10 s for a long queue wait.
  static const std::vector<double>& StageBucketsSeconds();

  ServeMetrics();
  ~ServeMetrics();
  ServeMetrics(const ServeMetrics&) = delete;
  ServeMetrics& operator=(const ServeMetrics&) = delete;

  // Thread-safe, as are all members.
  void Count(QueryOutcome outcome);
  // Observes every stage of `timing_ms` (milliseconds, the answer's timing_ms keys).
  // Negative or non-finite times are skipped: a histogram's sum must stay monotonic.
  void ObserveStages(const std::map<std::string, double>& timing_ms);

  // The server's state at the moment of a scrape.
  struct Load {
    int in_flight = 0;  // admitted queries
    int running = 0;    // of those, on a query thread
    int threads = 0;
    int queue = 0;
    long long connections = 0;
  };
  // Every metric in the text exposition format, with the gauges set from `load`.
  std::string Scrape(const Load& load);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace dnd
