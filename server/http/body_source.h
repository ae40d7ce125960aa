// The one streamed-body interface: a response body made a chunk at a time
// off the network thread (on the run manager's file thread, see
// Api::Offload), sent with chunked encoding.
#ifndef SPIKEFLY_SERVER_HTTP_BODY_SOURCE_H_
#define SPIKEFLY_SERVER_HTTP_BODY_SOURCE_H_

#include <string>

namespace spikefly::server {

class BodySource {
 public:
  virtual ~BodySource() = default;
  // The next chunk; empty at the end. Throws on a read error (the
  // connection is then closed, the response incomplete).
  virtual std::string Next() = 0;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_HTTP_BODY_SOURCE_H_
