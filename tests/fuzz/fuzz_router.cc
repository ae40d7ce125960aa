// Fuzz target: a whole HTTP request through the API layer, without sockets:
// the router table, the checks on Host, Origin and Content-Type, body
// parsing and the run manager behind them (real engine, real data folder;
// runs are capped at two units so they finish at once). Input: a request
// line "METHOD TARGET", header lines "Name: value", an empty line, the body.
// Every answer must be a well-formed status; 5xx means the server blamed
// itself for the client's input, which is a bug (503 at shutdown aside).
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

#include "server/engine/trainer.h"
#include "server/http/api.h"
#include "server/runs/run_manager.h"
#include "tests/fuzz/cheap_config.h"

namespace {

using namespace spikefly;

// A real trainer whose budget ends two units after it starts.
class Capped : public engine::Trainer {
 public:
  explicit Capped(std::unique_ptr<engine::Trainer> t) : t_(std::move(t)) {}
  std::string scenario() const override { return t_->scenario(); }
  nlohmann::json config() const override { return t_->config(); }
  std::int64_t units_done() const override { return t_->units_done(); }
  std::int64_t units_total() const override { return std::min<std::int64_t>(t_->units_total(), 2); }
  nlohmann::json Advance(engine::EventSink& sink) override { return t_->Advance(sink); }
  // The real summary evaluates on hundreds of held-out throws (minutes
  // under ASan); the API layer needs only an object.
  nlohmann::json Summary() const override { return {{"units", t_->units_done()}}; }
  std::string SaveCheckpoint() const override { return t_->SaveCheckpoint(); }
  void LoadCheckpoint(std::string_view b) override { t_->LoadCheckpoint(b); }
  engine::WeightsExport ExportWeights() const override { return t_->ExportWeights(); }
  nlohmann::json Evaluate(std::uint64_t) const override { return nlohmann::json::object(); }

 private:
  std::unique_ptr<engine::Trainer> t_;
};

struct World {
  World() {
    dir = std::filesystem::temp_directory_path() / ("spikefly-fuzz-router-" + std::to_string(::getpid()));
    std::filesystem::remove_all(dir);
    server::RunManagerOptions ro;
    ro.data_dir = dir;
    ro.workers = 1;
    ro.max_active_runs = 3;
    server::EngineHooks hooks;
    hooks.scenarios = &engine::Scenarios;
    hooks.make_trainer = [](const std::string& s, std::uint64_t seed, const nlohmann::json& c, const nlohmann::json& b,
                            const engine::WeightsExport* init) -> std::unique_ptr<engine::Trainer> {
      return std::make_unique<Capped>(engine::MakeTrainer(s, seed, fuzz::CheapConfig(s, c), b, init));
    };
    manager = std::make_unique<server::RunManager>(ro, hooks, &server::RunJson);
    api = std::make_unique<server::Api>(*manager, stats, server::ApiOptions{});
  }
  std::filesystem::path dir;
  server::ServerStats stats;
  std::unique_ptr<server::RunManager> manager;
  std::unique_ptr<server::Api> api;
};

// One line of `in` (without "\r\n" or "\n"); advances `in`.
std::string_view Line(std::string_view& in) {
  const auto nl = in.find('\n');
  std::string_view line = in.substr(0, nl);
  in = nl == std::string_view::npos ? std::string_view{} : in.substr(nl + 1);
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  return line;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static World world;
  std::string_view in(reinterpret_cast<const char*>(data), size);
  server::HttpRequest req;
  const std::string_view first = Line(in);
  const auto sp = first.find(' ');
  if (sp == std::string_view::npos) return 0;
  req.method = std::string(first.substr(0, sp));
  req.target = std::string(first.substr(sp + 1));
  req.version = 11;
  while (!in.empty()) {
    const std::string_view h = Line(in);
    if (h.empty()) break;
    const auto colon = h.find(':');
    if (colon == std::string_view::npos) continue;
    std::string name(h.substr(0, colon));
    std::string value(h.substr(colon + 1));
    while (!value.empty() && value.front() == ' ') value.erase(0, 1);
    for (char& c : name) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (name == "host") req.host = value, req.has_host = true;
    else if (name == "origin") req.origin = value;
    else if (name == "content-type") req.content_type = value;
    else if (name == "authorization") req.authorization = value;
  }
  req.body = std::string(in);

  std::mutex mu;
  std::condition_variable cv;
  bool done = false;
  server::HttpResponse res;
  world.api->Handle(req, [&](server::HttpResponse r) {
    std::lock_guard lock(mu);
    res = std::move(r);
    done = true;
    cv.notify_all();
  });
  std::unique_lock lock(mu);
  if (!cv.wait_for(lock, std::chrono::seconds(60), [&] { return done; })) {
    std::fprintf(stderr, "no answer within 60 s\n");
    std::abort();
  }
  if (res.status < 100 || res.status > 599) std::abort();
  if (res.status >= 500 && res.status != 503) {
    std::fprintf(stderr, "%d for %s %s: %s\n", res.status, req.method.c_str(), req.target.c_str(), res.body.c_str());
    std::abort();
  }
  if (res.content_type == "application/problem+json") {
    const auto p = nlohmann::json::parse(res.body, nullptr, false);
    if (!p.is_object() || !p.contains("code") || p["status"] != res.status) std::abort();
    // No server paths, unless the request itself carried that text (a detail
    // may quote the target it refuses).
    const std::string& d = world.dir.string();
    const bool echoed = req.target.find(d) != std::string::npos || req.body.find(d) != std::string::npos;
    if (!echoed && p.value("detail", "").find(d) != std::string::npos) std::abort();
  }
  return 0;
}
