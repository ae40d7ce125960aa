// Server measurements (not a test; prints numbers):
//   1. gridworld training throughput (steady state) with 0 and with 50 WebSocket clients attached;
//   2. GET /api/v1/runs/{id} latency (keep-alive) while training saturates the workers;
//   3. a client that never reads: peak queued bytes and process RSS.
// Usage: server_bench [iterations=10000 (measured, summed over the runs)] [workers=2]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>
#include <nlohmann/json.hpp>
#include <unistd.h>

#include "server/engine/trainer.h"
#include "server/http/api.h"
#include "server/runs/run_manager.h"
#include "server/http/server.h"

namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace sv = spikefly::server;

struct Bench {
  explicit Bench(int workers, double events_per_s = 20.0, std::size_t ws_limit = 1u << 20) {
    dir = std::filesystem::temp_directory_path() / ("spikefly-bench-" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    sv::RunManagerOptions ro;
    ro.data_dir = dir;
    ro.workers = workers;
    ro.stream_events_per_s = events_per_s;
    ro.stream_event_burst = std::max(40.0, events_per_s);
    ro.checkpoint_interval_s = 2.0;
    sv::ServerOptions so;
    so.port = 0;
    so.ws_queue_limit_bytes = ws_limit;
    manager = std::make_unique<sv::RunManager>(
        ro, sv::EngineHooks{&spikefly::engine::Scenarios, &spikefly::engine::MakeTrainer}, &sv::RunJson);
    api = std::make_unique<sv::Api>(*manager, stats, sv::ApiOptions{});
    server = std::make_unique<sv::Server>(*api, stats, so);
    server->Start();
  }
  ~Bench() {
    manager->Shutdown(std::chrono::seconds(10));
    server->Stop();
    std::filesystem::remove_all(dir);
  }
  std::string Create(std::uint64_t seed, std::int64_t iterations) {
    return manager->Create({"gridworld", seed, json::object(), {{"iterations", iterations}}, ""}).id;
  }
  bool AllDone(const std::vector<std::string>& ids) {
    for (const auto& id : ids)
      if (manager->Get(id).view.status != sv::RunStatus::kSucceeded) return false;
    return true;
  }
  std::filesystem::path dir;
  sv::ServerStats stats;
  std::unique_ptr<sv::RunManager> manager;
  std::unique_ptr<sv::Api> api;
  std::unique_ptr<sv::Server> server;
};

// Reading WebSocket clients, all on one thread.
class Readers {
 public:
  Readers(unsigned short port, const std::vector<std::string>& ids, int n) {
    for (int i = 0; i < n; ++i) {
      auto c = std::make_shared<Client>(ioc_);
      auto& lowest = beast::get_lowest_layer(c->ws);
      lowest.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
      c->ws.handshake("127.0.0.1", "/api/v1/runs/" + ids[static_cast<std::size_t>(i) % ids.size()] + "/stream");
      clients_.push_back(c);
      Read(c);
    }
    thread_ = std::thread([this] { ioc_.run(); });
  }
  ~Readers() {
    net::post(ioc_, [this] {
      for (auto& c : clients_) {
        beast::error_code ec;
        beast::get_lowest_layer(c->ws).socket().close(ec);
      }
    });
    thread_.join();
  }
  std::int64_t messages() const { return messages_.load(); }

 private:
  struct Client {
    explicit Client(net::io_context& ioc) : ws(ioc) {}
    websocket::stream<beast::tcp_stream> ws;
    beast::flat_buffer buf;
  };
  void Read(const std::shared_ptr<Client>& c) {
    c->ws.async_read(c->buf, [this, c](beast::error_code ec, std::size_t) {
      if (ec) return;
      c->buf.consume(c->buf.size());
      ++messages_;
      Read(c);
    });
  }
  net::io_context ioc_;
  std::vector<std::shared_ptr<Client>> clients_;
  std::thread thread_;
  std::atomic<std::int64_t> messages_{0};
};

// Training throughput of `workers` runs (one per worker) with `clients`
// stream readers attached, over the same stretch of training in every trial
// (iterations [warm, warm + span) summed over the runs): the gridworld's cost
// per iteration changes as it learns, so a fixed time window would compare
// different phases.
double Throughput(int workers, int clients, std::int64_t warm, std::int64_t span, double* messages_per_s) {
  Bench b(workers);
  std::vector<std::string> ids;
  for (int r = 0; r < workers; ++r) ids.push_back(b.Create(100 + static_cast<std::uint64_t>(r), 10000000));
  std::unique_ptr<Readers> readers;
  if (clients > 0) readers = std::make_unique<Readers>(b.server->port(), ids, clients);
  auto units = [&] {
    std::int64_t n = 0;
    for (const auto& id : ids) n += b.manager->Get(id).view.units_done;
    return n;
  };
  while (units() < warm) std::this_thread::sleep_for(std::chrono::microseconds(200));
  const std::int64_t m0 = readers ? readers->messages() : 0;
  const std::int64_t u0 = units();
  const auto t0 = Clock::now();
  std::int64_t u1 = u0;
  while ((u1 = units()) < u0 + span) std::this_thread::sleep_for(std::chrono::microseconds(200));
  const double s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (messages_per_s != nullptr) *messages_per_s = readers ? static_cast<double>(readers->messages() - m0) / s : 0;
  return static_cast<double>(u1 - u0) / s;
}

long RssKb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::atol(line.c_str() + 6);
  return -1;
}

}  // namespace

int main(int argc, char** argv) {
  const std::int64_t iterations = argc > 1 ? std::atoll(argv[1]) : 10000;
  const int workers = argc > 2 ? std::atoi(argv[2]) : 2;
  std::printf("gridworld, %d runs on %d workers\n", workers, workers);

  // 1. Throughput without and with 50 stream clients: 7 trials of each,
  // interleaved so that the load of a shared machine hits both alike; medians.
  std::vector<double> none, fifty;
  double msgs = 0;
  const std::int64_t warm = 2000, span = iterations;
  for (int rep = 0; rep < 7; ++rep) {
    none.push_back(Throughput(workers, 0, warm, span, nullptr));
    fifty.push_back(Throughput(workers, 50, warm, span, &msgs));
  }
  std::sort(none.begin(), none.end());
  std::sort(fifty.begin(), fifty.end());
  const double n50 = none[none.size() / 2], f50 = fifty[fifty.size() / 2];
  std::printf("throughput over iterations [%lld, %lld) (median of 7): %.0f it/s with no client [%.0f..%.0f], %.0f it/s "
              "with 50 clients attached [%.0f..%.0f] = %.1f%% (%.0f messages/s delivered to the 50)\n",
              static_cast<long long>(warm), static_cast<long long>(warm + span), n50, none.front(), none.back(), f50,
              fifty.front(), fifty.back(), 100.0 * f50 / n50, msgs);

  // 2. Latency of GET /api/v1/runs/{id} on one keep-alive connection while training saturates the workers.
  {
    Bench b(workers);
    std::vector<std::string> ids;
    for (int r = 0; r < workers; ++r) ids.push_back(b.Create(200 + static_cast<std::uint64_t>(r), iterations * 10));
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    net::io_context ioc;
    beast::tcp_stream stream(ioc);
    stream.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), b.server->port()));
    std::vector<double> ms;
    beast::flat_buffer buf;
    for (int i = 0; i < 3000; ++i) {
      http::request<http::empty_body> req{http::verb::get, "/api/v1/runs/" + ids[0], 11};
      req.set(http::field::host, "127.0.0.1");
      const auto t0 = Clock::now();
      http::write(stream, req);
      http::response<http::string_body> res;
      http::read(stream, buf, res);
      ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - t0).count());
      if (res.result_int() != 200) std::printf("unexpected status %u\n", res.result_int());
    }
    const bool saturated = b.manager->Get(ids[0]).view.status == sv::RunStatus::kRunning;
    std::sort(ms.begin(), ms.end());
    std::printf("GET /runs/{id} while training (%s): p50 %.3f ms, p99 %.3f ms, max %.3f ms (%zu requests)\n",
                saturated ? "workers busy throughout" : "RUN ENDED EARLY", ms[ms.size() / 2],
                ms[ms.size() * 99 / 100], ms.back(), ms.size());
  }

  // 3. A client that never reads, every event let through so the stream is heavy.
  {
    const std::size_t limit = 1u << 20;
    Bench b(workers, 1e6, limit);
    const std::string id = b.Create(300, iterations * 5);
    const long rss0 = RssKb();
    net::io_context ioc;
    websocket::stream<beast::tcp_stream> ws(ioc);
    auto& sock = beast::get_lowest_layer(ws).socket();
    sock.open(tcp::v4());
    sock.set_option(net::socket_base::receive_buffer_size(4096));
    sock.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), b.server->port()));
    ws.handshake("127.0.0.1", "/api/v1/runs/" + id + "/stream");
    std::int64_t peak = 0;
    long peak_rss = rss0;
    const auto t0 = Clock::now();
    while (Clock::now() - t0 < std::chrono::seconds(4)) {
      peak = std::max<std::int64_t>(peak, b.stats.ws_queued_bytes.load());
      peak_rss = std::max(peak_rss, RssKb());
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    std::printf("stalled client: queue limit %zu B, peak queued %lld B, dropped %lld, RSS %ld -> peak %ld kB, "
                "run at %lld iterations\n",
                limit, static_cast<long long>(peak), static_cast<long long>(b.stats.ws_dropped_total.load()), rss0,
                peak_rss, static_cast<long long>(b.manager->Get(id).view.units_done));
  }
  return 0;
}
