// The server's and the CLI's one way of writing the wall clock (UTC): the
// ISO 8601 times of run.json, status.json and sweep.json, and the compact
// stamp that run and sweep ids start with.
#ifndef SPIKEFLY_SERVER_RUNS_UTC_TIME_H_
#define SPIKEFLY_SERVER_RUNS_UTC_TIME_H_

#include <ctime>
#include <string>

namespace spikefly::server {

// ISO 8601 UTC to the second, e.g. 2026-12-14T21:00:00Z.
std::string UtcIso(std::time_t t);
inline std::string NowIso() { return UtcIso(std::time(nullptr)); }

// The same instant as YYYYMMDD-HHMMSS, e.g. 20261214-210000 (ids).
std::string UtcStamp(std::time_t t);
inline std::string NowStamp() { return UtcStamp(std::time(nullptr)); }

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_UTC_TIME_H_
