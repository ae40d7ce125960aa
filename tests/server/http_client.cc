#include "tests/server/http_client.h"

#include <algorithm>
#include <array>
#include <functional>
#include <cctype>
#include <chrono>
#include <stdexcept>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

namespace spikefly::testing {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

std::chrono::milliseconds Ms(double s) { return std::chrono::milliseconds(static_cast<long long>(s * 1000)); }

tcp::endpoint Local(unsigned short port) { return {net::ip::make_address("127.0.0.1"), port}; }

}  // namespace

Response Request(unsigned short port, const std::string& method, const std::string& target, const std::string& body,
                 const std::map<std::string, std::string>& headers, double timeout_s) {
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  Response out;
  beast::error_code ec;
  stream.expires_after(Ms(timeout_s));
  stream.connect(Local(port), ec);
  if (ec) return out;
  http::request<http::string_body> req;
  req.method_string(method);
  req.target(target);
  req.version(11);
  req.set(http::field::host, "127.0.0.1");
  if (!body.empty()) req.set(http::field::content_type, "application/json");
  for (const auto& [k, v] : headers) req.set(k, v);
  req.body() = body;
  req.prepare_payload();
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(1u << 30);
  if (method == "HEAD") parser.skip(true);
  bool done = false;
  http::async_write(stream, req, [&](beast::error_code wec, std::size_t) {
    // Read even after a failed write: the server may answer (413) and close.
    (void)wec;
    http::async_read(stream, buffer, parser, [&](beast::error_code rec, std::size_t) {
      ec = rec;
      done = true;
    });
  });
  ioc.run();
  if (!done || ec) return out;
  const auto& res = parser.get();
  out.status = static_cast<int>(res.result_int());
  for (const auto& f : res) {
    std::string name(f.name_string());
    std::transform(name.begin(), name.end(), name.begin(), [](unsigned char c) { return std::tolower(c); });
    out.headers[name] = std::string(f.value());
  }
  out.body = res.body();
  return out;
}

std::string RawExchange(unsigned short port, const std::string& bytes, double timeout_s) {
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.expires_after(Ms(timeout_s));
  beast::error_code ec;
  stream.connect(Local(port), ec);
  if (ec) return {};
  std::string got;
  std::array<char, 4096> buf{};
  std::function<void()> read = [&] {
    stream.async_read_some(net::buffer(buf), [&](beast::error_code rec, std::size_t n) {
      got.append(buf.data(), n);
      if (!rec) read();
    });
  };
  net::async_write(stream, net::buffer(bytes), [&](beast::error_code, std::size_t) { read(); });
  ioc.run();
  return got;
}

struct WsClient::Impl {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
  beast::flat_buffer buffer;
  bool closed = false;
};

WsClient::WsClient(unsigned short port, const std::string& target) : impl_(std::make_unique<Impl>()) {
  auto& lowest = beast::get_lowest_layer(impl_->ws);
  lowest.expires_after(std::chrono::seconds(10));
  lowest.connect(Local(port));
  impl_->ws.handshake("127.0.0.1", target);
  lowest.expires_never();
}

WsClient::~WsClient() {
  beast::error_code ec;
  beast::get_lowest_layer(impl_->ws).socket().close(ec);
}

std::optional<nlohmann::json> WsClient::Read(double timeout_s) {
  if (impl_->closed) return std::nullopt;
  bool done = false;
  beast::error_code ec;
  impl_->buffer.clear();
  impl_->ws.async_read(impl_->buffer, [&](beast::error_code rec, std::size_t) {
    ec = rec;
    done = true;
  });
  impl_->ioc.restart();
  impl_->ioc.run_for(Ms(timeout_s));
  if (!done) {
    // Give up on this stream: a cancelled WebSocket read leaves it unusable.
    beast::error_code cec;
    beast::get_lowest_layer(impl_->ws).socket().close(cec);
    impl_->ioc.restart();
    impl_->ioc.run();
    impl_->closed = true;
    return std::nullopt;
  }
  if (ec) {
    impl_->closed = true;
    return std::nullopt;
  }
  return nlohmann::json::parse(beast::buffers_to_string(impl_->buffer.data()), nullptr, false);
}

bool WsClient::closed() const { return impl_->closed; }

int WsClient::close_code() const { return static_cast<int>(impl_->ws.reason().code); }

std::string WsClient::close_reason() const { return std::string(impl_->ws.reason().reason.c_str()); }

bool WsClient::SendFrame(const std::string& bytes, bool fin) {
  beast::error_code ec;
  impl_->ws.text(true);
  beast::get_lowest_layer(impl_->ws).expires_after(std::chrono::seconds(5));
  impl_->ws.write_some(fin, net::buffer(bytes), ec);
  beast::get_lowest_layer(impl_->ws).expires_never();
  return !ec;
}

struct StalledWsClient::Impl {
  net::io_context ioc;
  websocket::stream<beast::tcp_stream> ws{ioc};
};

StalledWsClient::StalledWsClient(unsigned short port, const std::string& target) : impl_(std::make_unique<Impl>()) {
  auto& sock = beast::get_lowest_layer(impl_->ws).socket();
  sock.open(tcp::v4());
  sock.set_option(net::socket_base::receive_buffer_size(4096));
  sock.connect(Local(port));
  impl_->ws.handshake("127.0.0.1", target);
  // From here on nothing reads this socket.
}

StalledWsClient::~StalledWsClient() {
  beast::error_code ec;
  beast::get_lowest_layer(impl_->ws).socket().close(ec);
}

}  // namespace spikefly::testing
