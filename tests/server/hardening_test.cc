// The defects an adversarial probe found, each over real sockets: numbers
// beyond a double, error fields, Host/Origin/Content-Type checks, inbound
// stream data, durable and stream-closing DELETE, requests racing a DELETE,
// the data directory's lock, checkpoint cost, streamed metrics and the
// start-up index.
#include <unistd.h>

#include <atomic>
#include <fstream>
#include <future>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>

#include "server/engine/trainer.h"
#include "tests/server/http_client.h"
#include "tests/server/test_server.h"
#include "tests/server/test_trainer.h"

namespace spikefly::testing {
namespace {

using nlohmann::json;

void ExpectProblem(const Response& r, int status, const std::string& code, const std::string& field = {}) {
  EXPECT_EQ(r.status, status) << r.body;
  const json p = r.Json();
  ASSERT_TRUE(p.is_object()) << r.body;
  EXPECT_EQ(p.value("code", ""), code) << r.body;
  if (!field.empty()) {
    EXPECT_EQ(p.value("field", ""), field) << r.body;
  }
}

json Mechanism(double unit_ms, int units, json extra = json::object()) {
  json config{{"unit_ms", unit_ms}};
  for (auto& [k, v] : extra.items()) config[k] = v;
  return {{"scenario", "mechanism"}, {"seed", 3}, {"config", config}, {"budget", {{"units", units}}}};
}

server::EngineHooks RealEngine() { return {&engine::Scenarios, &engine::MakeTrainer}; }

TEST(Hardening, NumbersBeyondADoubleAre400NamingTheField) {
  TestServer s(RealEngine());
  const std::string runs = "/api/v1/runs";
  ExpectProblem(Request(s.port, "POST", runs, R"({"scenario":"gridworld","seed":1e400})"), 400, "invalid_value", "seed");
  ExpectProblem(Request(s.port, "POST", runs, R"({"scenario":"gridworld","budget":{"iterations":1e400}})"), 400,
                "invalid_value", "budget.iterations");
  ExpectProblem(Request(s.port, "POST", runs, R"({"scenario":"gridworld","config":{"lif":{"tau0_ms":-1e400}}})"), 400,
                "invalid_value", "config.lif.tau0_ms");
  ExpectProblem(Request(s.port, "POST", runs, R"({"scenario":"gridworld","seed":1,"seed":2})"), 400, "duplicate_key",
                "seed");
  ExpectProblem(Request(s.port, "POST", runs, R"({"scenario":"gridworld","config":{"lif":{"dt_ms":1,"dt_ms":2}}})"), 400,
                "duplicate_key", "config.lif.dt_ms");
  const std::string id = s.Post(runs, {{"scenario", "gridworld"}, {"budget", {{"iterations", 1}}}}).Json()["id"];
  WaitForStatus(s.port, id, {"succeeded"});
  ExpectProblem(Request(s.port, "POST", runs + "/" + id + "/evaluate", R"({"seed":1e400})"), 400, "invalid_value",
                "seed");
  EXPECT_EQ(s.stats.server_errors_total.load(), 0);
}

TEST(Hardening, ConfigErrorsNameTheirOwnField) {
  TestServer s(RealEngine());
  const std::string runs = "/api/v1/runs";
  ExpectProblem(s.Post(runs, {{"scenario", "gridworld"}, {"budget", {{"iterations", 1000000000000LL}}}}), 422,
                "invalid_config", "budget.iterations");
  ExpectProblem(s.Post(runs, {{"scenario", "ball"}, {"budget", {{"episodes", 1000000000000LL}}}}), 422,
                "invalid_config", "budget.episodes");
  ExpectProblem(s.Post(runs, {{"scenario", "gridworld"}, {"config", {{"lif", {{"dt_ms", 1e-9}}}}}}), 422,
                "invalid_config", "config.lif.dt_ms");
  ExpectProblem(s.Post(runs, {{"scenario", "gridworld"}, {"config", {{"lif", {{"tau0_ms", 1e308}}}}}}), 422,
                "invalid_config", "config.lif.tau0_ms");
  ExpectProblem(s.Post(runs, {{"scenario", "window"}, {"config", {{"gridworld", {{"lif", {{"theta", -1}}}}}}}}), 422,
                "invalid_config", "config.gridworld.lif.theta");
  ExpectProblem(s.Post(runs, {{"scenario", "ball"}, {"config", {{"snn", {{"n_hidden", 1e300}}}}}}), 422,
                "invalid_config", "config.snn.n_hidden");
  ExpectProblem(s.Post(runs, {{"scenario", "gridworld"}, {"config", {{"warp", 1}}}}), 422, "invalid_config",
                "config.warp");
  EXPECT_EQ(s.Get(runs).Json(), json::array());
}

TEST(Hardening, HostOriginAndContentTypeAreChecked) {
  server::ApiOptions ao;
  ao.allowed_hosts = {"spikefly.internal"};
  TestServer s(MechanismEngine(), {}, {}, ao);
  const std::string runs = "/api/v1/runs";
  const std::string body = Mechanism(1, 5).dump();
  // DNS rebinding: a name that is not ours.
  ExpectProblem(Request(s.port, "GET", runs, {}, {{"Host", "evil.example:8080"}}), 400, "host_not_allowed", "Host");
  EXPECT_EQ(Request(s.port, "GET", runs, {}, {{"Host", "spikefly.internal:8080"}}).status, 200);
  EXPECT_EQ(Request(s.port, "GET", runs, {}, {{"Host", "localhost:1"}}).status, 200);
  EXPECT_EQ(Request(s.port, "GET", runs, {}, {{"Host", "[::1]:1"}}).status, 200);
  // A page of another site may not change runs.
  const std::string self = "http://127.0.0.1";
  ExpectProblem(Request(s.port, "POST", runs, body, {{"Origin", "http://evil.example"}}), 403, "cross_origin", "Origin");
  EXPECT_EQ(Request(s.port, "POST", runs, body, {{"Origin", self}}).status, 201);
  // Bodies must be JSON by their Content-Type.
  ExpectProblem(Request(s.port, "POST", runs, body, {{"Content-Type", ""}}), 415, "unsupported_media_type");
  ExpectProblem(Request(s.port, "POST", runs, body, {{"Content-Type", "text/plain"}}), 415, "unsupported_media_type");
  // HTTP/1.1 needs a Host; HTTP/1.0 may omit it.
  const std::string no_host = RawExchange(s.port, "GET /healthz HTTP/1.1\r\nConnection: close\r\n\r\n", 5);
  EXPECT_EQ(no_host.rfind("HTTP/1.1 400", 0), 0u) << no_host;
  EXPECT_NE(no_host.find("missing_host"), std::string::npos);
  const std::string old = RawExchange(s.port, "GET /healthz HTTP/1.0\r\n\r\n", 5);
  EXPECT_EQ(old.rfind("HTTP/1.0 200", 0), 0u) << old;
  // Only chunked may be a request's last transfer coding.
  const std::string te = RawExchange(s.port,
      "POST /api/v1/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
      "Transfer-Encoding: gzip\r\n\r\n{}", 5);
  EXPECT_EQ(te.rfind("HTTP/1.1 400", 0), 0u) << te;
  // A stream opened from another site's page is refused.
  const std::string id = s.Get(runs).Json()[0]["id"];
  const std::string upgrade =
      "GET /api/v1/runs/" + id + "/stream HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
      "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n";
  const std::string foreign = RawExchange(s.port, upgrade + "Origin: http://evil.example\r\n\r\n", 5);
  EXPECT_EQ(foreign.rfind("HTTP/1.1 403", 0), 0u) << foreign;
  const std::string own = RawExchange(s.port, upgrade + "Origin: http://127.0.0.1\r\n\r\n", 1);
  EXPECT_EQ(own.rfind("HTTP/1.1 101", 0), 0u) << own;
}

TEST(Hardening, StreamClientsThatSendTooMuchAreClosed) {
  TestServer s(MechanismEngine());
  const std::string id = s.Post("/api/v1/runs", Mechanism(5, 2000)).Json()["id"];
  const std::string target = "/api/v1/runs/" + id + "/stream";
  {
    WsClient small(s.port, target);
    ASSERT_TRUE(small.Read(5).has_value());
    EXPECT_TRUE(small.SendFrame("hello", true)) << "a short message is ignored";
    EXPECT_TRUE(small.Read(5).has_value()) << "and the stream goes on";
  }
  // An unfinished fragmented message growing past the 4 KiB limit.
  WsClient abuser(s.port, target);
  ASSERT_TRUE(abuser.Read(5).has_value());
  const std::string fragment(1024, 'x');
  for (int i = 0; i < 64 && abuser.SendFrame(fragment, false); ++i) {
  }
  for (int i = 0; i < 200 && !abuser.closed(); ++i) abuser.Read(5);
  EXPECT_TRUE(abuser.closed());
  // The server answers with close code 1009 (too big). A client still
  // sending when the server tears the connection down can get a TCP reset
  // that discards that frame before it is read (2 in 5 runs under load), so
  // the code is checked when the frame arrived; the count is checked always.
  if (abuser.close_code() != 0) {
    EXPECT_EQ(abuser.close_code(), 1009) << abuser.close_reason();
  }
  EXPECT_EQ(PromValue(s.Get("/metrics").body, "spikefly_ws_abusive_clients_total"), 1);
}

TEST(Hardening, DeleteClosesStreamsAndRemovesTheFolderBeforeAnswering) {
  TestServer s(MechanismEngine());
  const std::string id = s.Post("/api/v1/runs", Mechanism(5, 100000)).Json()["id"];
  WaitForStatus(s.port, id, {"running"});
  WsClient a(s.port, "/api/v1/runs/" + id + "/stream");
  WsClient b(s.port, "/api/v1/runs/" + id + "/stream");
  ASSERT_TRUE(a.Read(5).has_value());
  ASSERT_TRUE(b.Read(5).has_value());
  EXPECT_EQ(Request(s.port, "DELETE", "/api/v1/runs/" + id).status, 204);
  EXPECT_FALSE(std::filesystem::exists(s.data_dir / id)) << "gone (renamed to a tombstone) before the 204";
  for (WsClient* c : {&a, &b}) {
    bool deleted = false;
    for (int i = 0; i < 1000 && !c->closed(); ++i) {
      const auto m = c->Read(5);
      if (m && (*m)["type"] == "deleted") deleted = true;
    }
    EXPECT_TRUE(deleted);
    EXPECT_EQ(c->close_code(), 1000);
    EXPECT_EQ(c->close_reason(), "run deleted");
  }
  for (int i = 0; i < 200 && s.stats.ws_connections.load() > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_EQ(s.stats.ws_connections.load(), 0) << "closed streams no longer count against the connection limit";
  ExpectProblem(s.Get("/api/v1/runs/" + id), 404, "run_not_found");
  for (int i = 0; i < 200 && std::filesystem::exists(s.data_dir / (".deleted-" + id)); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(std::filesystem::exists(s.data_dir / (".deleted-" + id)));
}

TEST(Hardening, RequestsRacingADeleteAre404WithoutServerPaths) {
  TestServer s(MechanismEngine());
  int not_found = 0;
  for (int round = 0; round < 15; ++round) {
    const std::string id = s.Post("/api/v1/runs", Mechanism(1, 100000)).Json()["id"];
    const std::string base = "/api/v1/runs/" + id;
    auto evaluate = std::async(std::launch::async, [&] { return s.Post(base + "/evaluate"); });
    auto weights = std::async(std::launch::async, [&] { return s.Get(base + "/weights"); });
    auto metrics = std::async(std::launch::async, [&] { return s.Get(base + "/metrics?format=csv"); });
    EXPECT_EQ(Request(s.port, "DELETE", base).status, 204);
    for (const Response& r : {evaluate.get(), weights.get(), metrics.get()}) {
      EXPECT_TRUE(r.status == 200 || r.status == 404) << r.status << " " << r.body;
      if (r.status == 404) {
        ++not_found;
        EXPECT_EQ(r.Json().value("code", ""), "run_not_found") << r.body;
      }
      EXPECT_EQ(r.body.find(s.data_dir.string()), std::string::npos) << "a server path in: " << r.body;
    }
  }
  EXPECT_EQ(s.stats.server_errors_total.load(), 0);
  std::printf("racing requests answered 404: %d of 45\n", not_found);
}

TEST(Hardening, ASecondManagerOnTheSameDataDirectoryIsRefused) {
  TestServer s(MechanismEngine());
  server::RunManagerOptions ro;
  ro.data_dir = s.data_dir;
  try {
    server::RunManager second(ro, MechanismEngine());
    ADD_FAILURE() << "a second manager took the data directory";
  } catch (const server::DataDirLocked& e) {
    EXPECT_NE(std::string(e.what()).find("in use by another spikefly serve (pid " + std::to_string(::getpid())),
              std::string::npos)
        << e.what();
  }
}

TEST(Hardening, CheckpointsTakeABoundedShareOfTrainingTime) {
  server::RunManagerOptions ro;
  ro.checkpoint_interval_s = 0;  // without the bound: a checkpoint after every unit
  TestServer s(MechanismEngine(), ro);
  // 400 units of 2 ms; a checkpoint takes 40 ms: at most 5% of the time
  // means one every 0.76 s at the most, about 2 over the run (plus the first
  // and the last), instead of 400 (16 s).
  const auto t0 = std::chrono::steady_clock::now();
  const std::string id = s.Post("/api/v1/runs", Mechanism(2, 400, {{"checkpoint_ms", 40}})).Json()["id"];
  WaitForStatus(s.port, id, {"succeeded"}, 60);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  const std::string prom = s.Get("/metrics").body;
  const double n = PromValue(prom, "spikefly_checkpoints_total");
  const double spent = PromValue(prom, "spikefly_checkpoint_seconds_total");
  std::printf("checkpoints: %.0f taking %.2f s of %.2f s\n", n, spent, wall);
  EXPECT_GE(n, 2);
  EXPECT_LE(n, 2 + wall / 0.76 + 1);
}

TEST(Hardening, MetricsDownloadIsStreamedAndRestartIndexesTheRows) {
  const auto data = FreshDir("data");
  server::RunManagerOptions ro;
  ro.data_dir = data;
  ro.curve_points = 64;
  std::string id;
  const int kUnits = 3000;
  {
    TestServer s(MechanismEngine(), ro);
    id = s.Post("/api/v1/runs", Mechanism(0, kUnits)).Json()["id"];
    WaitForStatus(s.port, id, {"succeeded"}, 60);
    const Response csv = s.Get("/api/v1/runs/" + id + "/metrics?format=csv");
    EXPECT_EQ(csv.Header("transfer-encoding"), "chunked");
    std::istringstream lines(csv.body);
    std::string line;
    std::getline(lines, line);
    EXPECT_EQ(line, "unit,loss,reward");
    int n = 0;
    while (std::getline(lines, line)) EXPECT_EQ(line.substr(0, line.find(',')), std::to_string(++n));
    EXPECT_EQ(n, kUnits);
    const Response jsonl = s.Get("/api/v1/runs/" + id + "/metrics");
    EXPECT_EQ(jsonl.body, *server::ReadFile(data / id / "metrics.jsonl"));
    EXPECT_EQ(Request(s.port, "HEAD", "/api/v1/runs/" + id + "/metrics").body, "");
  }
  TestServer again(MechanismEngine(), ro);
  const json run = again.Get("/api/v1/runs/" + id).Json();
  EXPECT_EQ(run["latest_metrics"]["unit"], kUnits) << "the last row, from the index";
  WsClient ws(again.port, "/api/v1/runs/" + id + "/stream");
  const auto snap = ws.Read(5);
  ASSERT_TRUE(snap.has_value());
  const std::int64_t stride = (*snap)["curve_stride"];
  EXPECT_EQ(stride, 64) << "3000 rows over at most 64 points";
  ASSERT_FALSE((*snap)["curve"].empty());
  for (const auto& row : (*snap)["curve"]) EXPECT_EQ(row["unit"].get<std::int64_t>() % stride, 0);
}

}  // namespace
}  // namespace spikefly::testing
