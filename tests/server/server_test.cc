// The server's mechanisms over real sockets: HTTP limits and errors, static
// files, run lifecycle, storage, streaming and slow clients. Runs use the
// test-only MechanismTrainer (timed units, sized events) so the timings are
// deterministic; gridworld_server_test.cc drives the real scenario.
#include <fstream>
#include <thread>

#include <gtest/gtest.h>

#include "server/engine/safetensors.h"
#include "tests/server/http_client.h"
#include "tests/server/test_server.h"
#include "tests/server/test_trainer.h"

namespace spikefly::testing {
namespace {

using nlohmann::json;

json CreateBody(double unit_ms, int units, int event_bytes = 100) {
  return {{"scenario", "mechanism"}, {"seed", 3}, {"config", {{"unit_ms", unit_ms}, {"event_bytes", event_bytes}}},
          {"budget", {{"units", units}}}};
}

void ExpectProblem(const Response& r, int status, const std::string& code, const std::string& field = {}) {
  EXPECT_EQ(r.status, status) << r.body;
  EXPECT_EQ(r.Header("content-type"), "application/problem+json") << r.body;
  const json p = r.Json();
  ASSERT_TRUE(p.is_object()) << r.body;
  EXPECT_EQ(p.value("code", ""), code) << r.body;
  EXPECT_EQ(p.value("status", 0), status);
  if (!field.empty()) {
    EXPECT_EQ(p.value("field", ""), field) << r.body;
  }
}

TEST(Server, HealthMetricsAndOpenApi) {
  TestServer s(MechanismEngine());
  const Response h = s.Get("/healthz");
  EXPECT_EQ(h.status, 200);
  EXPECT_EQ(h.Json()["status"], "ok");
  EXPECT_EQ(s.Get("/api/v1/healthz").status, 200);  // the docker HEALTHCHECK's path
  EXPECT_EQ(s.Get("/api/v1/metrics").status, 200);
  const Response m = s.Get("/metrics");
  EXPECT_EQ(m.status, 200);
  EXPECT_NE(m.Header("content-type").find("text/plain"), std::string::npos);
  EXPECT_EQ(PromValue(m.body, "spikefly_runs{status=\"running\"}"), 0);
  EXPECT_GE(PromValue(m.body, "spikefly_http_connections"), 1);
  const json doc = s.Get("/api/v1/openapi.json").Json();
  ASSERT_TRUE(doc.is_object());
  EXPECT_EQ(doc["openapi"].get<std::string>().substr(0, 2), "3.");
  for (const char* p : {"/api/v1/runs", "/api/v1/runs/{id}", "/api/v1/runs/{id}/stop", "/api/v1/runs/{id}/weights",
                        "/api/v1/runs/{id}/stream", "/api/v1/scenarios", "/healthz", "/metrics", "/api/v1/healthz"})
    EXPECT_TRUE(doc["paths"].contains(p)) << p;
  const json sc = s.Get("/api/v1/scenarios").Json();
  ASSERT_EQ(sc.size(), 1u);
  EXPECT_EQ(sc[0]["default_budget"]["units"], 50);
}

TEST(Server, StaticFilesWithTypesAndNoTraversal) {
  const auto root = FreshDir("web");
  std::filesystem::create_directories(root / "web" / "js");
  std::ofstream(root / "web" / "index.html") << "<!doctype html><title>x</title>";
  std::ofstream(root / "web" / "js" / "app.js") << "console.log(1)";
  std::ofstream(root / "web" / "style.css") << "body{}";
  std::ofstream(root / "secret.txt") << "top secret";
  std::filesystem::create_symlink(root / "secret.txt", root / "web" / "link.txt");
  server::ApiOptions ao;
  ao.web_dir = root / "web";
  TestServer s(MechanismEngine(), {}, {}, ao);
  const Response index = s.Get("/");
  EXPECT_EQ(index.status, 200);
  EXPECT_EQ(index.Header("content-type"), "text/html; charset=utf-8");
  EXPECT_EQ(s.Get("/js/app.js").Header("content-type"), "text/javascript; charset=utf-8");
  EXPECT_EQ(s.Get("/style.css").Header("content-type"), "text/css; charset=utf-8");
  const Response head = Request(s.port, "HEAD", "/index.html");
  EXPECT_EQ(head.status, 200);
  EXPECT_EQ(head.Header("content-length"), std::to_string(31));
  for (const char* evil : {"/../secret.txt", "/js/../../secret.txt", "/%2e%2e/secret.txt", "/js/..%2f..%2fsecret.txt"}) {
    const Response r = s.Get(evil);
    EXPECT_TRUE(r.status == 400 || r.status == 404) << evil << " -> " << r.status;
    EXPECT_EQ(r.body.find("top secret"), std::string::npos) << evil;
  }
  EXPECT_EQ(s.Get("/link.txt").status, 404) << "a symlink out of the web folder is not served";
  EXPECT_EQ(s.Get("/nope.html").status, 404);
  ExpectProblem(Request(s.port, "POST", "/index.html", "{}"), 405, "method_not_allowed");
  ExpectProblem(s.Get("/%zz"), 400, "bad_target");
}

TEST(Server, BadInputGetsItsStatusAndChangesNothing) {
  server::RunManagerOptions ro;
  ro.max_active_runs = 2;
  server::ServerOptions so;
  so.body_limit_bytes = 4096;
  so.header_limit_bytes = 2048;
  TestServer s(MechanismEngine(), ro, so);
  const std::string runs = "/api/v1/runs";
  ExpectProblem(Request(s.port, "POST", runs, "{\"scenario\": "), 400, "malformed_json");
  ExpectProblem(Request(s.port, "POST", runs, std::string(40, '[') + std::string(40, ']')), 400, "json_too_deep");
  ExpectProblem(Request(s.port, "POST", runs, "[1,2]"), 400, "invalid_type", "body");
  ExpectProblem(s.Post(runs, {{"scenario", "mechanism"}, {"sede", 1}}), 400, "unknown_field", "sede");
  ExpectProblem(s.Post(runs, {{"scenario", "mechanism"}, {"seed", "one"}}), 400, "invalid_type", "seed");
  ExpectProblem(s.Post(runs, {{"scenario", "mechanism"}, {"seed", -4}}), 400, "invalid_type", "seed");
  ExpectProblem(s.Post(runs, {{"scenario", 5}}), 400, "invalid_type", "scenario");
  ExpectProblem(s.Post(runs, {{"config", json::object()}}), 400, "missing_field", "scenario");
  ExpectProblem(s.Post(runs, {{"scenario", "mechanism"}, {"config", 3}}), 400, "invalid_type", "config");
  ExpectProblem(s.Post(runs, {{"scenario", "warp-drive"}}), 422, "unknown_scenario", "scenario");
  ExpectProblem(s.Post(runs, {{"scenario", "mechanism"}, {"config", {{"unit_ms", -1}}}}), 422, "invalid_config",
                "config.unit_ms");
  ExpectProblem(s.Post(runs, {{"scenario", "mechanism"}, {"init_weights", "no-such-run"}}), 422, "unknown_run",
                "init_weights");
  ExpectProblem(Request(s.port, "POST", runs, "{}", {{"Content-Type", "text/plain"}}), 415, "unsupported_media_type");
  ExpectProblem(s.Get(runs + "/no-such-run"), 404, "run_not_found", "id");
  EXPECT_EQ(s.Get(runs + "/..%2F..%2Fetc").status, 404);
  ExpectProblem(s.Get(runs + "/a%2Fb"), 404, "not_found");
  ExpectProblem(s.Post(runs + "/no-such-run/stop"), 404, "run_not_found");
  ExpectProblem(s.Get(runs + "/no-such-run/weights"), 404, "run_not_found");
  ExpectProblem(s.Get("/api/v1/nothing"), 404, "not_found");
  const Response put = Request(s.port, "PUT", runs, "{}");
  ExpectProblem(put, 405, "method_not_allowed");
  EXPECT_EQ(put.Header("allow"), "GET, HEAD, POST");
  ExpectProblem(Request(s.port, "POST", runs, std::string(5000, ' ')), 413, "body_too_large");
  ExpectProblem(Request(s.port, "GET", "/healthz", {}, {{"X-Filler", std::string(4000, 'a')}}), 431,
                "headers_too_large");
  const std::string expect = RawExchange(s.port,
      "POST /api/v1/runs HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\nExpect: 100-continue\r\n"
      "Content-Length: 2\r\nConnection: close\r\n\r\n{}", 5);
  EXPECT_EQ(expect.rfind("HTTP/1.1 100 Continue\r\n", 0), 0u) << expect;
  EXPECT_NE(expect.find("missing_field"), std::string::npos) << expect;
  const std::string garbage = RawExchange(s.port, "NOT HTTP AT ALL\r\n\r\n", 5);
  EXPECT_NE(garbage.find("400"), std::string::npos) << garbage;
  EXPECT_EQ(s.Get(runs).Json(), json::array()) << "nothing was created";
  for (const auto& e : std::filesystem::directory_iterator(s.data_dir))
    EXPECT_EQ(e.path().filename(), ".lock") << "no run folder was left: " << e.path();

  // Too many runs at once: 429, and the first two are untouched.
  const Response a = s.Post(runs, CreateBody(50, 1000));
  const Response b = s.Post(runs, CreateBody(50, 1000));
  ASSERT_EQ(a.status, 201) << a.body;
  ASSERT_EQ(b.status, 201) << b.body;
  ExpectProblem(s.Post(runs, CreateBody(50, 1000)), 429, "too_many_runs");
  EXPECT_EQ(s.Get(runs).Json().size(), 2u);
  EXPECT_EQ(s.Get("/healthz").status, 200) << "the server stays healthy";
}

TEST(Server, BearerTokenGuardsMutations) {
  server::ApiOptions ao;
  ao.token = "s3cret";
  TestServer s(MechanismEngine(), {}, {}, ao);
  const Response no = s.Post("/api/v1/runs", CreateBody(1, 2));
  ExpectProblem(no, 401, "unauthorized", "Authorization");
  EXPECT_EQ(no.Header("www-authenticate"), "Bearer");
  ExpectProblem(Request(s.port, "POST", "/api/v1/runs", CreateBody(1, 2).dump(), {{"Authorization", "Bearer nope"}}),
                401, "unauthorized");
  EXPECT_EQ(Request(s.port, "POST", "/api/v1/runs", CreateBody(1, 2).dump(), {{"Authorization", "Bearer s3cret"}}).status,
            201);
  EXPECT_EQ(s.Get("/api/v1/runs").status, 200) << "reads need no token";
}

TEST(Server, SlowRequestsTimeOut) {
  server::ServerOptions so;
  so.request_timeout_s = 0.5;
  TestServer s(MechanismEngine(), {}, so);
  const auto t0 = std::chrono::steady_clock::now();
  const std::string got = RawExchange(s.port, "GET /healthz HTTP/1.1\r\nHost: x\r\n", 10);  // never finishes
  const double waited = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(waited, 5.0) << "the server closes a connection that does not send its request";
  EXPECT_EQ(got.find("200"), std::string::npos);
  EXPECT_EQ(s.Get("/healthz").status, 200);
}

TEST(Server, RunLifecycleOverRest) {
  TestServer s(MechanismEngine());
  const Response created = s.Post("/api/v1/runs", CreateBody(20, 60));
  ASSERT_EQ(created.status, 201) << created.body;
  const json run = created.Json();
  const std::string id = run["id"];
  EXPECT_EQ(created.Header("location"), "/api/v1/runs/" + id);
  EXPECT_TRUE(run["status"] == "queued" || run["status"] == "running");
  EXPECT_EQ(run["progress"]["units_total"], 60);
  EXPECT_EQ(s.Get("/api/v1/runs").Json()[0]["id"], id);

  // The folder holds the resolved config and its hash before any unit runs.
  const json stored = json::parse(*server::ReadFile(s.data_dir / id / "run.json"));
  EXPECT_EQ(stored["resolved_config"]["unit_ms"], 20.0);
  EXPECT_EQ(stored["config_hash"], server::ConfigHash(stored["resolved_config"]));
  const json got = s.Get("/api/v1/runs/" + id).Json();
  EXPECT_EQ(got["config"], stored["resolved_config"]);
  EXPECT_EQ(got["request"]["budget"], json({{"units", 60}}));

  WaitForStatus(s.port, id, {"running"});
  const Response stop = s.Post("/api/v1/runs/" + id + "/stop");
  EXPECT_EQ(stop.status, 202) << stop.body;
  json stopped = WaitForStatus(s.port, id, {"stopped"});
  const std::int64_t at = stopped["progress"]["units_done"];
  EXPECT_GT(at, 0);
  EXPECT_LT(at, 60);
  EXPECT_EQ(stopped["checkpoint_units"], at);
  ExpectProblem(s.Post("/api/v1/runs/" + id + "/stop"), 409, "run_not_active");

  EXPECT_EQ(s.Post("/api/v1/runs/" + id + "/resume").status, 202);
  const json done = WaitForStatus(s.port, id, {"succeeded"});
  EXPECT_EQ(done["progress"]["units_done"], 60);
  EXPECT_EQ(done["summary"]["units"], 60);
  EXPECT_EQ(done["latest_metrics"]["unit"], 60);
  ExpectProblem(s.Post("/api/v1/runs/" + id + "/stop"), 409, "run_not_active");
  ExpectProblem(s.Post("/api/v1/runs/" + id + "/resume"), 409, "run_not_resumable");

  // Metrics: one row per unit, in order, JSONL and CSV.
  const Response jsonl = s.Get("/api/v1/runs/" + id + "/metrics?format=jsonl");
  EXPECT_EQ(jsonl.Header("content-type"), "application/x-ndjson");
  std::istringstream lines(jsonl.body);
  std::string line;
  int n = 0;
  while (std::getline(lines, line)) EXPECT_EQ(json::parse(line)["unit"], ++n);
  EXPECT_EQ(n, 60);
  const Response csv = s.Get("/api/v1/runs/" + id + "/metrics?format=csv");
  EXPECT_EQ(csv.body.substr(0, csv.body.find('\n')), "unit,loss,reward");
  EXPECT_EQ(std::count(csv.body.begin(), csv.body.end(), '\n'), 61);
  ExpectProblem(s.Get("/api/v1/runs/" + id + "/metrics?format=xml"), 400, "invalid_value", "format");

  // Weights: safetensors and JSON agree.
  const Response st = s.Get("/api/v1/runs/" + id + "/weights?format=safetensors");
  ASSERT_EQ(st.status, 200);
  EXPECT_EQ(st.Header("content-type"), "application/octet-stream");
  const engine::WeightsExport w = engine::ReadSafetensors(st.body);
  ASSERT_EQ(w.tensors.size(), 1u);
  EXPECT_EQ(w.tensors[0].data.back(), 60.f);
  EXPECT_EQ(w.metadata["tau0_ms"], 150.0);
  const json wj = s.Get("/api/v1/runs/" + id + "/weights?format=json").Json();
  EXPECT_EQ(wj["tensors"]["layer0.weight"]["shape"], json({2, 3}));

  const Response ev = s.Post("/api/v1/runs/" + id + "/evaluate", {{"seed", 77}});
  ASSERT_EQ(ev.status, 200) << ev.body;
  EXPECT_EQ(ev.Json()["result"]["seed"], 77);
  ExpectProblem(s.Post("/api/v1/runs/" + id + "/evaluate", {{"seeds", 77}}), 400, "unknown_field", "seeds");

  // A run can start from another's weights; the folder keeps them.
  json from = CreateBody(1, 3);
  from["init_weights"] = id;
  const Response child = s.Post("/api/v1/runs", from);
  ASSERT_EQ(child.status, 201) << child.body;
  const std::string child_id = child.Json()["id"];
  EXPECT_TRUE(std::filesystem::exists(s.data_dir / child_id / "init.safetensors"));
  WaitForStatus(s.port, child_id, {"succeeded"});

  const Response del = Request(s.port, "DELETE", "/api/v1/runs/" + id);
  EXPECT_EQ(del.status, 204);
  ExpectProblem(s.Get("/api/v1/runs/" + id), 404, "run_not_found");
  for (int i = 0; i < 100 && std::filesystem::exists(s.data_dir / id); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  EXPECT_FALSE(std::filesystem::exists(s.data_dir / id));
}

TEST(Server, StreamSendsSnapshotThenMessages) {
  TestServer s(MechanismEngine());
  const std::string id = s.Post("/api/v1/runs", CreateBody(10, 40)).Json()["id"];
  WaitForStatus(s.port, id, {"running"});
  WsClient ws(s.port, "/api/v1/runs/" + id + "/stream");
  const auto snap = ws.Read(5);
  ASSERT_TRUE(snap.has_value());
  EXPECT_EQ((*snap)["type"], "snapshot");
  EXPECT_EQ((*snap)["run"]["id"], id);
  EXPECT_EQ((*snap)["config"]["unit_ms"], 10.0);
  ASSERT_TRUE((*snap)["curve"].is_array());
  std::map<std::string, int> seen;
  std::int64_t last_unit = (*snap)["curve"].empty() ? 0 : (*snap)["curve"].back()["unit"].get<std::int64_t>();
  for (;;) {
    const auto m = ws.Read(10);
    ASSERT_TRUE(m.has_value()) << "stream ended early";
    ++seen[(*m)["type"]];
    if ((*m)["type"] == "metrics") {
      for (const json& row : (*m)["rows"]) {
        EXPECT_EQ(row["unit"], last_unit + 1) << "metric rows arrive in order, none lost";
        last_unit = row["unit"];
      }
    }
    if ((*m)["type"] == "status" && (*m)["run"]["status"] == "succeeded") break;
  }
  EXPECT_EQ(last_unit, 40);
  EXPECT_GT(seen["episode"], 0);
  EXPECT_GT(seen["metrics"], 0);
  EXPECT_LT(seen["metrics"], 40) << "rows are batched";
  EXPECT_THROW(WsClient(s.port, "/api/v1/runs/nope/stream"), std::exception);
  ExpectProblem(s.Get("/api/v1/runs/" + id + "/stream"), 426, "upgrade_required");
}

TEST(Server, ClientThatStopsReadingIsDroppedAndTrainingGoesOn) {
  server::RunManagerOptions ro;
  ro.stream_events_per_s = 1e6;  // let every 64 KiB event through
  ro.stream_event_burst = 1e6;
  server::ServerOptions so;
  // 8 ms and 32 KiB a unit: 4 MB/s, so a reading client may stall for half
  // a second (a loaded CI machine) before it too passes its 2 MiB queue.
  // Under ThreadSanitizer the reading client itself parses JSON several
  // times slower than 4 MB/s and would be dropped too: units of 32 ms there.
#if defined(__SANITIZE_THREAD__)
  const double kUnitMs = 32;
#else
  const double kUnitMs = 8;
#endif
  so.ws_queue_limit_bytes = 2u << 20;
  TestServer s(MechanismEngine(), ro, so);
  const int kUnits = 300;
  const std::string id = s.Post("/api/v1/runs", CreateBody(kUnitMs, kUnits, 32 << 10)).Json()["id"];
  StalledWsClient stalled(s.port, "/api/v1/runs/" + id + "/stream");
  WsClient reader(s.port, "/api/v1/runs/" + id + "/stream");
  std::int64_t peak_queued = 0;
  int read = 0;
  bool dropped = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    peak_queued = std::max<std::int64_t>(peak_queued, s.stats.ws_queued_bytes.load());
    if (s.stats.ws_dropped_total.load() > 0) dropped = true;
    const auto m = reader.Read(5);
    ASSERT_TRUE(m.has_value()) << "the reading client keeps its stream";
    ++read;
    if ((*m)["type"] == "status" && (*m)["run"]["status"] == "succeeded") break;
  }
  dropped = dropped || s.stats.ws_dropped_total.load() > 0;
  EXPECT_TRUE(dropped) << "the stalled client is dropped";
  EXPECT_EQ(s.stats.ws_dropped_total.load(), 1) << "only the stalled one";
  // Each client's queue holds at most its limit plus the message that crossed it.
  EXPECT_LE(peak_queued, 2 * static_cast<std::int64_t>(so.ws_queue_limit_bytes + (40u << 10)));
  const json run = WaitForStatus(s.port, id, {"succeeded"}, 5);
  EXPECT_EQ(run["progress"]["units_done"], kUnits) << "training never waited for the stalled client";
  EXPECT_GT(read, kUnits / 2);
  const std::string prom = s.Get("/metrics").body;
  EXPECT_EQ(PromValue(prom, "spikefly_ws_dropped_clients_total"), 1);
  EXPECT_EQ(PromValue(prom, "spikefly_ws_connections"), 1);
}

TEST(Server, ShutdownCheckpointsAndRestartShowsInterrupted) {
  const auto data = FreshDir("data");
  server::RunManagerOptions ro;
  ro.data_dir = data;
  ro.checkpoint_interval_s = 100;  // only the shutdown checkpoints
  std::string id;
  std::int64_t units_at_shutdown = 0;
  {
    TestServer s(MechanismEngine(), ro);
    id = s.Post("/api/v1/runs", CreateBody(20, 100)).Json()["id"];
    WaitForStatus(s.port, id, {"running"});
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
    const auto t0 = std::chrono::steady_clock::now();
    EXPECT_TRUE(s.manager->Shutdown(std::chrono::seconds(5)));
    EXPECT_LT(std::chrono::steady_clock::now() - t0, std::chrono::seconds(1));
    const json run = s.Get("/api/v1/runs/" + id).Json();
    EXPECT_EQ(run["status"], "interrupted");
    units_at_shutdown = run["progress"]["units_done"];
    EXPECT_EQ(run["checkpoint_units"], units_at_shutdown);
    EXPECT_GT(units_at_shutdown, 0);
  }
  TestServer again(MechanismEngine(), ro);
  json run = again.Get("/api/v1/runs/" + id).Json();
  EXPECT_EQ(run["status"], "interrupted");
  EXPECT_EQ(run["progress"]["units_done"], units_at_shutdown);
  ASSERT_EQ(again.Post("/api/v1/runs/" + id + "/stop").status, 409);
  ASSERT_EQ(again.Post("/api/v1/runs/" + id + "/resume").status, 202);
  run = WaitForStatus(again.port, id, {"succeeded"}, 30);
  EXPECT_EQ(run["summary"]["units"], 100);
  const auto rows = again.manager->Metrics(id);
  ASSERT_EQ(rows.size(), 100u);
  for (std::size_t i = 0; i < rows.size(); ++i) EXPECT_EQ(rows[i]["unit"], static_cast<std::int64_t>(i + 1));
}

TEST(Server, ConnectionsBeyondTheLimitAreClosed) {
  server::ServerOptions so;
  so.max_connections = 2;
  TestServer s(MechanismEngine(), {}, so);
  const std::string id = s.Post("/api/v1/runs", CreateBody(5, 400)).Json()["id"];
  // The POST's connection closes asynchronously; let it go before counting.
  for (int i = 0; i < 500 && s.stats.http_connections.load() > 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  auto a = std::make_unique<WsClient>(s.port, "/api/v1/runs/" + id + "/stream");
  WsClient b(s.port, "/api/v1/runs/" + id + "/stream");
  EXPECT_EQ(s.Get("/healthz").status, 0) << "a third connection is closed at once";
  a.reset();
  bool ok = false;
  for (int i = 0; i < 100 && !ok; ++i) {
    ok = s.Get("/healthz").status == 200;
    if (!ok) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  EXPECT_TRUE(ok) << "a freed slot is usable again";
}

}  // namespace
}  // namespace spikefly::testing
