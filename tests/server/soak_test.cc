// Soak and crash loops (ctest label soak). Short by default, so CI runs
// them in seconds; SPIKEFLY_SOAK=long (make soak) runs the long form and
// prints the figures docs/server.md quotes. Timing-sensitive figures are
// asserted in the long form only.
#include <signal.h>

#include <atomic>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "server/engine/trainer.h"
#include "tests/server/http_client.h"
#include "tests/server/serve_process.h"
#include "tests/server/test_server.h"
#include "tests/server/test_trainer.h"

namespace spikefly::testing {
namespace {

using nlohmann::json;

bool Long() {
  const char* s = std::getenv("SPIKEFLY_SOAK");
  return s != nullptr && std::string(s) == "long";
}

double RssMb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;
  return 0;
}

// A ball run small enough to make units (batches of 4 episodes) quick.
json BallRun(std::int64_t episodes) {
  return {{"scenario", "ball"},
          {"seed", 11},
          {"config", {{"training", {{"threads", 1}, {"episodes_per_batch", 4}, {"validate_every", 0}}}}},
          {"budget", {{"episodes", episodes}}}};
}

std::int64_t UnitsDone(const TestServer& s, const std::string& id) {
  return s.Get("/api/v1/runs/" + id).Json()["progress"]["units_done"];
}

TEST(Soak, FiftyStreamClientsOnABallRun) {
  const double phase_s = Long() ? 30.0 : 2.0;
  const int rounds = Long() ? 2 : 1;
  server::RunManagerOptions ro;
  ro.workers = 1;
  TestServer s({&engine::Scenarios, &engine::MakeTrainer}, ro);
  const Response r = s.Post("/api/v1/runs", BallRun(100000000));
  ASSERT_EQ(r.status, 201) << r.body;
  const std::string id = r.Json()["id"];
  WaitForStatus(s.port, id, {"running"});
  // The first unit makes the trainer's episode slots and gradients (about
  // 120 MB): measure after it, so RSS growth is the clients' alone.
  for (int i = 0; i < 6000 && UnitsDone(s, id) == 0; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  // Units per second over at least `seconds`, and (short form) on until a
  // unit has finished, for at most a minute: on a loaded machine one unit
  // can take longer than the short phase.
  const auto rate = [&](double seconds) {
    const std::int64_t u0 = UnitsDone(s, id);
    const auto t0 = std::chrono::steady_clock::now();
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
    std::int64_t u1 = UnitsDone(s, id);
    for (int i = 0; !Long() && u1 == u0 && i < 600; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
      u1 = UnitsDone(s, id);
    }
    return static_cast<double>(u1 - u0) / std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  };
  double alone = 0, watched = 0;
  std::int64_t messages = 0;
  double rss_start = 0, rss_end = 0;
  for (int round = 0; round < rounds; ++round) {
    alone += rate(phase_s);
    std::atomic<bool> stop{false};
    std::atomic<std::int64_t> got{0};
    std::atomic<int> open{0};
    std::vector<std::thread> clients;
    for (int c = 0; c < 50; ++c)
      clients.emplace_back([&] {
        WsClient ws(s.port, "/api/v1/runs/" + id + "/stream");
        ++open;
        while (!stop.load())
          if (ws.Read(5)) ++got;
      });
    for (int i = 0; i < 500 && open.load() < 50; ++i) std::this_thread::sleep_for(std::chrono::milliseconds(10));
    if (round == 0) rss_start = RssMb();
    watched += rate(phase_s);
    rss_end = RssMb();
    stop = true;
    for (auto& t : clients) t.join();
    messages += got.load();
    EXPECT_EQ(open.load(), 50);
  }
  const double ratio = watched / std::max(alone, 1e-9);
  std::printf("ball run: %.2f units/s alone, %.2f with 50 stream clients (%.1f%%), %lld messages, RSS %.1f -> %.1f MB\n",
              alone / rounds, watched / rounds, 100 * ratio, static_cast<long long>(messages), rss_start, rss_end);
  EXPECT_GT(messages, 50) << "every client is fed";
  EXPECT_GT(watched, 0) << "training goes on";
  EXPECT_LT(rss_end - rss_start, 64.0) << "memory stays bounded while 50 clients read";
  EXPECT_EQ(s.stats.ws_dropped_total.load(), 0) << "reading clients are not dropped";
  if (Long()) {
    EXPECT_GE(ratio, 0.95);
  }
}

// At the default rate limit (20 events/s per type) a stalled client's queue
// fills slowly; the small kernel send buffer (ws_send_buffer_bytes) keeps
// the bytes in our counted queue, so the drop comes at the bound.
TEST(Soak, ANeverReadingClientIsDroppedAtTheQueueBound) {
  server::ServerOptions so;
  so.ws_queue_limit_bytes = Long() ? (1u << 20) : (256u << 10);
  TestServer s(MechanismEngine(), {}, so);
  // Events small enough that the burst (40) fits under the bound: the
  // queue then fills at the rate limit, the regime the probe saw.
  const int event_bytes = Long() ? (16 << 10) : (4 << 10);
  const json body = {{"scenario", "mechanism"}, {"config", {{"unit_ms", 1}, {"event_bytes", event_bytes}}},
                     {"budget", {{"units", 100000000}}}};
  const std::string id = s.Post("/api/v1/runs", body).Json()["id"];
  StalledWsClient stalled(s.port, "/api/v1/runs/" + id + "/stream");
  const auto t0 = std::chrono::steady_clock::now();
  std::int64_t peak = 0;
  while (s.stats.ws_dropped_total.load() == 0 && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(60)) {
    peak = std::max<std::int64_t>(peak, s.stats.ws_queued_bytes.load());
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  const double t = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("stalled client dropped after %.1f s at a %zu B bound (peak queued %lld B)\n", t,
              so.ws_queue_limit_bytes, static_cast<long long>(peak));
  EXPECT_EQ(s.stats.ws_dropped_total.load(), 1);
  EXPECT_LE(peak, static_cast<std::int64_t>(so.ws_queue_limit_bytes + (20u << 10)));
  // 20 events/s fill the rest of the bound in seconds, plus the socket
  // buffers; without the small send buffer it took minutes.
  EXPECT_LT(t, 30.0);
  EXPECT_EQ(s.Get("/api/v1/runs/" + id).Json()["status"], "running");
}

// kill -9 at random moments: every run is listed, the one that trained is
// interrupted, it resumes, its metrics count every unit once, and no temp
// file is left.
TEST(Soak, KillNineAtRandomMoments) {
  const int rounds = Long() ? 20 : 3;
  const auto data = FreshDir("data");
  std::mt19937 rng(2027);
  std::string id;
  std::int64_t total = 0;
  for (int round = 0; round < rounds; ++round) {
    ServeProcess p(data, {"--workers", "1", "--checkpoint-interval-s", "0.2"});
    for (const auto& e : std::filesystem::recursive_directory_iterator(data))
      EXPECT_NE(e.path().extension(), ".tmp") << "round " << round << ": " << e.path();
    if (round == 0) {
      total = 5000000;
      const Response r = Request(p.port(), "POST", "/api/v1/runs",
                                 json{{"scenario", "gridworld"}, {"seed", 9}, {"budget", {{"iterations", total}}}}.dump());
      ASSERT_EQ(r.status, 201) << r.body;
      id = r.Json()["id"];
    } else {
      const json runs = Request(p.port(), "GET", "/api/v1/runs").Json();
      ASSERT_EQ(runs.size(), 1u) << "round " << round << ": every run is listed";
      ASSERT_EQ(runs[0]["status"], "interrupted") << runs.dump();
      // Metrics: units 1..units_done, each once.
      const std::string jsonl = Request(p.port(), "GET", "/api/v1/runs/" + id + "/metrics").body;
      std::istringstream lines(jsonl);
      std::string line;
      std::int64_t unit = 0;
      while (std::getline(lines, line)) ASSERT_EQ(json::parse(line)["unit"], ++unit) << "round " << round;
      EXPECT_EQ(unit, runs[0]["progress"]["units_done"].get<std::int64_t>());
      ASSERT_EQ(Request(p.port(), "POST", "/api/v1/runs/" + id + "/resume").status, 202);
    }
    WaitForStatus(p.port(), id, {"running"});
    std::this_thread::sleep_for(std::chrono::milliseconds(std::uniform_int_distribution<int>(50, 1500)(rng)));
    EXPECT_EQ(p.Kill(SIGKILL), 128 + SIGKILL);
  }
  std::printf("%d kill -9 rounds: listed, interrupted, resumed, metrics contiguous, no .tmp\n", rounds);
}

}  // namespace
}  // namespace spikefly::testing
