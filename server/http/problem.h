// A user-facing error: an HTTP status, a stable machine-readable code, the
// offending field (if any) and a human detail. The API layer turns it into an
// application/problem+json response (RFC 9457).
#ifndef SPIKEFLY_SERVER_HTTP_PROBLEM_H_
#define SPIKEFLY_SERVER_HTTP_PROBLEM_H_

#include <stdexcept>
#include <string>

namespace spikefly::server {

class ApiError : public std::runtime_error {
 public:
  ApiError(int status, std::string code, std::string detail, std::string field = {})
      : std::runtime_error(detail), status_(status), code_(std::move(code)), field_(std::move(field)) {}

  int status() const { return status_; }
  const std::string& code() const { return code_; }
  const std::string& field() const { return field_; }

 private:
  int status_;
  std::string code_;
  std::string field_;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_HTTP_PROBLEM_H_
