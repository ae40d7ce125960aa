// `spikefly serve`: the training server (REST + WebSocket + static files).
#include <pthread.h>
#include <signal.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "server/cli/commands.h"
#include "server/engine/trainer.h"
#include "server/http/api.h"
#include "server/runs/run_manager.h"
#include "server/http/server.h"

#ifndef SPIKEFLY_DEFAULT_WEB_DIR
#define SPIKEFLY_DEFAULT_WEB_DIR "web"
#endif

namespace spikefly::cli {
namespace {

struct ServeFlags {
  server::ServerOptions server;
  server::RunManagerOptions runs;
  std::string web_dir;
  std::vector<std::string> allowed_hosts;
};

// True for an address only this machine can reach.
bool IsLoopback(const std::string& host) {
  return host.rfind("127.", 0) == 0 || host == "::1" || host == "localhost";
}

void RunServe(const ServeFlags& flags) {
  // Signals are taken by sigwait below, never by a handler on a random
  // thread: block them before any thread starts so every thread inherits it.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  server::ApiOptions api_options;
  api_options.web_dir = flags.web_dir;
  if (api_options.web_dir.empty())
    api_options.web_dir = std::filesystem::exists("web/index.html") ? "web" : SPIKEFLY_DEFAULT_WEB_DIR;
  if (const char* token = std::getenv("SPIKEFLY_TOKEN")) api_options.token = token;
  api_options.allowed_hosts = flags.allowed_hosts;
  if (!IsLoopback(flags.server.host) && api_options.token.empty())
    std::fprintf(stderr,
                 "spikefly: WARNING: listening on %s without SPIKEFLY_TOKEN: anyone who can reach this port can "
                 "create, stop and delete runs. Set SPIKEFLY_TOKEN, or bind 127.0.0.1.\n",
                 flags.server.host.c_str());

  server::EngineHooks hooks{&engine::Scenarios, &engine::MakeTrainer};
  std::unique_ptr<server::RunManager> owned;
  try {
    owned = std::make_unique<server::RunManager>(flags.runs, hooks, &server::RunJson);
  } catch (const server::DataDirLocked& e) {
    throw std::invalid_argument(std::string("data: ") + e.what());  // exit 2 with the message
  }
  server::RunManager& manager = *owned;
  server::ServerStats stats;
  server::Api api(manager, stats, api_options);
  server::Server http(api, stats, flags.server);
  try {
    http.Start();
  } catch (const std::runtime_error& e) {
    throw std::invalid_argument(e.what());  // a bad --host/--port is the user's to fix
  }
  std::printf("spikefly: listening on %s (data %s, %d workers, web %s, at most %zu connections)\n", http.url().c_str(),
              flags.runs.data_dir.c_str(), flags.runs.workers, api_options.web_dir.c_str(), http.max_connections());
  std::fflush(stdout);

  int sig = 0;
  sigwait(&signals, &sig);
  std::printf("spikefly: %s: checkpointing and shutting down\n", sig == SIGINT ? "SIGINT" : "SIGTERM");
  std::fflush(stdout);
  // Training first (checkpoints, runs marked interrupted and told so), then
  // the sockets. Both bounded, well under 10 s in total.
  const bool clean = manager.Shutdown(std::chrono::seconds(6));
  http.Stop();
  std::printf("spikefly: stopped\n");
  std::fflush(stdout);
  if (!clean) std::_Exit(0);  // a unit still runs on a detached worker; its last checkpoint stands
}

}  // namespace

void AddServeCommand(CLI::App& app) {
  auto flags = std::make_shared<ServeFlags>();
  flags->runs.workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  CLI::App* cmd = app.add_subcommand("serve", "Serve the REST API, the run streams and the dashboard");
  cmd->add_option("--host", flags->server.host, "Address to bind")->capture_default_str();
  cmd->add_option("--port", flags->server.port, "Port (0 picks a free one; the bound address is printed)")
      ->capture_default_str();
  cmd->add_option("--data", flags->runs.data_dir, "Data directory, one folder per run")->capture_default_str();
  cmd->add_option("--workers", flags->runs.workers, "Training threads shared by all runs")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  cmd->add_option("--web", flags->web_dir, "Folder of static files (default: ./web, else the source tree's web/)");
  cmd->add_option("--io-threads", flags->server.io_threads, "Network threads")->capture_default_str()->check(CLI::Range(1, 64));
  cmd->add_option("--max-active-runs", flags->runs.max_active_runs, "Runs queued or running at once (more: 429)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100000));
  cmd->add_option("--body-limit-bytes", flags->server.body_limit_bytes, "Largest request body (more: 413)")
      ->capture_default_str();
  cmd->add_option("--request-timeout-s", flags->server.request_timeout_s,
                  "Time to read a request or write a response; also the keep-alive idle limit")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--ws-queue-bytes", flags->server.ws_queue_limit_bytes,
                  "Send queue of one stream client; a client that falls further behind is dropped")
      ->capture_default_str();
  cmd->add_option("--max-connections", flags->server.max_connections,
                  "Open HTTP and WebSocket connections at most; more are closed at once")
      ->capture_default_str();
  cmd->add_option("--allowed-hosts", flags->allowed_hosts,
                  "Host names the server answers to besides IP addresses and localhost (Host header; against DNS "
                  "rebinding)")
      ->delimiter(',');
  cmd->add_option("--ws-inbound-bytes", flags->server.ws_inbound_limit_bytes,
                  "Longest message a stream client may send; longer closes the stream")
      ->capture_default_str();
  cmd->add_option("--checkpoint-interval-s", flags->runs.checkpoint_interval_s,
                  "Shortest time between periodic checkpoints of a running run (longer if writing one takes more "
                  "than 5% of the time)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--stream-events-per-s", flags->runs.stream_events_per_s,
                  "Trainer events streamed per run and event type per second")
      ->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->callback([flags] { RunServe(*flags); });
}

}  // namespace spikefly::cli
