// Blocking HTTP and WebSocket clients over real sockets for the server tests
// (Boost.Beast inside http_client.cc only, so the tests compile fast).
#ifndef SPIKEFLY_TESTS_SERVER_HTTP_CLIENT_H_
#define SPIKEFLY_TESTS_SERVER_HTTP_CLIENT_H_

#include <map>
#include <memory>
#include <optional>
#include <string>

#include <nlohmann/json.hpp>

namespace spikefly::testing {

struct Response {
  int status = 0;  // 0: no answer (connection failed or closed)
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
  nlohmann::json Json() const { return nlohmann::json::parse(body, nullptr, false); }
  std::string Header(const std::string& name) const {
    const auto it = headers.find(name);
    return it == headers.end() ? std::string() : it->second;
  }
};

// One request on a fresh connection to 127.0.0.1:port.
Response Request(unsigned short port, const std::string& method, const std::string& target,
                 const std::string& body = {}, const std::map<std::string, std::string>& headers = {},
                 double timeout_s = 20.0);

// Writes raw bytes, then reads whatever comes until the server closes or
// the timeout; returns it (empty if nothing).
std::string RawExchange(unsigned short port, const std::string& bytes, double timeout_s);

// A WebSocket client that reads.
class WsClient {
 public:
  WsClient(unsigned short port, const std::string& target);
  ~WsClient();
  // The next text message, or nullopt on timeout or close.
  std::optional<nlohmann::json> Read(double timeout_s);
  bool closed() const;
  // The close frame the server sent (code 0 if none).
  int close_code() const;
  std::string close_reason() const;
  // Sends `bytes` as one frame of a text message, the last one if `fin`.
  // False if the write failed (the server closed).
  bool SendFrame(const std::string& bytes, bool fin);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// A WebSocket client that completes the handshake and then never reads,
// with a small receive buffer so the server's writes back up quickly.
class StalledWsClient {
 public:
  StalledWsClient(unsigned short port, const std::string& target);
  ~StalledWsClient();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace spikefly::testing

#endif  // SPIKEFLY_TESTS_SERVER_HTTP_CLIENT_H_
