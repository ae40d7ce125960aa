// An in-process spikefly server on a free port over a fresh data folder, and
// polling helpers for the tests that talk to it over real sockets.
#ifndef SPIKEFLY_TESTS_SERVER_TEST_SERVER_H_
#define SPIKEFLY_TESTS_SERVER_TEST_SERVER_H_

#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <functional>
#include <memory>
#include <set>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "server/http/api.h"
#include "server/runs/run_manager.h"
#include "server/http/server.h"
#include "tests/server/http_client.h"

namespace spikefly::testing {

inline std::filesystem::path FreshDir(const std::string& name) {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  const std::string test = info ? std::string(info->test_suite_name()) + "." + info->name() : "none";
  auto dir = std::filesystem::temp_directory_path() /
             ("spikefly-" + name + "-" + std::to_string(::getpid()) + "-" + test);
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

struct TestServer {
  TestServer(server::EngineHooks hooks, server::RunManagerOptions runs = {}, server::ServerOptions net = {},
             server::ApiOptions api_options = {}) {
    if (runs.data_dir == "runs") runs.data_dir = FreshDir("data");
    data_dir = runs.data_dir;
    net.port = 0;
    manager = std::make_unique<server::RunManager>(runs, std::move(hooks), &server::RunJson);
    api = std::make_unique<server::Api>(*manager, stats, api_options);
    http = std::make_unique<server::Server>(*api, stats, net);
    http->Start();
    port = http->port();
  }
  ~TestServer() {
    manager->Shutdown(std::chrono::seconds(10));
    http->Stop();
  }

  Response Get(const std::string& target) const { return Request(port, "GET", target); }
  Response Post(const std::string& target, const nlohmann::json& body = nlohmann::json::object()) const {
    return Request(port, "POST", target, body.dump());
  }

  std::filesystem::path data_dir;
  server::ServerStats stats;
  std::unique_ptr<server::RunManager> manager;
  std::unique_ptr<server::Api> api;
  std::unique_ptr<server::Server> http;
  unsigned short port = 0;
};

// Polls GET /api/v1/runs/{id} until its status is one of `want`; returns the
// last answer (test fails on timeout).
inline nlohmann::json WaitForStatus(unsigned short port, const std::string& id, const std::set<std::string>& want,
                                    double timeout_s = 60.0) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  nlohmann::json run;
  while (std::chrono::steady_clock::now() < deadline) {
    run = Request(port, "GET", "/api/v1/runs/" + id).Json();
    if (run.is_object() && want.count(run.value("status", "")) != 0) return run;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ADD_FAILURE() << "run " << id << " did not reach the wanted status; last: " << run.dump();
  return run;
}

// The value of a Prometheus sample line "name{labels} value", or -1.
inline double PromValue(const std::string& text, const std::string& series) {
  const auto pos = text.find("\n" + series + " ");
  if (pos == std::string::npos) return -1;
  return std::stod(text.substr(pos + series.size() + 2));
}

}  // namespace spikefly::testing

#endif  // SPIKEFLY_TESTS_SERVER_TEST_SERVER_H_
