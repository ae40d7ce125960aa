#include "server/http/api.h"

#include <arpa/inet.h>
#include <netinet/in.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <set>
#include <sstream>

#include "server/engine/safetensors.h"
#include "server/engine/weights_json.h"
#include "server/http/problem.h"
#include "server/runs/run_error.h"

namespace spikefly::server {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

constexpr std::string_view kApi = "/api/v1";

HttpResponse Json(int status, const json& body) {
  HttpResponse r;
  r.status = status;
  r.body = body.dump(-1, ' ', false, json::error_handler_t::replace);
  return r;
}

HttpResponse MethodNotAllowed(const std::string& allow) {
  HttpResponse r = Problem(405, "method_not_allowed", "allowed methods: " + allow);
  r.headers.emplace_back("Allow", allow);
  return r;
}

int HexDigit(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Percent-decoding; nullopt for a malformed escape or a NUL byte.
std::optional<std::string> Decode(std::string_view s, bool plus_is_space) {
  std::string out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    char c = s[i];
    if (c == '%') {
      if (i + 2 >= s.size()) return std::nullopt;
      const int hi = HexDigit(s[i + 1]);
      const int lo = HexDigit(s[i + 2]);
      if (hi < 0 || lo < 0) return std::nullopt;
      c = static_cast<char>(hi * 16 + lo);
      i += 2;
    } else if (c == '+' && plus_is_space) {
      c = ' ';
    }
    if (c == '\0') return std::nullopt;
    out.push_back(c);
  }
  return out;
}

std::vector<std::string> Split(std::string_view path) {
  std::vector<std::string> parts;
  std::size_t start = 0;
  while (start <= path.size()) {
    const std::size_t end = std::min(path.find('/', start), path.size());
    if (end > start) parts.emplace_back(path.substr(start, end - start));
    start = end + 1;
  }
  return parts;
}

std::string QueryValue(const std::vector<std::pair<std::string, std::string>>& q, const std::string& key,
                       const std::string& fallback) {
  for (const auto& [k, v] : q)
    if (k == key) return v;
  return fallback;
}

// Parses a JSON body with a nesting limit, refusing duplicate keys and
// numbers beyond a double; throws ApiError 400 naming the field (its path of
// keys, "config.lif.tau0_ms") where there is one.
json ParseBody(const std::string& body, int max_depth) {
  if (body.empty()) return json::object();
  struct TooDeep {};
  struct Duplicate {};
  // One entry per open object or array: the key being parsed ("" in arrays)
  // and the keys seen so far.
  std::vector<std::pair<std::string, std::set<std::string>>> open;
  const auto field = [&] {
    std::string f;
    for (const auto& [key, seen] : open)
      if (!key.empty()) f += (f.empty() ? "" : ".") + key;
    return f;
  };
  try {
    return json::parse(body, [&](int depth, json::parse_event_t event, json& parsed) {
      if (depth > max_depth) throw TooDeep{};
      switch (event) {
        case json::parse_event_t::object_start:
        case json::parse_event_t::array_start: open.emplace_back(); break;
        case json::parse_event_t::object_end:
        case json::parse_event_t::array_end:
          if (!open.empty()) open.pop_back();
          break;
        case json::parse_event_t::key:
          if (!open.empty()) {
            open.back().first = parsed.get<std::string>();
            if (!open.back().second.insert(open.back().first).second) throw Duplicate{};
          }
          break;
        case json::parse_event_t::value: break;
      }
      return true;
    });
  } catch (const TooDeep&) {
    throw ApiError(400, "json_too_deep", "request body nests deeper than " + std::to_string(max_depth) + " levels");
  } catch (const Duplicate&) {
    throw ApiError(400, "duplicate_key", "the key '" + field() + "' appears twice in its object", field());
  } catch (const json::out_of_range&) {
    // 1e400: a number JSON allows but a double cannot hold.
    throw ApiError(400, "invalid_value", "a number is out of range (beyond a double)", field());
  } catch (const json::exception& e) {
    throw ApiError(400, "malformed_json", std::string("request body is not valid JSON: ") + e.what());
  }
}

// Bodies must say they are JSON: a form or text/plain body (what a
// cross-site page can send without asking) is refused.
void RequireJsonContent(const HttpRequest& req) {
  if (req.body.empty()) return;
  if (req.content_type.empty())
    throw ApiError(415, "unsupported_media_type", "request bodies need 'Content-Type: application/json'",
                   "Content-Type");
  std::string ct = req.content_type.substr(0, req.content_type.find(';'));
  std::transform(ct.begin(), ct.end(), ct.begin(), [](unsigned char c) { return std::tolower(c); });
  while (!ct.empty() && ct.back() == ' ') ct.pop_back();
  if (ct != "application/json" && !ct.ends_with("+json"))
    throw ApiError(415, "unsupported_media_type", "request bodies must be application/json", "Content-Type");
}

std::uint64_t SeedField(const json& body, const char* name, std::uint64_t fallback) {
  if (!body.contains(name)) return fallback;
  const json& v = body[name];
  if (!v.is_number_unsigned() && !(v.is_number_integer() && v.get<std::int64_t>() >= 0))
    throw ApiError(400, "invalid_type", std::string(name) + " must be a non-negative integer", name);
  return v.get<std::uint64_t>();
}

// metrics.jsonl as it is on disk, a chunk of whole lines at a time.
class JsonlSource : public BodySource {
 public:
  explicit JsonlSource(MetricsReader reader) : reader_(std::move(reader)) {}
  std::string Next() override { return reader_.Next(); }

 private:
  MetricsReader reader_;
};

// The rows as CSV: "unit" first, then the first row's other columns (every
// row has the same columns); one chunk per chunk of lines.
class CsvSource : public BodySource {
 public:
  explicit CsvSource(MetricsReader reader) : reader_(std::move(reader)) {}
  std::string Next() override {
    std::string out;
    while (out.empty()) {
      const std::string lines = reader_.Next();
      if (lines.empty()) {
        if (cols_.empty()) {
          cols_ = {"unit"};
          return "unit\n";
        }
        return {};
      }
      std::size_t pos = 0;
      while (pos < lines.size()) {
        const std::size_t nl = std::min(lines.find('\n', pos), lines.size());
        const json row = json::parse(std::string_view(lines).substr(pos, nl - pos), nullptr, false);
        pos = nl + 1;
        if (!row.is_object()) continue;
        if (cols_.empty()) {
          cols_ = {"unit"};
          for (const auto& [k, v] : row.items())
            if (k != "unit") cols_.push_back(k);
          for (std::size_t i = 0; i < cols_.size(); ++i) out += (i ? "," : "") + cols_[i];
          out += "\n";
        }
        for (std::size_t i = 0; i < cols_.size(); ++i) {
          if (i) out += ",";
          if (row.contains(cols_[i])) out += CsvField(row[cols_[i]]);
        }
        out += "\n";
      }
    }
    return out;
  }

 private:
  MetricsReader reader_;
  std::vector<std::string> cols_;
};

void AppendMetric(std::string& out, const char* name, const char* type, const char* help, double value,
                  const std::string& labels = {}) {
  out += "# HELP ";
  out += name;
  out += " ";
  out += help;
  out += "\n# TYPE ";
  out += name;
  out += " ";
  out += type;
  out += "\n";
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.17g", value);
  out += name + labels + " " + buf + "\n";
}

}  // namespace

HttpResponse Problem(int status, const std::string& code, const std::string& detail, const std::string& field) {
  json p{{"type", "https://spikefly.dev/problems/" + code},
         {"title", code},
         {"status", status},
         {"code", code},
         {"detail", detail}};
  if (!field.empty()) p["field"] = field;
  HttpResponse r = Json(status, p);
  r.content_type = "application/problem+json";
  return r;
}

HttpResponse Problem(const RunError& e) {
  struct Mapping {
    RunErrorKind kind;
    int status;
    const char* code;
  };
  static constexpr Mapping kMap[] = {
      {RunErrorKind::kRunNotFound, 404, "run_not_found"},
      {RunErrorKind::kRunNotActive, 409, "run_not_active"},
      {RunErrorKind::kRunNotResumable, 409, "run_not_resumable"},
      {RunErrorKind::kTooManyRuns, 429, "too_many_runs"},
      {RunErrorKind::kUnknownScenario, 422, "unknown_scenario"},
      {RunErrorKind::kUnknownRun, 422, "unknown_run"},
      {RunErrorKind::kInvalidConfig, 422, "invalid_config"},
      {RunErrorKind::kCheckpointUnusable, 409, "checkpoint_unusable"},
      {RunErrorKind::kEpisodeNotFound, 404, "episode_not_found"},
      {RunErrorKind::kSweepNotFound, 404, "sweep_not_found"},
      {RunErrorKind::kInvalidSweep, 422, "invalid_sweep"},
  };
  for (const Mapping& m : kMap)
    if (m.kind == e.kind()) return Problem(m.status, m.code, e.what(), e.field());
  return Problem(500, "internal_error", "internal error");
}

json RunJson(const RunView& view) {
  json j = RunViewJson(view);
  const std::string base = std::string(kApi) + "/runs/" + view.id;
  j["links"] = {{"self", base}, {"stream", base + "/stream"}, {"metrics", base + "/metrics"}, {"weights", base + "/weights"}};
  return j;
}

namespace {

// An unexpected exception: logged here, answered without its text (which
// may carry a server path).
HttpResponse InternalError(const std::exception& e) {
  std::fprintf(stderr, "spikefly: internal error: %s\n", e.what());
  return Problem(500, "internal_error", "internal error; see the server's log");
}

HttpResponse NoContent() {
  HttpResponse r;
  r.status = 204;
  r.content_type.clear();
  return r;
}

}  // namespace

// One request being routed: the request, the path's {parameters} in order,
// the query, and its responder until a handler defers.
struct Api::Call {
  const HttpRequest& request;
  std::string path;
  std::vector<std::pair<std::string, std::string>> query;
  std::vector<std::string> params;
  Responder* done = nullptr;
  bool deferred = false;

  const std::string& param(std::size_t i) const { return params.at(i); }
};

// One endpoint: a method (GET also answers HEAD), a path pattern whose
// {name} segments match one segment each, and its handler.
struct Api::Route {
  const char* method;
  const char* pattern;
  HttpResponse (Api::*handler)(Call&);
};

const std::vector<Api::Route>& Api::Routes() {
  static const std::vector<Route> kRoutes = {
      // Health and metrics answer both at the root (probes, Prometheus) and under the API.
      {"GET", "/healthz", &Api::Health},
      {"GET", "/api/v1/healthz", &Api::Health},
      {"GET", "/metrics", &Api::PrometheusText},
      {"GET", "/api/v1/metrics", &Api::PrometheusText},
      {"GET", "/api/v1/openapi.json", &Api::OpenApi},
      {"GET", "/api/v1/scenarios", &Api::ListScenarios},
      {"GET", "/api/v1/scenarios/{name}", &Api::GetScenario},
      {"GET", "/api/v1/runs", &Api::ListRuns},
      {"POST", "/api/v1/runs", &Api::CreateRun},
      {"GET", "/api/v1/runs/metrics", &Api::BulkMetrics},
      {"GET", "/api/v1/runs/{id}", &Api::GetRun},
      {"DELETE", "/api/v1/runs/{id}", &Api::DeleteRun},
      {"POST", "/api/v1/runs/{id}/stop", &Api::StopRun},
      {"POST", "/api/v1/runs/{id}/resume", &Api::ResumeRun},
      {"POST", "/api/v1/runs/{id}/evaluate", &Api::EvaluateRun},
      {"GET", "/api/v1/runs/{id}/metrics", &Api::RunMetrics},
      {"GET", "/api/v1/runs/{id}/weights", &Api::RunWeights},
      {"GET", "/api/v1/runs/{id}/stream", &Api::RunStreamOverHttp},
      {"GET", "/api/v1/runs/{id}/episodes", &Api::RunEpisodes},
      {"GET", "/api/v1/runs/{id}/episodes/{n}", &Api::RunEpisode},
      {"GET", "/api/v1/sweeps", &Api::ListSweeps},
      {"POST", "/api/v1/sweeps", &Api::CreateSweep},
      {"GET", "/api/v1/sweeps/{id}", &Api::GetSweep},
      {"DELETE", "/api/v1/sweeps/{id}", &Api::DeleteSweep},
  };
  return kRoutes;
}

Api::Api(RunManager& manager, ServerStats& stats, ApiOptions options)
    : manager_(manager), stats_(stats), options_(std::move(options)), sweeps_(manager) {}

std::optional<std::string> Api::StreamRunId(std::string_view target) {
  const auto path = Decode(target.substr(0, target.find('?')), false);
  if (!path) return std::nullopt;
  const auto parts = Split(*path);
  if (parts.size() == 5 && parts[0] == "api" && parts[1] == "v1" && parts[2] == "runs" && parts[4] == "stream")
    return parts[3];
  return std::nullopt;
}

std::optional<HttpResponse> Api::CheckStream(const HttpRequest& request, const std::string& run_id) const {
  if (auto refusal = CheckCaller(request, true)) return refusal;
  try {
    manager_.Get(run_id);
  } catch (const RunError& e) {
    return Problem(e);
  }
  return std::nullopt;
}

namespace {

// Runs work() and answers with its response or the problem it throws.
std::function<void()> Answering(std::shared_ptr<Responder> shared, std::function<HttpResponse()> work) {
  return [shared, work = std::move(work)] {
    HttpResponse r;
    try {
      r = work();
    } catch (const RunError& e) {
      r = Problem(e);
    } catch (const ApiError& e) {
      r = Problem(e.status(), e.code(), e.what(), e.field());
    } catch (const std::exception& e) {
      r = InternalError(e);
    }
    (*shared)(std::move(r));
  };
}

std::string Lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return std::tolower(c); });
  return out;
}

}  // namespace

bool HostAllowed(std::string_view host, const std::vector<std::string>& allowed) {
  std::string name;
  if (!host.empty() && host.front() == '[') {
    const auto close = host.find(']');
    if (close == std::string_view::npos) return false;
    const std::string literal(host.substr(1, close - 1));
    in6_addr a6{};
    return inet_pton(AF_INET6, literal.c_str(), &a6) == 1;
  }
  const auto colon = host.rfind(':');
  name = Lower(host.substr(0, colon));
  if (name.empty()) return false;
  in_addr a4{};
  if (inet_pton(AF_INET, name.c_str(), &a4) == 1 || name == "localhost") return true;
  return std::any_of(allowed.begin(), allowed.end(), [&](const std::string& a) { return Lower(a) == name; });
}

std::optional<HttpResponse> Api::CheckCaller(const HttpRequest& req, bool mutating) const {
  if (req.version >= 11 && !req.has_host)
    return Problem(400, "missing_host", "HTTP/1.1 requests need a Host header", "Host");
  if (req.has_host && !HostAllowed(req.host, options_.allowed_hosts))
    return Problem(400, "host_not_allowed",
                   "this server answers to IP addresses, localhost and its --allowed-hosts names only", "Host");
  // A browser names the page that sent a request; only the server's own
  // pages may change runs (or open streams).
  if (mutating && !req.origin.empty()) {
    const std::string origin = Lower(req.origin);
    const std::string host = Lower(req.host);
    if (origin != "http://" + host && origin != "https://" + host)
      return Problem(403, "cross_origin", "requests from other sites' pages may not change runs", "Origin");
  }
  return std::nullopt;
}

HttpResponse Api::DeferToFiles(Call& call, std::function<HttpResponse()> work) {
  call.deferred = true;
  auto shared = std::make_shared<Responder>(std::move(*call.done));
  if (!manager_.SubmitFile(Answering(shared, std::move(work))))
    (*shared)(Problem(503, "shutting_down", "the server is shutting down"));
  return {};
}

HttpResponse Api::Defer(Call& call, std::function<HttpResponse()> work) {
  call.deferred = true;
  auto shared = std::make_shared<Responder>(std::move(*call.done));
  const bool queued = manager_.Submit(Answering(shared, std::move(work)));
  if (!queued) (*shared)(Problem(503, "shutting_down", "the server is shutting down"));
  return {};
}

void Api::Handle(const HttpRequest& request, Responder done) {
  HttpResponse r;
  Call call{request, {}, {}, {}, &done};
  try {
    const std::string_view target = request.target;
    const auto qpos = target.find('?');
    const auto path = Decode(target.substr(0, qpos), false);
    if (!path || path->empty() || path->front() != '/')
      throw ApiError(400, "bad_target", "the request target is not a valid path", "path");
    const bool mutating = request.method != "GET" && request.method != "HEAD" && request.method != "OPTIONS";
    if (auto refusal = CheckCaller(request, mutating)) {
      done(std::move(*refusal));
      return;
    }
    call.path = *path;
    if (qpos != std::string_view::npos) {
      std::string_view q = target.substr(qpos + 1);
      while (!q.empty()) {
        const auto amp = q.find('&');
        const std::string_view kv = q.substr(0, amp);
        const auto eq = kv.find('=');
        const auto k = Decode(kv.substr(0, eq), true);
        const auto v = Decode(eq == std::string_view::npos ? std::string_view{} : kv.substr(eq + 1), true);
        if (!k || !v) throw ApiError(400, "bad_query", "malformed query string", "query");
        call.query.emplace_back(*k, *v);
        q = amp == std::string_view::npos ? std::string_view{} : q.substr(amp + 1);
      }
    }
    r = Dispatch(call);
  } catch (const ApiError& e) {
    r = Problem(e.status(), e.code(), e.what(), e.field());
  } catch (const RunError& e) {
    r = Problem(e);
  } catch (const std::exception& e) {
    r = InternalError(e);
  }
  if (!call.deferred) done(std::move(r));
}

HttpResponse Api::Dispatch(Call& call) {
  const HttpRequest& req = call.request;
  const std::string method = req.method == "HEAD" ? "GET" : req.method;
  const bool under_api = call.path == kApi || call.path.starts_with(std::string(kApi) + "/");
  const bool mutating = method == "POST" || method == "DELETE" || method == "PUT" || method == "PATCH";
  if (under_api && mutating && !options_.token.empty() && req.authorization != "Bearer " + options_.token) {
    HttpResponse r = Problem(401, "unauthorized", "this endpoint needs 'Authorization: Bearer <token>'",
                             "Authorization");
    r.headers.emplace_back("WWW-Authenticate", "Bearer");
    return r;
  }
  const auto parts = Split(call.path);
  std::string allow;
  for (const Route& route : Routes()) {
    const auto pattern = Split(route.pattern);
    if (pattern.size() != parts.size()) continue;
    std::vector<std::string> params;
    bool match = true;
    for (std::size_t i = 0; i < parts.size() && match; ++i) {
      if (pattern[i].front() == '{') params.push_back(parts[i]);
      else match = pattern[i] == parts[i];
    }
    if (!match) continue;
    if (method == route.method) {
      call.params = std::move(params);
      return (this->*route.handler)(call);
    }
    allow += allow.empty() ? "" : ", ";
    allow += std::string_view(route.method) == "GET" ? "GET, HEAD" : route.method;
  }
  if (!allow.empty()) return MethodNotAllowed(allow);
  if (under_api) throw ApiError(404, "not_found", "no endpoint " + call.path, "path");
  return Static(req, call.path);
}

HttpResponse Api::Health(Call&) { return Json(200, {{"status", "ok"}}); }

HttpResponse Api::OpenApi(Call&) {
  HttpResponse r;
  r.body = OpenApiDocument();
  return r;
}

namespace {
json ScenarioJson(const engine::ScenarioInfo& s) {
  return {{"name", s.name},
          {"description", s.description},
          {"default_config", s.default_config},
          {"default_budget", s.default_budget},
          {"key_fields", s.key_fields},
          {"choices", s.choices},
          {"field_help", s.field_help}};
}
}  // namespace

HttpResponse Api::ListScenarios(Call&) {
  json list = json::array();
  for (const auto& s : manager_.scenarios()) list.push_back(ScenarioJson(s));
  return Json(200, list);
}

HttpResponse Api::GetScenario(Call& call) {
  for (const auto& s : manager_.scenarios())
    if (s.name == call.param(0)) return Json(200, ScenarioJson(s));
  throw ApiError(404, "scenario_not_found", "no scenario named '" + call.param(0) + "'", "scenario");
}

HttpResponse Api::ListRuns(Call&) {
  json list = json::array();
  for (const RunView& v : manager_.List()) list.push_back(RunJson(v));
  return Json(200, list);
}

HttpResponse Api::GetRun(Call& call) {
  const RunDetail d = manager_.Get(call.param(0));
  json j = RunJson(d.view);
  j["config"] = d.config;
  j["request"] = {{"config", d.request_config}, {"budget", d.request_budget}};
  return Json(200, j);
}

HttpResponse Api::DeleteRun(Call& call) {
  const std::string id = call.param(0);
  manager_.Get(id);  // 404 now rather than from the worker
  return Defer(call, [this, id] {
    manager_.Delete(id);
    return NoContent();
  });
}

HttpResponse Api::StopRun(Call& call) {
  const std::string id = call.param(0);
  manager_.Get(id);
  return Defer(call, [this, id] { return Json(202, RunJson(manager_.Stop(id))); });
}

HttpResponse Api::ResumeRun(Call& call) {
  const std::string id = call.param(0);
  manager_.Get(id);
  return Defer(call, [this, id] { return Json(202, RunJson(manager_.Resume(id))); });
}

HttpResponse Api::EvaluateRun(Call& call) {
  const std::string id = call.param(0);
  RequireJsonContent(call.request);
  const json body = ParseBody(call.request.body, options_.max_json_depth);
  if (!body.is_object()) throw ApiError(400, "invalid_type", "the body must be a JSON object", "body");
  for (const auto& [k, v] : body.items())
    if (k != "seed") throw ApiError(400, "unknown_field", "unknown field '" + k + "'", k);
  const RunDetail run = manager_.Get(id);
  const std::uint64_t seed = SeedField(body, "seed", run.view.seed + 1000003u);
  return Defer(call, [this, id, seed] { return Json(200, manager_.Evaluate(id, seed)); });
}

HttpResponse Api::RunMetrics(Call& call) {
  const std::string id = call.param(0);
  const std::string format = QueryValue(call.query, "format", "jsonl");
  if (format != "jsonl" && format != "csv")
    throw ApiError(400, "invalid_value", "format must be jsonl or csv", "format");
  manager_.Get(id);
  // Streamed from the file a chunk at a time, all on the file thread: a
  // long run's table neither stalls the network nor sits in memory.
  return DeferToFiles(call, [this, id, format] {
    HttpResponse r;
    if (format == "csv") {
      r.content_type = "text/csv; charset=utf-8";
      r.source = std::make_shared<CsvSource>(manager_.OpenMetrics(id));
    } else {
      r.content_type = "application/x-ndjson";
      r.source = std::make_shared<JsonlSource>(manager_.OpenMetrics(id));
    }
    return r;
  });
}

HttpResponse Api::RunWeights(Call& call) {
  const std::string id = call.param(0);
  const std::string format = QueryValue(call.query, "format", "safetensors");
  if (format != "safetensors" && format != "json")
    throw ApiError(400, "invalid_value", "format must be safetensors or json", "format");
  manager_.Get(id);
  return Defer(call, [this, id, format] {
    const engine::WeightsExport w = manager_.Weights(id);
    HttpResponse r;
    if (format == "json") {
      r.body = engine::WeightsToJson(w).dump(-1, ' ', false, json::error_handler_t::replace);
    } else {
      r.content_type = "application/octet-stream";
      r.body = engine::WriteSafetensors(w);
      r.headers.emplace_back("Content-Disposition", "attachment; filename=\"" + id + ".safetensors\"");
    }
    return r;
  });
}

HttpResponse Api::RunStreamOverHttp(Call&) {
  return Problem(426, "upgrade_required", "open this endpoint as a WebSocket");
}

HttpResponse Api::CreateRun(Call& call) {
  const HttpRequest& req = call.request;
  RequireJsonContent(req);
  const json body = ParseBody(req.body, options_.max_json_depth);
  if (!body.is_object()) throw ApiError(400, "invalid_type", "the body must be a JSON object", "body");
  RunManager::CreateRequest c;
  for (const auto& [k, v] : body.items()) {
    if (k == "scenario") {
      if (!v.is_string()) throw ApiError(400, "invalid_type", "scenario must be a string", "scenario");
      c.scenario = v.get<std::string>();
    } else if (k == "seed") {
      c.seed = SeedField(body, "seed", 0);
    } else if (k == "config" || k == "budget") {
      if (!v.is_object()) throw ApiError(400, "invalid_type", k + " must be an object", k);
      (k == "config" ? c.config : c.budget) = v;
    } else if (k == "init_weights") {
      if (!v.is_null() && !v.is_string())
        throw ApiError(400, "invalid_type", "init_weights must be a run id (string)", "init_weights");
      if (v.is_string()) c.init_weights = v.get<std::string>();
    } else {
      throw ApiError(400, "unknown_field", "unknown field '" + k + "'", k);
    }
  }
  if (c.scenario.empty()) throw ApiError(400, "missing_field", "scenario is required", "scenario");
  return Defer(call, [this, c] {
    const RunView v = manager_.Create(c);
    HttpResponse r = Json(201, RunJson(v));
    r.headers.emplace_back("Location", std::string(kApi) + "/runs/" + v.id);
    return r;
  });
}

// Every row of several runs, streamed a chunk at a time off the network
// thread: ?ids=a,b,c&format=csv|jsonl.
HttpResponse Api::BulkMetrics(Call& call) {
  const std::string format = QueryValue(call.query, "format", "csv");
  if (format != "jsonl" && format != "csv")
    throw ApiError(400, "invalid_value", "format must be jsonl or csv", "format");
  std::vector<ExportRun> runs;
  const std::string ids = QueryValue(call.query, "ids", "");
  for (std::size_t start = 0; start <= ids.size();) {
    const std::size_t end = std::min(ids.find(',', start), ids.size());
    const std::string id = ids.substr(start, end - start);
    start = end + 1;
    if (id.empty()) continue;
    try {
      const RunManager::MetricsFile f = manager_.MetricsFileOf(id);
      runs.push_back({id, f.path, f.unit_limit});
    } catch (const RunError& e) {
      throw RunError(e.kind(), e.what(), "ids");
    }
  }
  if (runs.empty()) throw ApiError(400, "missing_field", "ids: the run ids, comma separated", "ids");
  HttpResponse r;
  r.content_type = format == "csv" ? "text/csv; charset=utf-8" : "application/x-ndjson";
  r.headers.emplace_back("Content-Disposition", "attachment; filename=\"runs.metrics." + format + "\"");
  r.source = MetricsExport(std::move(runs), format == "csv");
  return r;
}

HttpResponse Api::RunEpisodes(Call& call) {
  const std::string id = call.param(0);
  manager_.Get(id);
  return Defer(call, [this, id] { return Json(200, manager_.Episodes(id)); });
}

HttpResponse Api::RunEpisode(Call& call) {
  const std::string id = call.param(0);
  const std::string& text = call.param(1);
  std::int64_t n = -1;
  if (!text.empty() && text.size() < 12 && std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }))
    n = std::stoll(text);
  if (n < 0) throw ApiError(404, "episode_not_found", "episode numbers are non-negative integers", "n");
  manager_.Get(id);
  return Defer(call, [this, id, n] {
    HttpResponse r;
    r.body = manager_.EpisodeText(id, n);
    return r;
  });
}

HttpResponse Api::ListSweeps(Call&) { return Json(200, sweeps_.List()); }

HttpResponse Api::CreateSweep(Call& call) {
  RequireJsonContent(call.request);
  const json body = ParseBody(call.request.body, options_.max_json_depth);
  if (!body.is_object()) throw ApiError(400, "invalid_type", "the body must be a JSON object", "body");
  return Defer(call, [this, body] {
    const json sweep = sweeps_.Create(body);
    HttpResponse r = Json(201, sweep);
    r.headers.emplace_back("Location", std::string(kApi) + "/sweeps/" + sweep["id"].get<std::string>());
    return r;
  });
}

HttpResponse Api::GetSweep(Call& call) { return Json(200, sweeps_.Get(call.param(0))); }

HttpResponse Api::DeleteSweep(Call& call) {
  const std::string id = call.param(0);
  sweeps_.Get(id);  // 404 now rather than from the worker
  return Defer(call, [this, id] {
    sweeps_.Delete(id);
    HttpResponse r;
    r.status = 204;
    r.content_type.clear();
    return r;
  });
}

HttpResponse Api::Static(const HttpRequest& req, const std::string& path) const {
  if (req.method != "GET" && req.method != "HEAD") return MethodNotAllowed("GET, HEAD");
  if (options_.web_dir.empty()) throw ApiError(404, "not_found", "no static files are served", "path");
  std::string rel = path.substr(1);
  if (rel.empty() || rel.back() == '/') rel += "index.html";
  for (const auto& seg : Split(rel))
    if (seg == ".." || seg == "." || seg.find('\\') != std::string::npos)
      throw ApiError(400, "bad_path", "the path may not contain '.', '..' or '\\' segments", "path");
  std::error_code ec;
  const fs::path root = fs::canonical(options_.web_dir, ec);
  if (ec) throw ApiError(404, "not_found", "no static files are served", "path");
  fs::path file = fs::weakly_canonical(root / rel, ec);
  if (!ec && fs::is_directory(file)) file /= "index.html";
  const auto [rit, fit] = std::mismatch(root.begin(), root.end(), file.begin(), file.end());
  if (ec || rit != root.end() || !fs::is_regular_file(file, ec))
    throw ApiError(404, "not_found", "no file " + path, "path");
  const auto bytes = ReadFile(file);
  if (!bytes) throw ApiError(404, "not_found", "no file " + path, "path");
  HttpResponse r;
  r.content_type = std::string(MimeType(file.string()));
  r.body = *bytes;
  r.headers.emplace_back("Cache-Control", "no-cache");
  return r;
}

HttpResponse Api::PrometheusText(Call&) {
  const ManagerStats s = manager_.Stats();
  {
    std::lock_guard lock(rate_mu_);
    const auto now = std::chrono::steady_clock::now();
    if (last_scrape_ != std::chrono::steady_clock::time_point{}) {
      const double dt = std::chrono::duration<double>(now - last_scrape_).count();
      if (dt > 0) episodes_per_s_ = static_cast<double>(s.episodes_total - last_episodes_) / dt;
    }
    last_scrape_ = now;
    last_episodes_ = s.episodes_total;
  }
  std::string out;
  out += "# HELP spikefly_runs Runs by status.\n# TYPE spikefly_runs gauge\n";
  for (const auto& [status, n] : s.runs_by_status) out += "spikefly_runs{status=\"" + status + "\"} " + std::to_string(n) + "\n";
  AppendMetric(out, "spikefly_training_units_per_second", "gauge",
               "Training units (iterations or episode batches) per second, summed over running runs.", s.units_per_s);
  AppendMetric(out, "spikefly_training_units_total", "counter", "Training units done since start.",
               static_cast<double>(s.units_total));
  AppendMetric(out, "spikefly_episodes_total", "counter", "Episode events reported by trainers since start.",
               static_cast<double>(s.episodes_total));
  AppendMetric(out, "spikefly_episodes_per_second", "gauge", "Episodes per second since the previous scrape.",
               episodes_per_s_);
  AppendMetric(out, "spikefly_stream_events_total", "counter", "Trainer stream events received.",
               static_cast<double>(s.events_total));
  AppendMetric(out, "spikefly_stream_events_dropped_total", "counter", "Trainer stream events dropped by the rate limit.",
               static_cast<double>(s.events_dropped_total));
  AppendMetric(out, "spikefly_http_connections", "gauge", "Open HTTP connections.",
               static_cast<double>(stats_.http_connections.load()));
  AppendMetric(out, "spikefly_ws_connections", "gauge", "Open WebSocket streams.",
               static_cast<double>(stats_.ws_connections.load()));
  AppendMetric(out, "spikefly_ws_queued_bytes", "gauge", "Bytes waiting in WebSocket send queues.",
               static_cast<double>(stats_.ws_queued_bytes.load()));
  AppendMetric(out, "spikefly_ws_dropped_clients_total", "counter", "WebSocket clients dropped for not reading.",
               static_cast<double>(stats_.ws_dropped_total.load()));
  AppendMetric(out, "spikefly_http_requests_total", "counter", "HTTP requests answered.",
               static_cast<double>(stats_.requests_total.load()));
  AppendMetric(out, "spikefly_ws_abusive_clients_total", "counter",
               "WebSocket clients closed for sending a message over the inbound limit.",
               static_cast<double>(stats_.ws_abusive_total.load()));
  AppendMetric(out, "spikefly_accept_backoffs_total", "counter",
               "Pauses of accept for lack of file descriptors.", static_cast<double>(stats_.accept_backoffs_total.load()));
  AppendMetric(out, "spikefly_checkpoints_total", "counter", "Checkpoints written since start.",
               static_cast<double>(s.checkpoints_total));
  AppendMetric(out, "spikefly_checkpoint_seconds_total", "counter", "Time spent making and writing checkpoints.",
               s.checkpoint_seconds_total);
  HttpResponse r;
  r.content_type = "text/plain; version=0.0.4; charset=utf-8";
  r.body = std::move(out);
  return r;
}

std::string_view MimeType(std::string_view path) {
  const auto dot = path.rfind('.');
  const std::string_view ext = dot == std::string_view::npos ? std::string_view{} : path.substr(dot);
  static constexpr std::pair<std::string_view, std::string_view> kTypes[] = {
      {".html", "text/html; charset=utf-8"}, {".htm", "text/html; charset=utf-8"},
      {".css", "text/css; charset=utf-8"},   {".js", "text/javascript; charset=utf-8"},
      {".mjs", "text/javascript; charset=utf-8"}, {".json", "application/json"},
      {".svg", "image/svg+xml"},             {".png", "image/png"},
      {".jpg", "image/jpeg"},                {".jpeg", "image/jpeg"},
      {".gif", "image/gif"},                 {".ico", "image/x-icon"},
      {".wasm", "application/wasm"},         {".txt", "text/plain; charset=utf-8"},
      {".map", "application/json"},          {".woff2", "font/woff2"},
      {".woff", "font/woff"},                {".csv", "text/csv; charset=utf-8"},
  };
  for (const auto& [e, t] : kTypes)
    if (e == ext) return t;
  return "application/octet-stream";
}

}  // namespace spikefly::server
