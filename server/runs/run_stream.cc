#include "server/runs/run_stream.h"

#include <algorithm>
#include <utility>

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
  KeepViewLocked(event);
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
  const bool on_curve = AddCurveRowLocked(row);
  if (clients_.empty()) return;
  if (on_curve) {
    pending_rows_.push_back(row);
    pending_latest_ = nullptr;
  } else {
    pending_latest_ = row;
  }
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

void RunStream::ResetCurve(const std::vector<json>& rows, std::int64_t stride) {
  std::lock_guard lock(mu_);
  curve_.clear();
  curve_stride_ = std::max<std::int64_t>(stride, 1);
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
  const json views = ViewsLocked();  // named: items() refers to it
  for (const auto& [key, value] : views.items()) {
    if (value.is_null() || (value.is_array() && value.empty())) continue;
    text += ",\"" + key + "\":" + Dump(value);
  }
  if (!last_value_map_.is_null()) text += R"(,"value_map":)" + Dump(last_value_map_);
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
  if (pending_rows_.empty() && pending_latest_.is_null()) return;
  // The rows on the curve (a stride doubled since they came drops some), so
  // the browser's live curve is the snapshot's; then the newest row, which
  // the header and summary follow. The full table is at /metrics.
  json rows = json::array();
  for (json& r : pending_rows_)
    if (r.value("unit", std::int64_t{0}) % curve_stride_ == 0) rows.push_back(std::move(r));
  if (!pending_latest_.is_null()) rows.push_back(std::move(pending_latest_));
  pending_rows_.clear();
  pending_latest_ = nullptr;
  BroadcastLocked({{"type", "metrics"}, {"run", run_id_}, {"curve_stride", curve_stride_}, {"rows", std::move(rows)}});
}

void RunStream::KeepViewLocked(const engine::Event& event) {
  constexpr std::size_t kDecisionTimes = 5000;
  const json& d = event.data;
  if (event.type == "value_map") {
    last_value_map_ = d;  // for the snapshot only: a finished run re-evaluates its map
    return;
  }
  if (event.type == "raster") {
    last_raster_ = d;
  } else if (event.type == "decision") {
    // A window run's sampled flight carries the camera: keep that one.
    if (!d.contains("camera") && !last_decision_.is_null()) return;
    last_decision_ = d;
  } else if (event.type == "episode") {
    // Prefer an episode with a trajectory (the sampled flight) over one without.
    if (d.contains("trajectory") || last_episode_.is_null() || !last_episode_.contains("trajectory")) last_episode_ = d;
    for (const auto& [k, v] : d.items()) {
      const bool ms = k.size() > 3 && k.compare(k.size() - 3, 3, "_ms") == 0 && k.find("decision") != std::string::npos;
      if (ms && v.is_number() && v.get<double>() > 0) decision_ms_.push_back(v.get<double>());
    }
    while (decision_ms_.size() > kDecisionTimes) decision_ms_.pop_front();
  } else {
    return;
  }
  views_changed_ = true;
}

json RunStream::ViewsLocked() const {
  return {{"raster", last_raster_},
          {"episode", last_episode_},
          {"decision", last_decision_},
          {"decision_ms", json(std::vector<double>(decision_ms_.begin(), decision_ms_.end()))}};
}

json RunStream::Views() const {
  std::lock_guard lock(mu_);
  return ViewsLocked();
}

void RunStream::RestoreViews(const json& v) {
  if (!v.is_object()) return;
  std::lock_guard lock(mu_);
  last_raster_ = v.value("raster", json(nullptr));
  last_episode_ = v.value("episode", json(nullptr));
  last_decision_ = v.value("decision", json(nullptr));
  decision_ms_.clear();
  if (v.contains("decision_ms") && v["decision_ms"].is_array())
    for (const json& x : v["decision_ms"])
      if (x.is_number()) decision_ms_.push_back(x.get<double>());
}

bool RunStream::TakeViewsChanged() {
  std::lock_guard lock(mu_);
  return std::exchange(views_changed_, false);
}

bool RunStream::AddCurveRowLocked(const json& row) {
  const std::int64_t unit = row.value("unit", std::int64_t{0});
  if (unit % curve_stride_ != 0) return false;
  curve_.emplace_back(unit, Dump(row));
  if (curve_.size() >= std::max<std::size_t>(options_.curve_points, 2)) {
    // Keep the curve bounded: halve its resolution.
    curve_stride_ *= 2;
    std::erase_if(curve_, [&](const auto& r) { return r.first % curve_stride_ != 0; });
  }
  return unit % curve_stride_ == 0;
}

}  // namespace spikefly::server
