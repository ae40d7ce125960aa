#include "server/runs/run_store.h"
#include "server/runs/utc_time.h"

#include <fstream>

#include <gtest/gtest.h>

#include "tests/server/test_server.h"

namespace spikefly::server {
namespace {

TEST(RunStore, CheckpointsAreAtomicAndVerified) {
  RunStore store(testing::FreshDir("store"));
  RunRecord r;
  r.id = "run-1";
  r.scenario = "gridworld";
  r.resolved_config = {{"b", 1}, {"a", 2}};
  r.config_hash = ConfigHash(r.resolved_config);
  store.Create(r, nullptr);
  EXPECT_FALSE(store.ReadCheckpoint("run-1").has_value());
  store.WriteCheckpoint("run-1", {7, std::string("state\0bytes", 11)});
  const auto c = store.ReadCheckpoint("run-1");
  ASSERT_TRUE(c.has_value());
  EXPECT_EQ(c->units_done, 7);
  EXPECT_EQ(c->bytes, std::string("state\0bytes", 11));
  EXPECT_FALSE(std::filesystem::exists(store.RunDir("run-1") / "checkpoint.bin.tmp"));
  // A flipped byte is detected, not loaded.
  auto raw = *ReadFile(store.RunDir("run-1") / "checkpoint.bin");
  raw.back() ^= 1;
  WriteFileAtomic(store.RunDir("run-1") / "checkpoint.bin", raw);
  EXPECT_THROW(store.ReadCheckpoint("run-1"), std::runtime_error);
}

TEST(RunStore, MetricsSkipATornLineAndTruncateToTheCheckpoint) {
  RunStore store(testing::FreshDir("store"));
  RunRecord r;
  r.id = "r";
  r.scenario = "s";
  store.Create(r, nullptr);
  {
    MetricsLog log(store.RunDir("r") / "metrics.jsonl");
    for (int u = 1; u <= 5; ++u) log.Append({{"unit", u}, {"x", u * 0.5}});
  }
  {
    std::ofstream torn(store.RunDir("r") / "metrics.jsonl", std::ios::app);
    torn << "{\"unit\": 6, \"x\"";  // a crash in the middle of a line
  }
  EXPECT_EQ(store.ReadMetrics("r").size(), 5u);
  EXPECT_EQ(store.ReadMetrics("r", 3).size(), 3u);
  store.TruncateMetrics("r", 4);
  const auto rows = store.ReadMetrics("r");
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows.back()["unit"], 4);
}

TEST(RunStore, LoadAllFindsRunsAndSkipsJunk) {
  RunStore store(testing::FreshDir("store"));
  RunRecord r;
  r.id = "a";
  r.scenario = "s";
  r.seed = 9;
  r.config = {{"x", 1}};
  store.Create(r, nullptr);
  store.WriteStatus("a", {{"status", "running"}, {"units_total", 10}});
  std::filesystem::create_directories(store.dir() / "not-a-run");
  std::filesystem::create_directories(store.dir() / "broken");
  std::ofstream(store.dir() / "broken" / "run.json") << "{nope";
  const auto runs = store.LoadAll();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].record.seed, 9u);
  EXPECT_EQ(runs[0].record.config, nlohmann::json({{"x", 1}}));
  EXPECT_EQ(runs[0].status["status"], "running");
}

TEST(RunStore, ConfigHashIgnoresKeyOrder) {
  EXPECT_EQ(ConfigHash(nlohmann::json::parse(R"({"a":1,"b":[1,2]})")),
            ConfigHash(nlohmann::json::parse(R"({"b":[1,2],"a":1})")));
  EXPECT_NE(ConfigHash({{"a", 1}}), ConfigHash({{"a", 2}}));
}

// run.json's created_at and the run ids' stamp (the CLI writes the same).
TEST(UtcTime, IsoAndStampOfOneInstant) {
  EXPECT_EQ(UtcIso(0), "1970-01-01T00:00:00Z");
  EXPECT_EQ(UtcIso(1797282000), "2026-12-14T21:00:00Z");
  EXPECT_EQ(UtcStamp(1797282000), "20261214-210000");
  EXPECT_EQ(NowIso().size(), 20u);
}

}  // namespace
}  // namespace spikefly::server
