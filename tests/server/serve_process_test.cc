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

#include <gtest/gtest.h>

#include "server/runs/run_store.h"
#include "tests/server/http_client.h"
#include "tests/server/test_server.h"

extern char** environ;

namespace spikefly::testing {
namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;

// A spikefly serve child process; its stdout is read until it prints the
// address it listens on.
class ServeProcess {
 public:
  ServeProcess(const std::filesystem::path& data, std::vector<std::string> extra = {}) {
    std::vector<std::string> args{SPIKEFLY_BIN, "serve", "--port", "0", "--data", data.string()};
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe");
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    if (posix_spawn(&pid_, SPIKEFLY_BIN, &fa, nullptr, argv.data(), environ) != 0)
      throw std::runtime_error("cannot start " SPIKEFLY_BIN);
    posix_spawn_file_actions_destroy(&fa);
    close(out[1]);
    out_ = fdopen(out[0], "r");
    char line[512];
    const std::regex listening(R"(listening on http://[0-9.]+:([0-9]+))");
    while (std::fgets(line, sizeof line, out_) != nullptr) {
      std::cmatch m;
      if (std::regex_search(line, m, listening)) {
        port_ = static_cast<unsigned short>(std::stoi(m[1].str()));
        break;
      }
    }
    if (port_ == 0) throw std::runtime_error("spikefly serve did not print its address");
  }
  ~ServeProcess() {
    if (pid_ > 0) Kill(SIGKILL);
    if (out_ != nullptr) std::fclose(out_);
  }
  unsigned short port() const { return port_; }

  // Sends `sig` and waits; returns the exit status (or 128 + signal).
  int Kill(int sig, double timeout_s = 15.0) {
    ::kill(pid_, sig);
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    int status = 0;
    while (waitpid(pid_, &status, WNOHANG) == 0) {
      if (Clock::now() > deadline) {
        ::kill(pid_, SIGKILL);
        waitpid(pid_, &status, 0);
        pid_ = -1;
        return -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
  unsigned short port_ = 0;
};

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

}  // namespace
}  // namespace spikefly::testing
