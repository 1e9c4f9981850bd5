#include "tools/serve_metrics.h"

#include <algorithm>
#include <cmath>
#include <mutex>

#include <prometheus/counter.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

namespace dnd {

const char* QueryOutcomeToString(QueryOutcome outcome) {
  switch (outcome) {
    case QueryOutcome::kRegistered:
      return "registered";
    case QueryOutcome::kNotRegistered:
      return "not_registered";
    case QueryOutcome::kBadRequest:
      return "bad_request";
    case QueryOutcome::kRejected:
      return "rejected";
    case QueryOutcome::kFailed:
      return "failed";
  }
  return "unknown";
}

const std::vector<double>& ServeMetrics::StageBucketsSeconds() {
  static const std::vector<double> buckets = {0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.075, 0.1, 0.125, 0.15,
                                              0.2,   0.25,   0.3,   0.4,  0.5,   0.75, 1,     2.5, 5,     10};
  return buckets;
}

struct ServeMetrics::Impl {
  prometheus::Registry registry;
  prometheus::Family<prometheus::Histogram>& stages =
      prometheus::BuildHistogram()
          .Name("dnd_query_stage_seconds")
          .Help("Time per stage of the queries answered 200 (the answer's timing_ms keys), seconds")
          .Register(registry);
  prometheus::Family<prometheus::Counter>& queries =
      prometheus::BuildCounter()
          .Name("dnd_queries_total")
          .Help(
              "Query requests by outcome: registered, not_registered (200), bad_request (400/411/415), "
              "rejected (503, full queue), failed (500)")
          .Register(registry);
  prometheus::Gauge& queue_depth = prometheus::BuildGauge()
                                       .Name("dnd_query_queue_depth")
                                       .Help("Admitted queries waiting for a query thread")
                                       .Register(registry)
                                       .Add({});
  prometheus::Gauge& in_flight = prometheus::BuildGauge()
                                     .Name("dnd_queries_in_flight")
                                     .Help("Admitted queries, running or waiting")
                                     .Register(registry)
                                     .Add({});
  prometheus::Gauge& threads = prometheus::BuildGauge()
                                   .Name("dnd_query_threads")
                                   .Help("Queries computed at once (dnd serve --threads)")
                                   .Register(registry)
                                   .Add({});
  prometheus::Gauge& queue_capacity = prometheus::BuildGauge()
                                          .Name("dnd_query_queue_capacity")
                                          .Help("Queries that may wait before 503 (dnd serve --queue)")
                                          .Register(registry)
                                          .Add({});
  prometheus::Gauge& connections = prometheus::BuildGauge()
                                       .Name("dnd_http_connections_open")
                                       .Help("Client connections open")
                                       .Register(registry)
                                       .Add({});
  // Family::Add builds a histogram before it looks the labels up: the series are
  // looked up here instead, once made.
  std::mutex mutex;
  std::map<std::string, prometheus::Histogram*> by_stage;
  std::map<QueryOutcome, prometheus::Counter*> by_outcome;

  prometheus::Histogram& Stage(const std::string& name) {
    std::lock_guard<std::mutex> lock(mutex);
    auto it = by_stage.find(name);
    if (it == by_stage.end()) it = by_stage.emplace(name, &stages.Add({{"stage", name}}, StageBucketsSeconds())).first;
    return *it->second;
  }
};

ServeMetrics::ServeMetrics() : impl_(std::make_unique<Impl>()) {
  // Every outcome and the main stages exist from the start at 0, so that a rate over
  // a replica's first minutes sees them.
  for (QueryOutcome o : {QueryOutcome::kRegistered, QueryOutcome::kNotRegistered, QueryOutcome::kBadRequest,
                         QueryOutcome::kRejected, QueryOutcome::kFailed})
    impl_->by_outcome[o] = &impl_->queries.Add({{"outcome", QueryOutcomeToString(o)}});
  for (const char* stage : {"decode", "queue_wait", "localize", "occluders.masks", "occluders", "reproject", "complete",
                            "encode", "total", "server_total"})
    impl_->Stage(stage);
}

ServeMetrics::~ServeMetrics() = default;

void ServeMetrics::Count(QueryOutcome outcome) { impl_->by_outcome.at(outcome)->Increment(); }

void ServeMetrics::ObserveStages(const std::map<std::string, double>& timing_ms) {
  for (const auto& [stage, ms] : timing_ms)
    if (std::isfinite(ms) && ms >= 0) impl_->Stage(stage).Observe(ms / 1000.0);
}

std::string ServeMetrics::Scrape(const Load& load) {
  impl_->in_flight.Set(load.in_flight);
  impl_->queue_depth.Set(std::max(0, load.in_flight - load.running));
  impl_->threads.Set(load.threads);
  impl_->queue_capacity.Set(load.queue);
  impl_->connections.Set(static_cast<double>(load.connections));
  return prometheus::TextSerializer().Serialize(impl_->registry.Collect());
}

}  // namespace dnd
