// Sweeps, the bulk export and episode records over real sockets with the
// real gridworld trainer: a 2x2 sweep from a request (its runs, table,
// sweep.csv, deletion), a sweep larger than the active-run limit queues,
// a bad grid value is 422 naming the field and creates nothing, a sweep
// written into the data directory is listed, and the streamed CSV/JSONL
// export carries every row of every run (checked against each run's own).
#include <fstream>
#include <set>
#include <thread>

#include <gtest/gtest.h>

#include "server/engine/sweep.h"
#include "server/engine/trainer.h"
#include "server/http/metrics_export.h"
#include "server/runs/run_store.h"
#include "tests/server/http_client.h"
#include "tests/server/test_server.h"

namespace spikefly::testing {
namespace {

using nlohmann::json;

server::EngineHooks RealEngine() { return {&engine::Scenarios, &engine::MakeTrainer}; }

json SweepRequest(std::int64_t iterations) {
  return {{"scenario", "gridworld"}, {"seeds", {1, 2}}, {"grid", {{"agent.gamma", {0.8, 0.9}}}},
          {"budget", {{"iterations", iterations}}}};
}

json WaitSweep(const TestServer& s, const std::string& id, double timeout_s = 60) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  json sw;
  while (std::chrono::steady_clock::now() < deadline) {
    sw = s.Get("/api/v1/sweeps/" + id).Json();
    if (sw.value("status", "") != "running") return sw;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  ADD_FAILURE() << "sweep " << id << " did not end: " << sw.dump();
  return sw;
}

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::size_t start = 0;
  while (start < text.size()) {
    const std::size_t end = text.find('\n', start);
    out.push_back(text.substr(start, end - start));
    if (end == std::string::npos) break;
    start = end + 1;
  }
  return out;
}

TEST(SweepServer, TwoByTwoSweepRunsTabulatesAndDeletes) {
  TestServer s(RealEngine());
  const Response created = s.Post("/api/v1/sweeps", SweepRequest(30));
  ASSERT_EQ(created.status, 201) << created.body;
  const json c = created.Json();
  const std::string id = c["id"];
  EXPECT_EQ(created.Header("location"), "/api/v1/sweeps/" + id);
  ASSERT_EQ(c["runs"].size(), 4u);
  EXPECT_EQ(c["points"], 4);
  // Runs are ordinary runs that name their sweep; first axis slowest, seeds innermost.
  const json r0 = s.Get("/api/v1/runs/" + c["runs"][0].get<std::string>()).Json();
  EXPECT_EQ(r0["sweep"], id);
  EXPECT_EQ(r0["seed"], 1);
  EXPECT_EQ(r0["request"]["config"]["agent"]["gamma"], 0.8);
  EXPECT_EQ(s.Get("/api/v1/runs/" + c["runs"][3].get<std::string>()).Json()["request"]["config"]["agent"]["gamma"], 0.9);

  const json sw = WaitSweep(s, id);
  EXPECT_EQ(sw["status"], "succeeded");
  ASSERT_EQ(sw["table"].size(), 4u);
  std::set<std::pair<double, int>> points;
  for (const json& row : sw["table"]) {
    EXPECT_EQ(row["status"], "succeeded");
    EXPECT_TRUE(row["summary"].contains("optimal_mass")) << row.dump();
    points.insert({row["point"]["agent.gamma"].get<double>(), row["seed"].get<int>()});
  }
  EXPECT_EQ(points.size(), 4u);
  const json list = s.Get("/api/v1/sweeps").Json();
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0]["id"], id);
  // sweep.csv once every run has ended.
  const auto csv_path = s.manager->options().data_dir / "sweeps" / id / "sweep.csv";
  for (int i = 0; i < 100 && !std::filesystem::exists(csv_path); ++i) std::this_thread::sleep_for(std::chrono::milliseconds(50));
  const auto csv = server::ReadFile(csv_path);
  ASSERT_TRUE(csv.has_value());
  EXPECT_EQ(Lines(*csv).size(), 5u) << *csv;
  EXPECT_EQ(csv->rfind("agent.gamma,seed,run,", 0), 0u) << *csv;

  const Response del = Request(s.port, "DELETE", "/api/v1/sweeps/" + id);
  EXPECT_EQ(del.status, 204) << del.body;
  EXPECT_EQ(s.Get("/api/v1/sweeps/" + id).status, 404);
  EXPECT_EQ(s.Get("/api/v1/runs/" + c["runs"][0].get<std::string>()).status, 404);
  EXPECT_FALSE(std::filesystem::exists(csv_path));
}

TEST(SweepServer, BadPointIs422NamingTheFieldAndCreatesNothing) {
  TestServer s(RealEngine());
  json b = SweepRequest(10);
  b["grid"] = {{"agent.gamma", {0.9, 2.0}}};
  const Response r = s.Post("/api/v1/sweeps", b);
  EXPECT_EQ(r.status, 422) << r.body;
  EXPECT_EQ(r.Json()["code"], "invalid_sweep");
  EXPECT_EQ(r.Json()["field"], "grid.agent.gamma");
  b = SweepRequest(10);
  b["seeds"] = json::array();
  EXPECT_EQ(s.Post("/api/v1/sweeps", b).Json()["field"], "seeds");
  EXPECT_EQ(s.Get("/api/v1/sweeps").Json().size(), 0u);
  EXPECT_EQ(s.Get("/api/v1/runs").Json().size(), 0u);
  EXPECT_FALSE(std::filesystem::exists(s.manager->options().data_dir / "sweeps") &&
               !std::filesystem::is_empty(s.manager->options().data_dir / "sweeps"));
}

TEST(SweepServer, MoreRunsThanTheActiveLimitQueue) {
  server::RunManagerOptions o;
  o.max_active_runs = 2;
  TestServer s(RealEngine(), o);
  const Response created = s.Post("/api/v1/sweeps", SweepRequest(200));
  ASSERT_EQ(created.status, 201) << created.body;
  EXPECT_EQ(created.Json()["runs"].size(), 2u) << "the limit allows two now";
  EXPECT_EQ(created.Json()["points"], 4);
  const json sw = WaitSweep(s, created.Json()["id"], 90);
  EXPECT_EQ(sw["runs"].size(), 4u);
  EXPECT_EQ(sw["status"], "succeeded");
}

TEST(SweepServer, SweepsWrittenIntoTheDataDirectoryAreListed) {
  const auto data = FreshDir("data");
  engine::SweepSpec spec = engine::SweepSpecFromJson(SweepRequest(5));
  std::filesystem::create_directories(data / "sweeps" / "cli-sweep");
  std::ofstream(data / "sweeps" / "cli-sweep" / "sweep.json")
      << engine::SweepRecordJson("cli-sweep", spec, {}, "2026-01-01T00:00:00Z").dump();
  server::RunManagerOptions o;
  o.data_dir = data;
  TestServer s(RealEngine(), o);
  const json list = s.Get("/api/v1/sweeps").Json();
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0]["id"], "cli-sweep");
  EXPECT_EQ(s.Get("/api/v1/sweeps/cli-sweep").Json()["table"].size(), 4u);
}

TEST(BulkExport, StreamsEveryRowOfEveryRun) {
  TestServer s(RealEngine());
  std::vector<std::string> ids;
  for (const int n : {30, 45}) {
    const Response r = s.Post("/api/v1/runs", {{"scenario", "gridworld"}, {"seed", n}, {"budget", {{"iterations", n}}}});
    ASSERT_EQ(r.status, 201) << r.body;
    ids.push_back(r.Json()["id"]);
  }
  for (const auto& id : ids) WaitForStatus(s.port, id, {"succeeded"});
  const Response csv = s.Get("/api/v1/runs/metrics?ids=" + ids[0] + "," + ids[1] + "&format=csv");
  ASSERT_EQ(csv.status, 200) << csv.body;
  EXPECT_EQ(csv.Header("transfer-encoding"), "chunked");
  auto lines = Lines(csv.body);
  ASSERT_EQ(lines.size(), 1u + 30 + 45);
  EXPECT_EQ(lines[0].rfind("run,unit,", 0), 0u) << lines[0];
  EXPECT_EQ(lines[1].rfind(ids[0] + ",1,", 0), 0u) << lines[1];  // gridworld units count from 1
  EXPECT_EQ(lines[31].rfind(ids[1] + ",1,", 0), 0u) << lines[31];
  // Each run's rows as its own CSV has them (same columns after `run`).
  const auto own = Lines(s.Get("/api/v1/runs/" + ids[1] + "/metrics?format=csv").body);
  EXPECT_EQ(lines[0], "run," + own[0]);
  EXPECT_EQ(lines[75], ids[1] + "," + own[45]);

  const Response jl = s.Get("/api/v1/runs/metrics?ids=" + ids[1] + "&format=jsonl");
  lines = Lines(jl.body);
  ASSERT_EQ(lines.size(), 45u);
  EXPECT_EQ(json::parse(lines[44])["run"], ids[1]);
  EXPECT_EQ(json::parse(lines[44])["unit"], 45);

  const Response missing = s.Get("/api/v1/runs/metrics?ids=" + ids[0] + ",nope");
  EXPECT_EQ(missing.status, 404);
  EXPECT_EQ(missing.Json()["field"], "ids");
  EXPECT_EQ(s.Get("/api/v1/runs/metrics").Json()["field"], "ids");
  EXPECT_EQ(s.Get("/api/v1/runs/metrics?ids=" + ids[0] + "&format=xml").Json()["field"], "format");
  // A gridworld run records no episodes.
  EXPECT_EQ(s.Get("/api/v1/runs/" + ids[0] + "/episodes").Json(), json::array());
  EXPECT_EQ(s.Get("/api/v1/runs/" + ids[0] + "/episodes/0").Json()["code"], "episode_not_found");
}

TEST(BulkExport, ChunksSkipATornLineAndRespectTheUnitLimit) {
  const auto dir = FreshDir("export");
  {
    std::ofstream a(dir / "a.jsonl");
    for (int u = 0; u < 100; ++u) a << json{{"unit", u}, {"x", u * 0.5}, {"name", "a,\"b\""}}.dump() << "\n";
    a << R"({"unit":100,"x":)";  // a row being written
    std::ofstream b(dir / "b.jsonl");
    for (int u = 0; u < 10; ++u) b << json{{"unit", u}, {"y", u}}.dump() << "\n";
  }
  auto src = server::MetricsExport({{"a", dir / "a.jsonl", -1}, {"b", dir / "b.jsonl", 4}}, true, 200);
  std::string all;
  int chunks = 0;
  for (std::string chunk = src->Next(); !chunk.empty(); chunk = src->Next()) {
    EXPECT_LE(chunk.size(), 200u + 100u);
    all += chunk;
    ++chunks;
  }
  EXPECT_GE(chunks, 10);
  const auto lines = Lines(all);
  ASSERT_EQ(lines.size(), 1u + 100 + 4);
  EXPECT_EQ(lines[0], "run,unit,name,x,y");
  EXPECT_EQ(lines[1], "a,0,\"a,\"\"b\"\"\",0,");
  EXPECT_EQ(lines[104], "b,3,,,3");
}

}  // namespace
}  // namespace spikefly::testing
