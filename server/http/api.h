// The REST API and the static files, as plain functions of a request: no
// Beast here, so the routing and the error mapping are testable without a
// socket and only server.cc compiles Beast. One table (kRoutes in api.cc)
// lists every endpoint. Handlers that touch a trainer or a file run on the
// training workers (RunManager::Submit) and answer through the responder
// from there; the others answer at once on the calling thread. The HTTP
// status codes, the problem codes and the /api/v1 links live here only.
#ifndef SPIKEFLY_SERVER_HTTP_API_H_
#define SPIKEFLY_SERVER_HTTP_API_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "server/http/body_source.h"
#include "server/http/metrics_export.h"
#include "server/runs/run_error.h"
#include "server/runs/run_manager.h"
#include "server/runs/sweeps.h"

namespace spikefly::server {

// Counters the network side keeps for /metrics.
struct ServerStats {
  std::atomic<std::int64_t> http_connections{0};    // open HTTP connections
  std::atomic<std::int64_t> ws_connections{0};      // open WebSocket streams
  std::atomic<std::int64_t> ws_queued_bytes{0};     // bytes waiting in stream send queues
  std::atomic<std::int64_t> ws_dropped_total{0};    // stream clients dropped for not reading
  std::atomic<std::int64_t> requests_total{0};      // HTTP requests answered
  std::atomic<std::int64_t> client_errors_total{0}; // 4xx answers
  std::atomic<std::int64_t> server_errors_total{0}; // 5xx answers
  std::atomic<std::int64_t> ws_abusive_total{0};    // stream clients closed for sending too much
  std::atomic<std::int64_t> accept_backoffs_total{0};  // accept paused for lack of file descriptors
};

struct HttpRequest {
  std::string method;         // "GET", "POST", ...
  std::string target;         // path and query, as sent
  std::string body;
  std::string content_type;   // header value or ""
  std::string authorization;  // header value or ""
  unsigned version = 11;      // 10 or 11 (HTTP/1.x)
  bool has_host = false;      // a Host header was sent
  std::string host;           // its value ("127.0.0.1:8080")
  std::string origin;         // the Origin header or ""
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;  // extra headers (Location, Allow, ...)
  std::shared_ptr<BodySource> source;  // if set, the body comes from it instead
};

// Called exactly once, possibly from a training thread.
using Responder = std::function<void(HttpResponse)>;

// A problem+json response (RFC 9457) with a stable code and the field.
HttpResponse Problem(int status, const std::string& code, const std::string& detail,
                     const std::string& field = {});
// The problem for a run error: its HTTP status and stable code.
HttpResponse Problem(const RunError& e);

// The API's run resource: the run's view plus its links (/api/v1/runs/{id},
// .../stream, .../metrics, .../weights). The RunRenderer of stream messages.
nlohmann::json RunJson(const RunView& view);

struct ApiOptions {
  std::filesystem::path web_dir;  // static files; empty: none
  std::string token;              // bearer token for mutating endpoints; empty: no check
  int max_json_depth = 32;        // deeper request bodies are rejected
  // Host names accepted in the Host header besides IP literals and
  // "localhost" (DNS rebinding: a name an attacker controls is refused).
  std::vector<std::string> allowed_hosts;
};

// True if `host` (a Host header, with or without its port) names this
// server: an IPv4/IPv6 literal, localhost, or one of `allowed`.
bool HostAllowed(std::string_view host, const std::vector<std::string>& allowed);

class Api {
 public:
  Api(RunManager& manager, ServerStats& stats, ApiOptions options);

  // Answers `request` through `done`, exactly once, possibly later and from
  // a training thread.
  void Handle(const HttpRequest& request, Responder done);

  // The run id if `target` is a stream endpoint (/api/v1/runs/{id}/stream).
  static std::optional<std::string> StreamRunId(std::string_view target);
  // nullopt if the upgrade request may open the stream of `run_id` (Host
  // allowed, same Origin, the run exists), else the refusal.
  std::optional<HttpResponse> CheckStream(const HttpRequest& request, const std::string& run_id) const;

  // Runs `job` on the file thread (BodySource::Next). False when shutting down.
  bool Offload(std::function<void()> job) { return manager_.SubmitFile(std::move(job)); }

  RunManager& manager() { return manager_; }

 private:
  struct Call;   // one request being routed
  struct Route;  // one row of the router table
  static const std::vector<Route>& Routes();
  HttpResponse Dispatch(Call& call);
  // Host, Origin and HTTP/1.1 checks every request passes first; the refusal or nullopt.
  std::optional<HttpResponse> CheckCaller(const HttpRequest& request, bool mutating) const;
  // Defers to the file thread instead of the training threads.
  HttpResponse DeferToFiles(Call& call, std::function<HttpResponse()> work);
  // Answers from a training thread: work() runs there and its response (or
  // the problem it throws) goes to the requester.
  HttpResponse Defer(Call& call, std::function<HttpResponse()> work);

  HttpResponse Health(Call& call);
  HttpResponse PrometheusText(Call& call);
  HttpResponse OpenApi(Call& call);
  HttpResponse ListScenarios(Call& call);
  HttpResponse GetScenario(Call& call);
  HttpResponse ListRuns(Call& call);
  HttpResponse CreateRun(Call& call);
  HttpResponse GetRun(Call& call);
  HttpResponse DeleteRun(Call& call);
  HttpResponse StopRun(Call& call);
  HttpResponse ResumeRun(Call& call);
  HttpResponse EvaluateRun(Call& call);
  HttpResponse RunMetrics(Call& call);
  HttpResponse RunWeights(Call& call);
  HttpResponse RunStreamOverHttp(Call& call);
  HttpResponse BulkMetrics(Call& call);
  HttpResponse RunEpisodes(Call& call);
  HttpResponse RunEpisode(Call& call);
  HttpResponse ListSweeps(Call& call);
  HttpResponse CreateSweep(Call& call);
  HttpResponse GetSweep(Call& call);
  HttpResponse DeleteSweep(Call& call);
  HttpResponse Static(const HttpRequest& request, const std::string& path) const;

  RunManager& manager_;
  ServerStats& stats_;
  ApiOptions options_;
  SweepService sweeps_;
  std::mutex rate_mu_;  // guards the last /metrics sample (episodes/s between scrapes)
  std::chrono::steady_clock::time_point last_scrape_{};
  std::int64_t last_episodes_ = 0;
  double episodes_per_s_ = 0.0;
};

// The OpenAPI 3 document of this API.
const std::string& OpenApiDocument();

// The MIME type for a file name's extension.
std::string_view MimeType(std::string_view path);

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_HTTP_API_H_
