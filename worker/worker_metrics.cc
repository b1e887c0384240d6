#include "worker/worker_metrics.h"

#include <string>

#include "prometheus/family.h"

namespace erpo::worker {
namespace {

prometheus::Counter& NewCounter(prometheus::Registry& registry, const std::string& name, const std::string& help) {
  return prometheus::BuildCounter().Name(name).Help(help).Register(registry).Add({});
}

prometheus::Gauge& NewGauge(prometheus::Registry& registry, const std::string& name, const std::string& help) {
  return prometheus::BuildGauge().Name(name).Help(help).Register(registry).Add({});
}

}  // namespace

WorkerMetrics::WorkerMetrics(int slots) : registry_(std::make_shared<prometheus::Registry>()) {
  prometheus::Registry& r = *registry_;
  shards_served_ = &NewCounter(r, "erpo_worker_shards_served_total",
                               "Leases sampled and their results sent to the coordinator.");
  leases_failed_ = &NewCounter(r, "erpo_worker_leases_failed_total",
                               "Leases this worker could not serve (LeaseFailed sent).");
  episodes_ = &NewCounter(r, "erpo_worker_episodes_total", "Episodes sampled for the served leases.");
  env_steps_ = &NewCounter(r, "erpo_worker_env_steps_total", "Environment steps sampled for the served leases.");
  busy_seconds_ = &NewCounter(r, "erpo_worker_busy_seconds_total",
                              "Slot time spent serving leases, summed over the slots; divided by "
                              "erpo_worker_slots its rate is the busy fraction.");
  auto& wire = prometheus::BuildCounter()
                   .Name("erpo_worker_wire_bytes_total")
                   .Help("Bytes of stream messages (serialised size), by direction from the worker.")
                   .Register(r);
  wire_received_ = &wire.Add({{"direction", "received"}});
  wire_sent_ = &wire.Add({{"direction", "sent"}});
  slots_ = &NewGauge(r, "erpo_worker_slots", "Sampling slots (--threads): leases sampled at once.");
  connected_ = &NewGauge(r, "erpo_worker_connected", "1 while a stream to the coordinator is open, else 0.");
  slots_->Set(slots);
}

void WorkerMetrics::ShardServed(int64_t episodes, int64_t env_steps, absl::Duration busy) {
  episodes_->Increment(static_cast<double>(episodes));
  env_steps_->Increment(static_cast<double>(env_steps));
  busy_seconds_->Increment(absl::ToDoubleSeconds(busy));
  shards_served_->Increment();
}

void WorkerMetrics::LeaseFailed(absl::Duration busy) {
  busy_seconds_->Increment(absl::ToDoubleSeconds(busy));
  leases_failed_->Increment();
}

}  // namespace erpo::worker
