// What can go wrong with a request about runs, as the run manager sees it:
// a kind (the API layer maps each to an HTTP status and a stable code), the
// offending field of the request (if any) and a human detail that never
// carries a server path.
#ifndef SPIKEFLY_SERVER_RUNS_RUN_ERROR_H_
#define SPIKEFLY_SERVER_RUNS_RUN_ERROR_H_

#include <stdexcept>
#include <string>

namespace spikefly::server {

enum class RunErrorKind {
  kRunNotFound,          // no run with this id
  kRunNotActive,         // stop: the run is not queued or running
  kRunNotResumable,      // resume: the run is active or succeeded
  kTooManyRuns,          // the active-run limit is reached
  kUnknownScenario,      // create: no such scenario
  kUnknownRun,           // create: init_weights names no run
  kInvalidConfig,        // create: the engine refused the config or budget
  kCheckpointUnusable,   // the stored state cannot be restored
};

class RunError : public std::runtime_error {
 public:
  RunError(RunErrorKind kind, std::string detail, std::string field = {})
      : std::runtime_error(std::move(detail)), kind_(kind), field_(std::move(field)) {}

  RunErrorKind kind() const { return kind_; }
  const std::string& field() const { return field_; }

 private:
  RunErrorKind kind_;
  std::string field_;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_RUN_ERROR_H_
