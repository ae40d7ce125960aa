#include "server/runs/run_stream.h"

#include <algorithm>

namespace spikefly::server {
namespace {

using Clock = std::chrono::steady_clock;
using nlohmann::json;

std::string Dump(const json& j) { return j.dump(-1, ' ', false, json::error_handler_t::replace); }

}  // namespace

RunStream::RunStream(std::string run_id, const StreamOptions& options, StreamCounters& counters)
    : run_id_(std::move(run_id)), options_(options), counters_(counters) {}

void RunStream::Publish(engine::Event event) {
  counters_.events_total.fetch_add(1, std::memory_order_relaxed);
  if (event.type == "episode") counters_.episodes_total.fetch_add(1, std::memory_order_relaxed);
  std::lock_guard lock(mu_);
  Bucket& b = buckets_[event.type];
  const auto now = Clock::now();
  const double rate = options_.events_per_s;
  const double burst = options_.event_burst;
  b.tokens = b.last == Clock::time_point{}
                 ? burst
                 : std::min(burst, b.tokens + rate * std::chrono::duration<double>(now - b.last).count());
  b.last = now;
  if (b.tokens < 1.0) {
    ++b.dropped;
    counters_.events_dropped.fetch_add(1, std::memory_order_relaxed);
    return;
  }
  b.tokens -= 1.0;
  if (clients_.empty()) return;
  json msg{{"type", event.type}, {"run", run_id_}, {"data", std::move(event.data)}};
  if (b.dropped > 0) msg["dropped_before"] = b.dropped;
  b.dropped = 0;
  BroadcastLocked(msg);
}

void RunStream::AddRow(const json& row) {
  std::lock_guard lock(mu_);
  AddCurveRowLocked(row);
  if (clients_.empty()) return;
  pending_rows_.push_back(row);
  if (Clock::now() - last_batch_ >= std::chrono::duration<double>(options_.metrics_batch_s)) FlushRowsLocked();
}

void RunStream::FlushRows() {
  std::lock_guard lock(mu_);
  FlushRowsLocked();
}

void RunStream::Broadcast(const json& message) {
  std::lock_guard lock(mu_);
  BroadcastLocked(message);
}

void RunStream::ResetCurve(const std::vector<json>& rows) {
  std::lock_guard lock(mu_);
  curve_.clear();
  curve_stride_ = 1;
  for (const json& row : rows) AddCurveRowLocked(row);
}

void RunStream::Subscribe(std::shared_ptr<StreamClient> client, const std::string& run_json,
                          const std::string& config_json) {
  std::lock_guard lock(mu_);
  if (closed_) {
    client->Finish("run deleted");
    return;
  }
  std::size_t bytes = run_json.size() + config_json.size() + 256;
  for (const auto& r : curve_) bytes += r.second.size() + 1;
  std::string text;
  text.reserve(bytes);
  text += R"({"type":"snapshot","run":)";
  text += run_json;
  text += R"(,"config":)";
  text += config_json;
  text += R"(,"curve_stride":)" + std::to_string(curve_stride_) + R"(,"curve":[)";
  for (std::size_t i = 0; i < curve_.size(); ++i) {
    if (i) text += ',';
    text += curve_[i].second;
  }
  text += "]}";
  if (client->Offer(std::make_shared<const std::string>(std::move(text)))) clients_.push_back(std::move(client));
}

void RunStream::Unsubscribe(const StreamClient* client) {
  std::lock_guard lock(mu_);
  std::erase_if(clients_, [&](const std::shared_ptr<StreamClient>& c) { return c.get() == client; });
}

void RunStream::Close(const json& message, const std::string& reason) {
  std::vector<std::shared_ptr<StreamClient>> clients;
  {
    std::lock_guard lock(mu_);
    BroadcastLocked(message);
    closed_ = true;
    clients.swap(clients_);
    pending_rows_.clear();
  }
  for (const auto& c : clients) c->Finish(reason);
}

std::size_t RunStream::clients() const {
  std::lock_guard lock(mu_);
  return clients_.size();
}

void RunStream::BroadcastLocked(const json& message) {
  if (clients_.empty()) return;
  auto text = std::make_shared<const std::string>(Dump(message));
  std::erase_if(clients_, [&](const std::shared_ptr<StreamClient>& c) { return !c->Offer(text); });
}

void RunStream::FlushRowsLocked() {
  last_batch_ = Clock::now();
  if (pending_rows_.empty()) return;
  // A browser plots these: thin a fast run's rows evenly, always keeping the
  // newest; the full table is at /metrics.
  const std::size_t n = pending_rows_.size();
  const std::size_t keep = std::min(n, std::max<std::size_t>(options_.metrics_batch_rows, 1));
  json rows = json::array();
  for (std::size_t i = 0; i < keep; ++i) rows.push_back(std::move(pending_rows_[n - 1 - (keep - 1 - i) * n / keep]));
  pending_rows_.clear();
  json msg{{"type", "metrics"}, {"run", run_id_}, {"rows", std::move(rows)}};
  if (keep < n) msg["rows_skipped"] = n - keep;
  BroadcastLocked(msg);
}

void RunStream::AddCurveRowLocked(const json& row) {
  const std::int64_t unit = row.value("unit", std::int64_t{0});
  if (unit % curve_stride_ != 0) return;
  curve_.emplace_back(unit, Dump(row));
  if (curve_.size() >= std::max<std::size_t>(options_.curve_points, 2)) {
    // Keep the curve bounded: halve its resolution.
    curve_stride_ *= 2;
    std::erase_if(curve_, [&](const auto& r) { return r.first % curve_stride_ != 0; });
  }
}

}  // namespace spikefly::server
