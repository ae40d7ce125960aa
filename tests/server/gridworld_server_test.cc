// The server driving the real gridworld trainer over real sockets: a run
// watched over WebSocket to its end, its weights exported in both formats, a
// new run started from them and evaluated, the engine's config validation
// surfacing as 422 with the field, two runs at once, and the same weights
// whatever the number of workers.
#include <thread>

#include <gtest/gtest.h>

#include "server/engine/safetensors.h"
#include "server/engine/trainer.h"
#include "tests/server/http_client.h"
#include "tests/server/test_server.h"

namespace spikefly::testing {
namespace {

using nlohmann::json;

server::EngineHooks RealEngine() { return {&engine::Scenarios, &engine::MakeTrainer}; }

json Gridworld(std::uint64_t seed, std::int64_t iterations) {
  return {{"scenario", "gridworld"}, {"seed", seed}, {"budget", {{"iterations", iterations}}}};
}

void ExpectField(const Response& r, int status, const std::string& code, const std::string& field) {
  EXPECT_EQ(r.status, status) << r.body;
  EXPECT_EQ(r.Header("content-type"), "application/problem+json");
  EXPECT_EQ(r.Json().value("code", ""), code) << r.body;
  EXPECT_EQ(r.Json().value("field", ""), field) << r.body;
}

TEST(GridworldServer, ScenariosCarryTheFullDefaultConfig) {
  TestServer s(RealEngine());
  const json g = s.Get("/api/v1/scenarios/gridworld").Json();
  EXPECT_EQ(g["default_config"]["lif"]["tau0_ms"], 150.0);
  EXPECT_EQ(g["default_config"]["agent"]["gamma"], 0.9);
  EXPECT_TRUE(g["default_budget"].contains("iterations"));
}

TEST(GridworldServer, BadConfigIs422NamingTheFieldAndCreatesNothing) {
  TestServer s(RealEngine());
  const std::string runs = "/api/v1/runs";
  json b = Gridworld(1, 10);
  b["config"] = {{"lif", {{"tau0_ms", "abc"}}}};
  ExpectField(s.Post(runs, b), 422, "invalid_config", "config.lif.tau0_ms");
  b["config"] = {{"lif", {{"tau0_ms", 10}}}};  // kernel rising period shorter than the interspike interval
  const Response isi = s.Post(runs, b);
  ExpectField(isi, 422, "invalid_config", "config.lif.tau0_ms");
  EXPECT_NE(isi.Json()["detail"].get<std::string>().find("22"), std::string::npos) << "names both numbers";
  b["config"] = {{"lif", {{"nonsense", 1}}}};
  ExpectField(s.Post(runs, b), 422, "invalid_config", "config.lif.nonsense");
  b["config"] = {{"agent", {{"gamma", 2}}}};
  ExpectField(s.Post(runs, b), 422, "invalid_config", "config.agent.gamma");
  b["config"] = {{"weird", 1}};
  ExpectField(s.Post(runs, b), 422, "invalid_config", "config.weird");
  ExpectField(s.Post(runs, Gridworld(1, -1)), 422, "invalid_config", "budget.iterations");
  ExpectField(s.Post(runs, {{"scenario", "gridworld"}, {"budget", {{"episodes", 3}}}}), 422, "invalid_config",
              "budget.episodes");
  ExpectField(s.Post(runs, {{"scenario", "no_such_scenario"}}), 422, "unknown_scenario", "scenario");
  // The Bullet scenarios check their configs the same way.
  ExpectField(s.Post(runs, {{"scenario", "ball"}, {"config", {{"snn", {{"n_hidden", 0}}}}}}), 422, "invalid_config",
              "config.snn.n_hidden");
  ExpectField(s.Post(runs, {{"scenario", "ball"}, {"budget", {{"iterations", 3}}}}), 422, "invalid_config",
              "budget.iterations");
  ExpectField(s.Post(runs, {{"scenario", "window"}, {"config", {{"placements", 0}}}}), 422, "invalid_config",
              "config.placements");
  EXPECT_EQ(s.Get(runs).Json(), json::array());
  EXPECT_EQ(s.Get("/healthz").status, 200);
}

TEST(GridworldServer, WatchToTheEndExportAndStartFromTheWeights) {
  TestServer s(RealEngine());
  const Response created = s.Post("/api/v1/runs", Gridworld(11, 1500));
  ASSERT_EQ(created.status, 201) << created.body;
  const std::string id = created.Json()["id"];
  WsClient ws(s.port, "/api/v1/runs/" + id + "/stream");
  const auto snap = ws.Read(10);
  ASSERT_TRUE(snap.has_value());
  ASSERT_EQ((*snap)["type"], "snapshot");
  EXPECT_EQ((*snap)["config"]["lif"]["tau0_ms"], 150.0);
  std::map<std::string, int> seen;
  std::int64_t last_unit = 0;
  json raster;
  for (;;) {
    const auto m = ws.Read(20);
    ASSERT_TRUE(m.has_value()) << "stream ended before the run";
    const std::string type = (*m)["type"];
    ++seen[type];
    if (type == "raster") raster = (*m)["data"];
    if (type == "metrics") last_unit = (*m)["rows"].back()["unit"];
    if (type == "status" && (*m)["run"]["status"] == "succeeded") break;
  }
  EXPECT_GT(seen["iteration"], 0);
  EXPECT_GT(seen["value_map"], 0);
  ASSERT_GT(seen["raster"], 0);
  ASSERT_FALSE(raster["spikes"].empty());
  EXPECT_EQ(raster["spikes"][0].size(), 3u) << "(layer, neuron, time)";
  EXPECT_LT(seen["iteration"], 1500) << "rate-limited";
  EXPECT_EQ(last_unit, 1500) << "every metrics row is streamed";

  // safetensors, checked byte by byte against the format.
  const Response st = s.Get("/api/v1/runs/" + id + "/weights?format=safetensors");
  ASSERT_EQ(st.status, 200);
  ASSERT_GE(st.body.size(), 8u);
  std::uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= std::uint64_t{static_cast<unsigned char>(st.body[i])} << (8 * i);
  const json header = json::parse(st.body.substr(8, n));
  std::size_t tensors = 0, data_bytes = 0;
  for (const auto& [name, t] : header.items()) {
    if (name == "__metadata__") continue;
    ++tensors;
    EXPECT_EQ(t["dtype"], "F32");
    std::size_t elems = 1;
    for (const auto& d : t["shape"]) elems *= d.get<std::size_t>();
    EXPECT_EQ(t["data_offsets"][1].get<std::size_t>() - t["data_offsets"][0].get<std::size_t>(), 4 * elems);
    data_bytes = std::max(data_bytes, t["data_offsets"][1].get<std::size_t>());
  }
  EXPECT_GE(tensors, 1u);
  EXPECT_EQ(st.body.size(), 8 + n + data_bytes);
  const json meta = header["__metadata__"];
  for (const auto& [k, v] : meta.items()) EXPECT_TRUE(v.is_string()) << k;
  const json lif = json::parse(meta["lif"].get<std::string>());
  for (const char* k : {"tau0_ms", "theta", "v_reset", "tau_r_ms", "i_dc", "window_ms", "tau_v_ms", "dt_ms"})
    EXPECT_TRUE(lif.contains(k)) << "timing semantics next to the weights: " << k;
  const engine::WeightsExport w = engine::ReadSafetensors(st.body);
  const json wj = s.Get("/api/v1/runs/" + id + "/weights?format=json").Json();
  ASSERT_TRUE(wj["tensors"].contains(w.tensors[0].name));
  const std::vector<float> from_json = wj["tensors"][w.tensors[0].name]["data"].get<std::vector<float>>();
  EXPECT_EQ(from_json, w.tensors[0].data);

  // A new run from those weights (no training) evaluates exactly like its parent.
  json child = Gridworld(11, 0);
  child["init_weights"] = id;
  const Response c = s.Post("/api/v1/runs", child);
  ASSERT_EQ(c.status, 201) << c.body;
  const std::string child_id = c.Json()["id"];
  WaitForStatus(s.port, child_id, {"succeeded"});
  EXPECT_EQ(engine::ReadSafetensors(s.Get("/api/v1/runs/" + child_id + "/weights").body).tensors[0].data,
            w.tensors[0].data);
  const Response ev_parent = s.Post("/api/v1/runs/" + id + "/evaluate");
  const Response ev_child = s.Post("/api/v1/runs/" + child_id + "/evaluate");
  ASSERT_EQ(ev_child.status, 200) << ev_child.body;
  const json rc = ev_child.Json()["result"];
  const json rp = ev_parent.Json()["result"];
  for (const char* k : {"sigma_v", "sigma_v_paper", "latency_final", "optimal_states"}) {
    ASSERT_TRUE(rc.contains(k)) << k;
    EXPECT_EQ(rc[k], rp[k]) << k;
  }
}

// Both runs' weights, trained side by side with `workers` training threads.
std::pair<std::string, std::string> TrainPair(int workers) {
  server::RunManagerOptions ro;
  ro.workers = workers;
  TestServer s(RealEngine(), ro);
  const std::string a = s.Post("/api/v1/runs", Gridworld(21, 600)).Json()["id"];
  const std::string b = s.Post("/api/v1/runs", Gridworld(22, 600)).Json()["id"];
  bool together = false;
  for (int i = 0; i < 2000 && !together; ++i) {
    const json list = s.Get("/api/v1/runs").Json();
    together = list.size() == 2 && list[0]["status"] == "running" && list[1]["status"] == "running";
    if (list[0]["status"] == "succeeded" || list[1]["status"] == "succeeded") break;
  }
  EXPECT_TRUE(together) << "two runs train at once (" << workers << " workers)";
  WaitForStatus(s.port, a, {"succeeded"});
  WaitForStatus(s.port, b, {"succeeded"});
  return {s.Get("/api/v1/runs/" + a + "/weights").body, s.Get("/api/v1/runs/" + b + "/weights").body};
}

TEST(GridworldServer, TwoRunsAtOnceAndTheSameWeightsWithOneOrTwoWorkers) {
  const auto one = TrainPair(1);
  const auto two = TrainPair(2);
  ASSERT_FALSE(one.first.empty());
  EXPECT_EQ(one.first, two.first) << "seed 21: identical safetensors";
  EXPECT_EQ(one.second, two.second) << "seed 22: identical safetensors";
  EXPECT_NE(one.first, one.second);
}

// A window run starts from a gridworld run's weights over REST (init_weights):
// the flight agent's 25 cell columns are the gridworld actor's (critic and
// moves); a window run
// started from that window run (no flight training) has its weights and
// evaluates alike; an actor trained for another destination is refused
// naming init_weights.
TEST(GridworldServer, WindowRunsStartFromGridworldOrWindowWeights) {
  TestServer s(RealEngine());
  const std::string runs = "/api/v1/runs";
  json grid = Gridworld(11, 300);
  grid["config"] = {{"gridworld", {{"dest_row", 2}, {"dest_col", 2}}}};
  const std::string gid = s.Post(runs, grid).Json()["id"];
  WaitForStatus(s.port, gid, {"succeeded"});
  const engine::WeightsExport g = engine::ReadSafetensors(s.Get(runs + "/" + gid + "/weights").body);

  const json window = {{"scenario", "window"},
                       {"seed", 3},
                       {"config", {{"training", {{"input_code", 2}, {"threads", 1}}}, {"placements", 4},
                                   {"scenario", {{"clean", true}}}}},
                       {"budget", {{"episodes", 0}}},
                       {"init_weights", gid}};
  const Response created = s.Post(runs, window);
  ASSERT_EQ(created.status, 201) << created.body;
  const std::string wid = created.Json()["id"];
  WaitForStatus(s.port, wid, {"succeeded"});
  const engine::WeightsExport w = engine::ReadSafetensors(s.Get(runs + "/" + wid + "/weights").body);
  ASSERT_EQ(w.metadata["scenario"], "window");
  ASSERT_EQ(g.tensors[0].shape, (std::vector<std::int64_t>{14, 25}));
  // 10 critic + 4 moves + 4 diagonal moves + "look again" over 25 cells + "not found".
  ASSERT_EQ(w.tensors[0].shape, (std::vector<std::int64_t>{19, 26}));
  for (int r = 0; r < 14; ++r)
    for (int c = 0; c < 25; ++c)
      ASSERT_EQ(w.tensors[0].data[static_cast<std::size_t>(r * 26 + c)],
                g.tensors[0].data[static_cast<std::size_t>(r * 25 + c)])
          << "row " << r << ", cell " << c;

  json again = window;
  again["init_weights"] = wid;
  const std::string cid = s.Post(runs, again).Json()["id"];
  WaitForStatus(s.port, cid, {"succeeded"});
  EXPECT_EQ(engine::ReadSafetensors(s.Get(runs + "/" + cid + "/weights").body).tensors[0].data, w.tensors[0].data);
  const json ep = s.Post(runs + "/" + wid + "/evaluate", {{"seed", 5}}).Json()["result"];
  const json ec = s.Post(runs + "/" + cid + "/evaluate", {{"seed", 5}}).Json()["result"];
  for (const char* k : {"success_rate", "moves_ratio", "mean_moves"}) EXPECT_EQ(ep[k], ec[k]) << k;

  json corner = Gridworld(12, 50);
  corner["config"] = {{"gridworld", {{"dest_row", 0}, {"dest_col", 0}}}};
  const std::string kid = s.Post(runs, corner).Json()["id"];
  WaitForStatus(s.port, kid, {"succeeded"});
  json bad = window;
  bad["init_weights"] = kid;
  ExpectField(s.Post(runs, bad), 422, "invalid_config", "init_weights");
}

}  // namespace
}  // namespace spikefly::testing
