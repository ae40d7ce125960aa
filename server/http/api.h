// The REST API and the static files, as plain functions of a request: no
// Beast here, so the routing and the error mapping are testable without a
// socket and only server.cc compiles Beast. Handlers that touch a trainer
// run on the training workers (RunManager::Submit) and answer through the
// responder from there; the others answer at once on the calling thread.
#ifndef SPIKEFLY_SERVER_HTTP_API_H_
#define SPIKEFLY_SERVER_HTTP_API_H_

#include <atomic>
#include <chrono>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "server/http/run_manager.h"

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
};

struct HttpRequest {
  std::string method;         // "GET", "POST", ...
  std::string target;         // path and query, as sent
  std::string body;
  std::string content_type;   // header value or ""
  std::string authorization;  // header value or ""
};

struct HttpResponse {
  int status = 200;
  std::string content_type = "application/json";
  std::string body;
  std::vector<std::pair<std::string, std::string>> headers;  // extra headers (Location, Allow, ...)
};

// Called exactly once, possibly from a training thread.
using Responder = std::function<void(HttpResponse)>;

// A problem+json response (RFC 9457) with a stable code and the field.
HttpResponse Problem(int status, const std::string& code, const std::string& detail,
                     const std::string& field = {});

struct ApiOptions {
  std::filesystem::path web_dir;  // static files; empty: none
  std::string token;              // bearer token for mutating endpoints; empty: no check
  int max_json_depth = 32;        // deeper request bodies are rejected
};

class Api {
 public:
  Api(RunManager& manager, ServerStats& stats, ApiOptions options);

  void Handle(const HttpRequest& request, Responder done);

  // The run id if `target` is a stream endpoint (/api/v1/runs/{id}/stream).
  static std::optional<std::string> StreamRunId(std::string_view target);
  // nullopt if the request may open a stream, else the refusal.
  std::optional<HttpResponse> CheckStream(const std::string& run_id) const;

  RunManager& manager() { return manager_; }

 private:
  HttpResponse Route(const HttpRequest& request, const std::string& path,
                     const std::vector<std::pair<std::string, std::string>>& query, Responder& done,
                     bool& deferred);
  HttpResponse CreateRun(const HttpRequest& request, Responder& done, bool& deferred);
  HttpResponse Static(const HttpRequest& request, const std::string& path) const;
  HttpResponse PrometheusText();
  void Defer(Responder& done, bool& deferred, std::function<HttpResponse()> work);

  RunManager& manager_;
  ServerStats& stats_;
  ApiOptions options_;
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
