// The network side: one Boost.Beast listener serving HTTP/1.1 and WebSocket
// on one port, with its own I/O threads (never the training workers). Every
// session has a read/write timeout, a header and a body limit; every stream
// client a bounded send queue. This header includes no Beast.
#ifndef SPIKEFLY_SERVER_HTTP_SERVER_H_
#define SPIKEFLY_SERVER_HTTP_SERVER_H_

#include <cstddef>
#include <memory>
#include <string>

#include "server/http/api.h"

namespace spikefly::server {

struct ServerOptions {
  std::string host = "127.0.0.1";                 // address to bind
  unsigned short port = 8080;                     // 0 picks a free port
  int io_threads = 1;                             // network threads
  std::size_t body_limit_bytes = 1u << 20;        // larger request bodies get 413
  std::size_t header_limit_bytes = 16u << 10;     // larger request headers get 431
  double request_timeout_s = 30.0;                // to read a request or write a response (also keep-alive idle)
  std::size_t ws_queue_limit_bytes = 1u << 20;    // a stream client with more queued is dropped
  std::size_t max_connections = 1024;             // HTTP + WebSocket; further connections are closed at once (capped from RLIMIT_NOFILE)
  std::size_t ws_send_buffer_bytes = 64u << 10;   // kernel send buffer of a stream socket (so the queue bound holds)
  std::size_t ws_inbound_limit_bytes = 4096;      // a stream client's message may be this long; longer closes it (1009)
  double accept_backoff_s = 0.1;                  // out of file descriptors: wait this long before accepting again
};

class Server {
 public:
  Server(Api& api, ServerStats& stats, ServerOptions options);
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  // Binds, listens and starts the I/O threads. Throws std::runtime_error if
  // the address cannot be bound.
  void Start();
  // The bound port (useful with port 0) and "http://host:port".
  unsigned short port() const;
  // max_connections as used: lowered at Start to the descriptor limit
  // (RLIMIT_NOFILE) minus a reserve for files, if that is smaller.
  std::size_t max_connections() const;
  std::string url() const;
  // Stops accepting, closes every connection and joins the I/O threads.
  void Stop();

  struct Impl;  // opaque; named by the session classes in server.cc

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_HTTP_SERVER_H_
