// Modelled on Boost.Beast's advanced_server (timeouts, limits, HTTP and
// WebSocket on one port) and websocket chat-multi (per-client send queue).
#include "server/http/server.h"

#include <sys/resource.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <deque>
#include <list>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <thread>
#include <vector>

#include <boost/asio/dispatch.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/version.hpp>
#include <boost/beast/websocket.hpp>

namespace spikefly::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

constexpr const char* kServerName = "spikefly/0.1";

std::chrono::milliseconds Ms(double seconds) {
  return std::chrono::milliseconds(static_cast<std::int64_t>(seconds * 1000.0));
}

// What the server needs to close a session at shutdown.
class Session {
 public:
  virtual ~Session() = default;
  virtual void Close() = 0;
};

}  // namespace

struct Server::Impl {
  Impl(Api& a, ServerStats& s, ServerOptions o)
      : api(a), stats(s), options(std::move(o)), acceptor(ioc), backoff(ioc) {}

  void Track(const std::shared_ptr<Session>& s) {
    std::lock_guard lock(sessions_mu);
    sessions.remove_if([](const std::weak_ptr<Session>& w) { return w.expired(); });
    sessions.push_back(s);
  }
  void Accept();

  Api& api;
  ServerStats& stats;
  ServerOptions options;
  net::io_context ioc;
  tcp::acceptor acceptor;
  net::steady_timer backoff;  // out of descriptors: the pause before the next accept
  bool told_out_of_fds = false;
  std::optional<net::executor_work_guard<net::io_context::executor_type>> work;
  std::vector<std::thread> threads;
  std::mutex sessions_mu;
  std::list<std::weak_ptr<Session>> sessions;
  unsigned short bound_port = 0;
  bool started = false;
};

namespace {

// One WebSocket client of a run's stream. Messages come from training
// threads through Offer(), which only counts bytes and posts to this
// session's strand; a client whose queue would exceed the limit is dropped.
class WsSession : public Session, public StreamClient, public std::enable_shared_from_this<WsSession> {
 public:
  WsSession(tcp::socket&& socket, Server::Impl& srv, std::string run_id)
      : ws_(std::move(socket)), srv_(srv), run_id_(std::move(run_id)) {
    srv_.stats.ws_connections.fetch_add(1);
  }
  ~WsSession() override {
    srv_.stats.ws_connections.fetch_sub(1);
    srv_.stats.ws_queued_bytes.fetch_sub(static_cast<std::int64_t>(queued_bytes_.load()));
  }

  void Run(http::request<http::string_body> req) {
    ws_.set_option(websocket::stream_base::timeout::suggested(beast::role_type::server));
    ws_.set_option(websocket::stream_base::decorator(
        [](websocket::response_type& res) { res.set(http::field::server, kServerName); }));
    // Streams go server -> client; a client has little to say. A longer
    // message (or an unfinished one growing past this) closes it with 1009.
    ws_.read_message_max(srv_.options.ws_inbound_limit_bytes);
    // A small kernel buffer: a client that stops reading backs up into our
    // counted queue (and is dropped at its bound) within a second, instead
    // of into megabytes of autotuned socket buffer.
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().set_option(
        net::socket_base::send_buffer_size(static_cast<int>(srv_.options.ws_send_buffer_bytes)), ec);
    ws_.async_accept(req, beast::bind_front_handler(&WsSession::OnAccept, shared_from_this()));
  }

  bool Offer(std::shared_ptr<const std::string> message) override {
    if (closed_.load()) return false;
    const std::size_t n = message->size();
    const std::size_t before = queued_bytes_.fetch_add(n);
    if (before > 0 && before + n > srv_.options.ws_queue_limit_bytes) {
      queued_bytes_.fetch_sub(n);
      if (!closed_.exchange(true)) {
        srv_.stats.ws_dropped_total.fetch_add(1);
        net::post(ws_.get_executor(), [self = shared_from_this()] { self->Abort(); });
      }
      return false;
    }
    srv_.stats.ws_queued_bytes.fetch_add(static_cast<std::int64_t>(n));
    net::post(ws_.get_executor(), [self = shared_from_this(), m = std::move(message)]() mutable {
      self->queue_.push_back(std::move(m));
      if (self->closed_) return self->Drop();
      if (self->open_ && !self->writing_) self->DoWrite();
    });
    return true;
  }

  void Close() override {
    net::post(ws_.get_executor(), [self = shared_from_this()] { self->Abort(); });
  }

  void Finish(const std::string& reason) override {
    net::post(ws_.get_executor(), [self = shared_from_this(), reason] {
      self->finish_reason_ = reason;
      if (self->open_ && !self->writing_ && self->queue_.empty()) self->DoFinish();
    });
  }

 private:
  // A normal close (1000) once everything queued is written.
  void DoFinish() {
    if (finishing_ || closed_.exchange(true)) return;
    finishing_ = true;
    ws_.async_close(websocket::close_reason(websocket::close_code::normal, *finish_reason_),
                    [self = shared_from_this()](beast::error_code) { self->Fail(); });
  }

  void OnAccept(beast::error_code ec) {
    if (ec) return Fail();
    open_ = true;
    try {
      srv_.api.manager().Subscribe(run_id_, shared_from_this());
    } catch (const std::exception&) {
      ws_.async_close(websocket::close_reason(websocket::close_code::policy_error, "unknown run"),
                      [self = shared_from_this()](beast::error_code) { self->Fail(); });
      return;
    }
    if (!queue_.empty() && !writing_) DoWrite();
    else if (finish_reason_) DoFinish();
    DoRead();
  }

  void DoRead() {
    ws_.async_read(buffer_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec == websocket::error::message_too_big) self->srv_.stats.ws_abusive_total.fetch_add(1);
      if (ec) return self->Fail();
      self->buffer_.consume(self->buffer_.size());  // clients have nothing to say yet
      self->DoRead();
    });
  }

  void DoWrite() {
    writing_ = true;
    ws_.text(true);
    ws_.async_write(net::buffer(*queue_.front()), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      self->writing_ = false;
      if (ec) return self->Fail();
      self->Sent();
      if (self->closed_) return self->Drop();
      if (!self->queue_.empty()) self->DoWrite();
      else if (self->finish_reason_) self->DoFinish();
    });
  }

  void Sent() {
    const auto n = queue_.front()->size();
    queue_.pop_front();
    queued_bytes_.fetch_sub(n);
    srv_.stats.ws_queued_bytes.fetch_sub(static_cast<std::int64_t>(n));
  }

  void Abort() {
    closed_ = true;
    beast::error_code ec;
    beast::get_lowest_layer(ws_).socket().shutdown(tcp::socket::shutdown_both, ec);
    beast::get_lowest_layer(ws_).socket().close(ec);
    Fail();
  }

  void Fail() {
    closed_ = true;
    if (!unsubscribed_) {
      unsubscribed_ = true;
      srv_.api.manager().Unsubscribe(run_id_, this);
    }
    Drop();
  }

  // Frees the queue, except a message a write still reads from; the session
  // object ends when its last handler has run.
  void Drop() {
    while (queue_.size() > (writing_ ? 1u : 0u)) {
      const auto n = queue_.back()->size();
      queue_.pop_back();
      queued_bytes_.fetch_sub(n);
      srv_.stats.ws_queued_bytes.fetch_sub(static_cast<std::int64_t>(n));
    }
  }

  websocket::stream<beast::tcp_stream> ws_;
  Server::Impl& srv_;
  std::string run_id_;
  beast::flat_buffer buffer_;
  std::deque<std::shared_ptr<const std::string>> queue_;  // on the strand only
  std::atomic<std::size_t> queued_bytes_{0};               // queue_ plus posted messages
  std::atomic<bool> closed_{false};
  bool open_ = false;     // handshake done
  bool writing_ = false;  // an async_write is in flight
  bool unsubscribed_ = false;
  bool finishing_ = false;                   // async_close started
  std::optional<std::string> finish_reason_;  // close normally once the queue is empty
};

// One HTTP connection: reads a request (with limits and a timeout), hands
// it to the Api, writes the answer, repeats while keep-alive.
class HttpSession : public Session, public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(tcp::socket&& socket, Server::Impl& srv) : stream_(std::move(socket)), srv_(srv) {
    srv_.stats.http_connections.fetch_add(1);
  }
  ~HttpSession() override { srv_.stats.http_connections.fetch_sub(1); }

  void Run() {
    net::dispatch(stream_.get_executor(), beast::bind_front_handler(&HttpSession::DoRead, shared_from_this()));
  }

  void Close() override {
    net::post(stream_.get_executor(), [self = shared_from_this()] {
      beast::error_code ec;
      self->stream_.socket().shutdown(tcp::socket::shutdown_both, ec);
      self->stream_.close();
    });
  }

 private:
  void DoRead() {
    parser_.emplace();
    parser_->body_limit(srv_.options.body_limit_bytes);
    parser_->header_limit(static_cast<std::uint32_t>(srv_.options.header_limit_bytes));
    stream_.expires_after(Ms(srv_.options.request_timeout_s));
    http::async_read_header(stream_, buffer_, *parser_,
                            beast::bind_front_handler(&HttpSession::OnHeader, shared_from_this()));
  }

  // curl and others send "Expect: 100-continue" before a body over 1 KiB
  // and wait a second for the go-ahead; give it at once (limits already apply).
  void OnHeader(beast::error_code ec, std::size_t) {
    if (ec) return OnRead(ec, 0);
    // RFC 9112 6.1: a request whose last transfer coding is not chunked
    // has no knowable length.
    if (parser_->get().count(http::field::transfer_encoding) != 0 && !parser_->chunked())
      return WriteProblem(400, "bad_request", "Transfer-Encoding other than chunked is not supported");
    if (beast::iequals(parser_->get()[http::field::expect], "100-continue") && !parser_->is_done()) {
      auto cont = std::make_shared<http::response<http::empty_body>>(http::status::continue_, parser_->get().version());
      return http::async_write(stream_, *cont, [self = shared_from_this(), cont](beast::error_code wec, std::size_t) {
        if (wec) return self->DoClose();
        self->ReadBody();
      });
    }
    ReadBody();
  }

  void ReadBody() {
    http::async_read(stream_, buffer_, *parser_, beast::bind_front_handler(&HttpSession::OnRead, shared_from_this()));
  }

  void OnRead(beast::error_code ec, std::size_t) {
    if (ec == http::error::end_of_stream || ec == net::error::eof) return DoClose();
    if (ec) {
      if (ec == http::error::body_limit)
        return WriteProblem(413, "body_too_large",
                            "request bodies are limited to " + std::to_string(srv_.options.body_limit_bytes) + " bytes");
      if (ec == http::error::header_limit)
        return WriteProblem(431, "headers_too_large",
                            "request headers are limited to " + std::to_string(srv_.options.header_limit_bytes) + " bytes");
      if (ec.category() == http::make_error_code(http::error::bad_target).category() &&
          ec != http::error::partial_message)
        return WriteProblem(400, "bad_request", "malformed HTTP request: " + ec.message());
      return DoClose();  // timeout, reset, abort: nobody to answer
    }
    auto& req = parser_->get();
    HttpRequest r;
    r.method = std::string(req.method_string());
    r.target = std::string(req.target());
    r.content_type = std::string(req[http::field::content_type]);
    r.authorization = std::string(req[http::field::authorization]);
    r.version = req.version();
    r.has_host = req.count(http::field::host) != 0;
    r.host = std::string(req[http::field::host]);
    r.origin = std::string(req[http::field::origin]);
    head_ = req.method() == http::verb::head;
    keep_alive_ = req.keep_alive();
    version_ = req.version();
    if (websocket::is_upgrade(req)) {
      const auto run_id = Api::StreamRunId(req.target());
      if (!run_id) return Write(Problem(404, "not_found", "WebSocket is served at /api/v1/runs/{id}/stream only"), false);
      if (auto refusal = srv_.api.CheckStream(r, *run_id)) return Write(std::move(*refusal), false);
      stream_.expires_never();
      auto ws = std::make_shared<WsSession>(stream_.release_socket(), srv_, *run_id);
      srv_.Track(ws);
      ws->Run(parser_->release());
      return;
    }
    r.body = std::move(req.body());
    srv_.api.Handle(r, [self = shared_from_this()](HttpResponse res) {
      // May run on a training thread: hop back to this connection's strand.
      net::post(self->stream_.get_executor(),
                [self, res = std::move(res)]() mutable { self->Write(std::move(res), self->keep_alive_); });
    });
  }

  void WriteProblem(int status, const std::string& code, const std::string& detail) {
    version_ = 11;
    head_ = false;
    Write(Problem(status, code, detail), false);
  }

  void Write(HttpResponse r, bool keep_alive) {
    srv_.stats.requests_total.fetch_add(1);
    if (r.status >= 500) srv_.stats.server_errors_total.fetch_add(1);
    else if (r.status >= 400) srv_.stats.client_errors_total.fetch_add(1);
    if (r.source) return WriteStreamed(std::move(r), keep_alive);
    auto res = std::make_shared<http::response<http::string_body>>(static_cast<http::status>(r.status), version_);
    res->set(http::field::server, kServerName);
    if (!r.content_type.empty()) res->set(http::field::content_type, r.content_type);
    for (const auto& [k, v] : r.headers) res->set(k, v);
    res->keep_alive(keep_alive);
    const std::size_t length = r.body.size();
    if (!head_) res->body() = std::move(r.body);
    if (r.status != 204 && r.status != 304) res->content_length(length);
    res_ = res;
    stream_.expires_after(Ms(srv_.options.request_timeout_s));
    http::async_write(stream_, *res, [self = shared_from_this(), keep_alive](beast::error_code ec, std::size_t) {
      self->res_.reset();
      if (ec || !keep_alive) return self->DoClose();
      self->DoRead();
    });
  }

  // A body from a BodySource: the header, then one chunk per Next() (run on
  // the file thread, written from this strand), then the last chunk.
  void WriteStreamed(HttpResponse r, bool keep_alive) {
    auto res = std::make_shared<http::response<http::empty_body>>(static_cast<http::status>(r.status), version_);
    res->set(http::field::server, kServerName);
    if (!r.content_type.empty()) res->set(http::field::content_type, r.content_type);
    for (const auto& [k, v] : r.headers) res->set(k, v);
    res->keep_alive(keep_alive);
    res->chunked(true);
    auto sr = std::make_shared<http::response_serializer<http::empty_body>>(*res);
    stream_.expires_after(Ms(srv_.options.request_timeout_s));
    http::async_write_header(stream_, *sr, [self = shared_from_this(), res, sr, src = r.source,
                                            keep_alive](beast::error_code ec, std::size_t) {
      if (ec) return self->DoClose();
      if (self->head_) return keep_alive ? self->DoRead() : self->DoClose();
      self->NextChunk(src, keep_alive);
    });
  }

  void NextChunk(const std::shared_ptr<BodySource>& src, bool keep_alive) {
    auto self = shared_from_this();
    const bool queued = srv_.api.Offload([self, src, keep_alive] {
      std::optional<std::string> chunk;
      try {
        chunk = src->Next();
      } catch (const std::exception& e) {
        std::fprintf(stderr, "spikefly: streamed response cut short: %s\n", e.what());
      }
      net::post(self->stream_.get_executor(), [self, src, keep_alive, chunk = std::move(chunk)]() mutable {
        self->WriteChunk(src, keep_alive, std::move(chunk));
      });
    });
    if (!queued) Abort();
  }

  void WriteChunk(const std::shared_ptr<BodySource>& src, bool keep_alive, std::optional<std::string> chunk) {
    if (!chunk) return Abort();  // a read failed: the client sees an incomplete body
    stream_.expires_after(Ms(srv_.options.request_timeout_s));
    if (chunk->empty()) {
      return net::async_write(stream_, http::make_chunk_last(),
                              [self = shared_from_this(), keep_alive](beast::error_code ec, std::size_t) {
                                if (ec || !keep_alive) return self->DoClose();
                                self->DoRead();
                              });
    }
    auto buf = std::make_shared<std::string>(std::move(*chunk));
    net::async_write(stream_, http::make_chunk(net::buffer(*buf)),
                     [self = shared_from_this(), buf, src, keep_alive](beast::error_code ec, std::size_t) {
                       if (ec) return self->DoClose();
                       self->NextChunk(src, keep_alive);
                     });
  }

  void Abort() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_both, ec);
    stream_.close();
  }

  void DoClose() {
    beast::error_code ec;
    stream_.socket().shutdown(tcp::socket::shutdown_send, ec);
  }

  beast::tcp_stream stream_;
  Server::Impl& srv_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  std::shared_ptr<http::response<http::string_body>> res_;
  bool keep_alive_ = false;
  bool head_ = false;
  unsigned version_ = 11;
};

}  // namespace

void Server::Impl::Accept() {
  acceptor.async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (ec == net::error::operation_aborted || !acceptor.is_open()) return;
    if (ec == net::error::no_descriptors || ec == boost::system::errc::too_many_files_open_in_system) {
      // Accepting again at once would fail again at once (a busy loop):
      // pause; the pending connections wait in the listen queue.
      stats.accept_backoffs_total.fetch_add(1);
      if (!told_out_of_fds) {
        told_out_of_fds = true;
        std::fprintf(stderr, "spikefly: out of file descriptors (%s); new connections wait (logged once)\n",
                     ec.message().c_str());
      }
      backoff.expires_after(Ms(options.accept_backoff_s));
      backoff.async_wait([this](beast::error_code wec) {
        if (!wec && acceptor.is_open()) Accept();
      });
      return;
    }
    const auto open = static_cast<std::size_t>(stats.http_connections.load() + stats.ws_connections.load());
    if (!ec && open >= options.max_connections) {
      beast::error_code cec;
      socket.close(cec);
    } else if (!ec) {
      auto s = std::make_shared<HttpSession>(std::move(socket), *this);
      Track(s);
      s->Run();
    }
    Accept();
  });
}

Server::Server(Api& api, ServerStats& stats, ServerOptions options)
    : impl_(std::make_unique<Impl>(api, stats, std::move(options))) {}

Server::~Server() { Stop(); }

void Server::Start() {
  Impl& s = *impl_;
  beast::error_code ec;
  const auto address = net::ip::make_address(s.options.host, ec);
  if (ec) throw std::runtime_error("host: '" + s.options.host + "' is not an IP address");
  const tcp::endpoint ep(address, s.options.port);
  s.acceptor.open(ep.protocol(), ec);
  if (!ec) s.acceptor.set_option(net::socket_base::reuse_address(true), ec);
  if (!ec) s.acceptor.bind(ep, ec);
  if (!ec) s.acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) throw std::runtime_error("cannot listen on " + s.options.host + ":" + std::to_string(s.options.port) + ": " + ec.message());
  s.bound_port = s.acceptor.local_endpoint().port();
  // Every connection is a descriptor: keep the limit below what the process
  // may open, with a reserve for run files, checkpoints and the listener.
  rlimit rl{};
  if (getrlimit(RLIMIT_NOFILE, &rl) == 0 && rl.rlim_cur != RLIM_INFINITY) {
    const auto soft = static_cast<std::size_t>(rl.rlim_cur);
    const std::size_t reserve = std::min<std::size_t>(64, soft / 2);
    const std::size_t cap = std::max<std::size_t>(1, soft - reserve);
    if (s.options.max_connections > cap) {
      std::fprintf(stderr,
                   "spikefly: --max-connections %zu lowered to %zu (file descriptor limit %zu, %zu kept for files)\n",
                   s.options.max_connections, cap, soft, reserve);
      s.options.max_connections = cap;
    }
  }
  s.Accept();
  s.work.emplace(s.ioc.get_executor());
  for (int i = 0; i < std::max(1, s.options.io_threads); ++i) s.threads.emplace_back([&s] { s.ioc.run(); });
  s.started = true;
}

unsigned short Server::port() const { return impl_->bound_port; }

std::size_t Server::max_connections() const { return impl_->options.max_connections; }

std::string Server::url() const {
  return "http://" + impl_->options.host + ":" + std::to_string(impl_->bound_port);
}

void Server::Stop() {
  Impl& s = *impl_;
  if (!s.started) return;
  s.started = false;
  net::post(s.ioc, [&s] {
    beast::error_code ec;
    s.acceptor.close(ec);
    s.backoff.cancel();
  });
  {
    std::lock_guard lock(s.sessions_mu);
    for (auto& w : s.sessions)
      if (auto p = w.lock()) p->Close();
  }
  // Give the sessions a moment to see their sockets close, then stop.
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(2);
  while (std::chrono::steady_clock::now() < deadline &&
         s.stats.http_connections.load() + s.stats.ws_connections.load() > 0)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  s.work.reset();
  s.ioc.stop();
  for (std::thread& t : s.threads) t.join();
  s.threads.clear();
}

}  // namespace spikefly::server
