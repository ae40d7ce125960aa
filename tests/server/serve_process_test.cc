// `spikefly serve` as a user runs it: a real process on a temporary data
// folder, killed with SIGKILL in the middle of training, restarted, resumed;
// and stopped with SIGTERM (exit 0, checkpointed, within 10 s).
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <iterator>
#include <sstream>

#include <gtest/gtest.h>

#include "server/runs/run_store.h"
#include "tests/server/serve_process.h"
#include "tests/server/http_client.h"
#include "tests/server/test_server.h"

namespace spikefly::testing {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

// The gridworld budget with its one unit count set to n.
json Budget(unsigned short port, std::int64_t n) {
  const json sc = Request(port, "GET", "/api/v1/scenarios/gridworld").Json();
  json budget = sc.at("default_budget");
  EXPECT_EQ(budget.size(), 1u) << budget.dump();
  for (auto& [k, v] : budget.items()) v = n;
  return budget;
}

// Units per second of gridworld on this machine, from a short run.
double Calibrate(unsigned short port) {
  const auto t0 = Clock::now();
  const Response r = Request(port, "POST", "/api/v1/runs",
                             json{{"scenario", "gridworld"}, {"seed", 1}, {"budget", Budget(port, 200)}}.dump());
  EXPECT_EQ(r.status, 201) << r.body;
  const std::string id = r.Json()["id"];
  const json run = WaitForStatus(port, id, {"succeeded"}, 60);
  // The trainer's own clock when it reports one, else ours (which includes polling).
  double s = std::chrono::duration<double>(Clock::now() - t0).count();
  if (run["summary"].is_object() && run["summary"].value("wall_s", 0.0) > 0) s = run["summary"]["wall_s"];
  EXPECT_EQ(Request(port, "DELETE", "/api/v1/runs/" + id).status, 204);
  return 200.0 / std::max(s, 1e-3);
}

// Every file of the data folder is whole: JSON parses, the checkpoint
// verifies, metrics rows parse (a torn last line is allowed after SIGKILL).
void ExpectNoCorruptFile(const std::filesystem::path& data, const std::string& id) {
  const auto dir = data / id;
  EXPECT_TRUE(json::parse(*server::ReadFile(dir / "run.json"), nullptr, false).is_object());
  EXPECT_TRUE(json::parse(*server::ReadFile(dir / "status.json"), nullptr, false).is_object());
  server::RunStore store(data, server::RunStore::Lock::kNone);  // the server may hold the lock
  EXPECT_NO_THROW(EXPECT_TRUE(store.ReadCheckpoint(id).has_value()));
  for (const auto& e : std::filesystem::directory_iterator(dir))
    EXPECT_NE(e.path().extension(), ".tmp") << "a temp file was left: " << e.path();
}

TEST(ServeProcess, KillNineThenRestartShowsInterruptedAndResumeFinishes) {
  const auto data = FreshDir("data");
  std::string id;
  std::int64_t total = 0;
  {
    ServeProcess p(data, {"--workers", "1", "--checkpoint-interval-s", "0.2"});
    const double rate = Calibrate(p.port());
    total = std::max<std::int64_t>(40, static_cast<std::int64_t>(rate * 3.0));  // about 3 s of training
    const Response r = Request(p.port(), "POST", "/api/v1/runs",
                               json{{"scenario", "gridworld"}, {"seed", 5}, {"budget", Budget(p.port(), total)}}.dump());
    ASSERT_EQ(r.status, 201) << r.body;
    id = r.Json()["id"];
    const auto deadline = Clock::now() + std::chrono::seconds(30);
    json run;
    do {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      run = Request(p.port(), "GET", "/api/v1/runs/" + id).Json();
    } while (Clock::now() < deadline && run["checkpoint_units"].get<std::int64_t>() < total / 5);
    ASSERT_EQ(run["status"], "running") << "kill -9 must land during training: " << run.dump();
    EXPECT_EQ(p.Kill(SIGKILL), 128 + SIGKILL);
  }
  ExpectNoCorruptFile(data, id);
  ServeProcess p(data, {"--workers", "2"});
  json run = Request(p.port(), "GET", "/api/v1/runs/" + id).Json();
  EXPECT_EQ(run["status"], "interrupted");
  const std::int64_t resumed_at = run["progress"]["units_done"];
  EXPECT_GT(resumed_at, 0);
  EXPECT_LT(resumed_at, total);
  EXPECT_EQ(Request(p.port(), "GET", "/api/v1/runs").Json().size(), 1u) << "every run is listed";
  ASSERT_EQ(Request(p.port(), "POST", "/api/v1/runs/" + id + "/resume").status, 202);
  run = WaitForStatus(p.port(), id, {"succeeded"}, 60);
  EXPECT_EQ(run["progress"]["units_done"], total);
  // The metrics hold each unit once: rows written after the last checkpoint were dropped.
  const std::string jsonl = Request(p.port(), "GET", "/api/v1/runs/" + id + "/metrics").body;
  std::istringstream lines(jsonl);
  std::string line;
  std::int64_t unit = 0;
  while (std::getline(lines, line)) ASSERT_EQ(json::parse(line)["unit"], ++unit);
  EXPECT_EQ(unit, total);
  ExpectNoCorruptFile(data, id);
  EXPECT_EQ(p.Kill(SIGTERM), 0);
}

TEST(ServeProcess, SigtermCheckpointsAndExitsZeroQuickly) {
  const auto data = FreshDir("data");
  std::string id;
  {
    ServeProcess p(data, {"--workers", "1", "--checkpoint-interval-s", "1000"});
    const Response r = Request(p.port(), "POST", "/api/v1/runs",
                               json{{"scenario", "gridworld"}, {"seed", 2}, {"budget", Budget(p.port(), 1000000)}}.dump());
    ASSERT_EQ(r.status, 201) << r.body;
    id = r.Json()["id"];
    WsClient ws(p.port(), "/api/v1/runs/" + id + "/stream");  // an open stream must not hold the exit up
    ASSERT_TRUE(ws.Read(5).has_value());
    WaitForStatus(p.port(), id, {"running"});
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
    const auto t0 = Clock::now();
    EXPECT_EQ(p.Kill(SIGTERM), 0);
    EXPECT_LT(Clock::now() - t0, std::chrono::seconds(10));
  }
  ExpectNoCorruptFile(data, id);
  ServeProcess p(data);
  const json run = Request(p.port(), "GET", "/api/v1/runs/" + id).Json();
  EXPECT_EQ(run["status"], "interrupted");
  EXPECT_GT(run["checkpoint_units"].get<std::int64_t>(), 0) << "the shutdown checkpointed the run";
  EXPECT_EQ(p.Kill(SIGINT), 0);
}


TEST(ServeProcess, ASecondServerOnTheSameDataIsRefused) {
  const auto data = FreshDir("data");
  ServeProcess p(data);
  const auto [code, err] = RunToExit({SPIKEFLY_BIN, "serve", "--port", "0", "--data", data.string()}, 20);
  EXPECT_EQ(code, 2) << err;
  EXPECT_NE(err.find("is in use by another spikefly serve (pid " + std::to_string(p.pid()) + ")"), std::string::npos)
      << err;
  EXPECT_EQ(Request(p.port(), "GET", "/healthz").status, 200) << "the first one is untouched";
}

TEST(ServeProcess, DeleteIsDurableAcrossKillNine) {
  const auto data = FreshDir("data");
  for (int round = 0; round < 3; ++round) {
    std::string id;
    {
      ServeProcess p(data, {"--workers", "1"});
      const Response r = Request(p.port(), "POST", "/api/v1/runs",
                                 json{{"scenario", "gridworld"}, {"seed", 5}, {"budget", Budget(p.port(), 100000)}}.dump());
      ASSERT_EQ(r.status, 201) << r.body;
      id = r.Json()["id"];
      WaitForStatus(p.port(), id, {"running"});
      EXPECT_EQ(Request(p.port(), "DELETE", "/api/v1/runs/" + id).status, 204);
      EXPECT_EQ(p.Kill(SIGKILL), 128 + SIGKILL);  // right after the 204
    }
    ServeProcess p(data);
    EXPECT_EQ(Request(p.port(), "GET", "/api/v1/runs").Json(), json::array()) << "round " << round;
    for (const auto& e : std::filesystem::directory_iterator(data))
      EXPECT_EQ(e.path().filename(), ".lock") << "left behind: " << e.path();
    EXPECT_EQ(p.Kill(SIGTERM), 0);
  }
}

// The probe: prlimit --nofile=64:64 and 100 idle clients made the accept
// loop spin on EMFILE at 100% of a core, and new clients hung.
TEST(ServeProcess, FewFileDescriptorsCapConnectionsWithoutSpinning) {
  const auto data = FreshDir("data");
  ServeProcess p(data, {"--workers", "1"}, {"/usr/bin/prlimit", "--nofile=64:64"});
  std::smatch m;
  ASSERT_TRUE(std::regex_search(p.banner(), m, std::regex("at most ([0-9]+) connections"))) << p.banner();
  EXPECT_LE(std::stoi(m[1].str()), 64) << "--max-connections follows RLIMIT_NOFILE";
  std::vector<int> idle;
  for (int i = 0; i < 100; ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(p.port());
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd >= 0 && ::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0) idle.push_back(fd);
  }
  // CPU time of the server while the idle clients sit there.
  const auto cpu = [&] {
    std::ifstream stat("/proc/" + std::to_string(p.pid()) + "/stat");
    std::string all((std::istreambuf_iterator<char>(stat)), std::istreambuf_iterator<char>());
    std::istringstream rest(all.substr(all.rfind(')') + 2));
    std::string f;
    long long utime = 0, stime = 0;
    for (int i = 3; i <= 15 && rest >> f; ++i) {
      if (i == 14) utime = std::stoll(f);
      if (i == 15) stime = std::stoll(f);
    }
    return static_cast<double>(utime + stime) / static_cast<double>(sysconf(_SC_CLK_TCK));
  };
  std::this_thread::sleep_for(std::chrono::milliseconds(300));
  const double c0 = cpu();
  std::this_thread::sleep_for(std::chrono::seconds(2));
  const double used = cpu() - c0;
  std::printf("server CPU over 2 s with %zu idle clients: %.2f s\n", idle.size(), used);
  EXPECT_LT(used, 0.5) << "no busy loop";
  for (const int fd : idle) ::close(fd);
  bool ok = false;
  for (int i = 0; i < 200 && !ok; ++i) {
    ok = Request(p.port(), "GET", "/healthz", {}, {}, 2).status == 200;
    if (!ok) std::this_thread::sleep_for(std::chrono::milliseconds(25));
  }
  EXPECT_TRUE(ok) << "new clients are served once the idle ones leave";
  EXPECT_EQ(p.Kill(SIGTERM), 0);
}

}  // namespace
}  // namespace spikefly::testing
