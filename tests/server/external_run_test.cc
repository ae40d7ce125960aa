// A run written by another process (`spikefly train/sweep --out` into the
// data directory) is picked up by the server, followed from its
// metrics.jsonl and status.json, marked external and not stoppable; the
// server never writes its files.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <thread>

#include <gtest/gtest.h>
#include <unistd.h>

#include "server/engine/trainer.h"
#include "server/runs/run_manager.h"

namespace spikefly::server {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

json WriterStatus(const char* status, std::int64_t units, pid_t pid) {
  char host[256] = {0};
  gethostname(host, sizeof host - 1);
  return {{"status", status},        {"units_done", units}, {"units_total", 3}, {"checkpoint_units", -1},
          {"error", ""},             {"summary", std::string(status) == "succeeded" ? json{{"x", 1}} : json(nullptr)},
          {"updated_at", "now"},     {"writer", {{"program", "spikefly train"}, {"host", host}, {"pid", pid}}}};
}

void AppendRow(const fs::path& run, std::int64_t unit) {
  std::ofstream(run / "metrics.jsonl", std::ios::app) << json{{"unit", unit}, {"sigma_v", 0.1 * unit}}.dump() << "\n";
}

template <class Pred>
bool WaitFor(Pred pred) {
  for (int i = 0; i < 400; ++i) {
    if (pred()) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return false;
}

TEST(ExternalRunTest, IsFollowedMarkedAndLeftToItsWriter) {
  const fs::path data = fs::temp_directory_path() / ("spikefly_external_" + std::to_string(::getpid()));
  fs::remove_all(data);
  RunManagerOptions options;
  options.data_dir = data;
  options.follow_interval_s = 0.02;
  RunManager manager(options, {engine::Scenarios, [](const std::string& s, std::uint64_t seed, const json& c,
                                                      const json& b, const engine::WeightsExport* w) {
                                 return engine::MakeTrainer(s, seed, c, b, w);
                               }});
  // Another process creates a run folder while the server runs.
  RunStore writer(data, RunStore::Lock::kNone);
  RunRecord r;
  r.id = "elsewhere";
  r.scenario = "gridworld";
  r.seed = 1;
  writer.Create(r, nullptr);
  AppendRow(data / r.id, 1);
  writer.WriteStatus(r.id, WriterStatus("running", 1, ::getpid()));
  ASSERT_TRUE(WaitFor([&] {
    for (const RunView& v : manager.List())
      if (v.id == "elsewhere") return true;
    return false;
  }));
  RunView v = manager.Get("elsewhere").view;
  EXPECT_TRUE(v.external);
  EXPECT_EQ(v.status, RunStatus::kRunning);
  EXPECT_EQ(v.units_done, 1);
  EXPECT_THROW(manager.Stop("elsewhere"), RunError);

  // It goes on: new rows, then it finishes; the server follows.
  AppendRow(data / r.id, 2);
  AppendRow(data / r.id, 3);
  ASSERT_TRUE(WaitFor([&] { return manager.Get("elsewhere").view.units_done == 3; }));
  EXPECT_EQ(manager.Metrics("elsewhere").size(), 3u);
  const json finished = WriterStatus("succeeded", 3, ::getpid());
  writer.WriteStatus(r.id, finished);
  ASSERT_TRUE(WaitFor([&] { return manager.Get("elsewhere").view.status == RunStatus::kSucceeded; }));
  v = manager.Get("elsewhere").view;
  EXPECT_TRUE(v.external);
  EXPECT_EQ(v.summary, (json{{"x", 1}}));
  // The server wrote nothing into the writer's folder.
  EXPECT_EQ(json::parse(*ReadFile(data / r.id / "status.json")), finished);

  // A writer that died (a pid that does not exist here) leaves an interrupted run.
  RunRecord dead = r;
  dead.id = "orphan";
  writer.Create(dead, nullptr);
  writer.WriteStatus(dead.id, WriterStatus("running", 0, 0x7ffffff0));
  ASSERT_TRUE(WaitFor([&] {
    try {
      return manager.Get("orphan").view.status == RunStatus::kInterrupted;
    } catch (const RunError&) {
      return false;
    }
  }));
  EXPECT_NE(manager.Get("orphan").view.error.find("is gone"), std::string::npos);
  manager.Shutdown(std::chrono::seconds(5));
  fs::remove_all(data);
}

// The follower looks for folders it does not know; a run this server is
// creating (folder written, not yet registered) or deleting (unregistered,
// not yet a tombstone) is not someone else's: it used to be loaded as an
// external or interrupted run (a deleted run came back in the list, a new
// one trained unlisted).
TEST(ExternalRunTest, RunsCreatedAndDeletedHereAreNeverFollowed) {
  const fs::path data = fs::temp_directory_path() / ("spikefly_external_race_" + std::to_string(::getpid()));
  fs::remove_all(data);
  RunManagerOptions options;
  options.data_dir = data;
  options.follow_interval_s = 0.0;  // the follower scans without pause
  RunManager manager(options, {engine::Scenarios, [](const std::string& s, std::uint64_t seed, const json& c,
                                                      const json& b, const engine::WeightsExport* w) {
                                 return engine::MakeTrainer(s, seed, c, b, w);
                               }});
  for (int i = 0; i < 30; ++i) {
    const RunView created = manager.Create({"gridworld", static_cast<std::uint64_t>(i), json::object(),
                                            {{"iterations", 100000}}, "", ""});
    const RunView v = manager.Get(created.id).view;
    EXPECT_FALSE(v.external) << i;
    EXPECT_TRUE(v.status == RunStatus::kQueued || v.status == RunStatus::kRunning) << i << " " << ToString(v.status);
    manager.Delete(created.id);
    EXPECT_THROW(manager.Get(created.id), RunError) << i;
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_TRUE(manager.List().empty());
  manager.Shutdown(std::chrono::seconds(10));
  fs::remove_all(data);
}

}  // namespace
}  // namespace spikefly::server
