// The fan-out of one run's live stream: its subscribers, the rate limit of
// trainer events (a token bucket per event type), the batching of metric
// rows into one message every metrics_batch_s, and the learning curve kept
// (thinned, bounded) for the snapshot a new subscriber gets first, with the
// latest rich views (raster, episode, decision, the decision-time histogram)
// so a reopened or resumed run shows them at once. Called
// from training threads and network threads; never blocks on a socket and
// takes only its own lock, so a trainer's Publish never waits on the run's
// state or on a disk.
#ifndef SPIKEFLY_SERVER_RUNS_RUN_STREAM_H_
#define SPIKEFLY_SERVER_RUNS_RUN_STREAM_H_

#include <atomic>
#include <chrono>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <utility>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/engine/trainer.h"

namespace spikefly::server {

// One subscriber of a run's stream, as the training side sees it.
class StreamClient {
 public:
  virtual ~StreamClient() = default;
  // Queues one message and returns at once. Returns false when the client is
  // gone or its bounded queue is full; the stream then forgets it (and the
  // client closes itself).
  virtual bool Offer(std::shared_ptr<const std::string> message) = 0;
  // Queues a normal close (code 1000) with `reason` after what is queued.
  virtual void Finish(const std::string& reason) = 0;
};

struct StreamOptions {
  double events_per_s = 20.0;      // per run and event type (token bucket refill)
  double event_burst = 40.0;       // per run and event type (token bucket size)
  double metrics_batch_s = 0.1;    // metric rows are batched into one message this often
  std::size_t metrics_batch_rows = 20;  // at most this many rows per message (evenly thinned, last kept)
  std::size_t curve_points = 1000; // learning-curve rows kept for snapshots
};

// Counters shared by every stream of a server, for /metrics.
struct StreamCounters {
  std::atomic<std::int64_t> events_total{0};    // trainer events received
  std::atomic<std::int64_t> events_dropped{0};  // dropped by the rate limit
  std::atomic<std::int64_t> episodes_total{0};  // "episode" events received
};

class RunStream {
 public:
  RunStream(std::string run_id, const StreamOptions& options, StreamCounters& counters);

  // A trainer event: kept as the latest view of its kind, rate-limited per
  // type, then sent to every subscriber.
  void Publish(engine::Event event);
  // A metrics row of a finished unit: kept in the curve, and batched for the
  // subscribers (sent once metrics_batch_s has passed since the last batch).
  // The batches carry the rows that go on the curve (every curve_stride-th
  // unit) and the newest row: a live curve is the curve a reload gets.
  void AddRow(const nlohmann::json& row);
  // The kept views {"raster", "episode", "decision", "decision_ms": [..]}
  // (null when none), for views.json; and setting them back from it.
  nlohmann::json Views() const;
  void RestoreViews(const nlohmann::json& views);
  // Whether the views changed since the last call (then they are worth a write).
  bool TakeViewsChanged();
  // Sends the batched rows now (before a status change).
  void FlushRows();
  // Sends one message to every subscriber.
  void Broadcast(const nlohmann::json& message);
  // Replaces the curve (on resume, from the stored rows).
  void ResetCurve(const std::vector<nlohmann::json>& rows);
  // Replaces the curve with rows already thinned to every stride-th unit
  // (at start-up, from RunStore::IndexMetrics).
  void ResetCurve(const std::vector<nlohmann::json>& rows, std::int64_t stride);
  // Offers `client` the snapshot {"type":"snapshot","run":run_json,
  // "config":config_json,"curve_stride":..,"curve":[..]} and registers it.
  // The JSON texts are pre-serialised by the caller.
  void Subscribe(std::shared_ptr<StreamClient> client, const std::string& run_json, const std::string& config_json);
  void Unsubscribe(const StreamClient* client);
  // Sends `message`, then closes every subscriber normally with `reason`
  // and refuses new ones (the run is gone).
  void Close(const nlohmann::json& message, const std::string& reason);
  std::size_t clients() const;

 private:
  struct Bucket {
    double tokens = 0.0;
    std::chrono::steady_clock::time_point last{};
    std::int64_t dropped = 0;
  };
  void BroadcastLocked(const nlohmann::json& message);
  void FlushRowsLocked();
  bool AddCurveRowLocked(const nlohmann::json& row);  // true if the row is on the curve
  void KeepViewLocked(const engine::Event& event);
  nlohmann::json ViewsLocked() const;

  const std::string run_id_;
  const StreamOptions& options_;
  StreamCounters& counters_;
  mutable std::mutex mu_;  // guards everything below
  bool closed_ = false;
  std::vector<std::shared_ptr<StreamClient>> clients_;
  std::map<std::string, Bucket> buckets_;
  std::vector<nlohmann::json> pending_rows_;  // curve rows not yet streamed
  nlohmann::json pending_latest_ = nullptr;   // the newest row, when not on the curve
  // The latest views, and the decision times of the latest episodes.
  nlohmann::json last_raster_ = nullptr;
  nlohmann::json last_episode_ = nullptr;
  nlohmann::json last_decision_ = nullptr;
  nlohmann::json last_value_map_ = nullptr;
  std::deque<double> decision_ms_;
  bool views_changed_ = false;
  std::chrono::steady_clock::time_point last_batch_{};
  // Every curve_stride_-th metrics row as (unit, JSON text), bounded by
  // curve_points; kept serialised so a snapshot is a concatenation.
  std::vector<std::pair<std::int64_t, std::string>> curve_;
  std::int64_t curve_stride_ = 1;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_RUN_STREAM_H_
