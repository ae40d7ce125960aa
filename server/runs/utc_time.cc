#include "server/runs/utc_time.h"

namespace spikefly::server {
namespace {

std::string Format(std::time_t t, const char* format) {
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  const std::size_t n = std::strftime(buf, sizeof buf, format, &tm);
  return std::string(buf, n);
}

}  // namespace

std::string UtcIso(std::time_t t) { return Format(t, "%Y-%m-%dT%H:%M:%SZ"); }
std::string UtcStamp(std::time_t t) { return Format(t, "%Y%m%d-%H%M%S"); }

}  // namespace spikefly::server
