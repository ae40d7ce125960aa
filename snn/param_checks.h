// Helpers that the snn parameter Validate functions (and the engine's, which
// may include snn) share: each throws std::invalid_argument whose message
// starts with "<field>: " and quotes the bad value. physics/param_checks.h is
// the same for the libraries below physics (snn may not include physics).
#ifndef SPIKEFLY_SNN_PARAM_CHECKS_H_
#define SPIKEFLY_SNN_PARAM_CHECKS_H_

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace spikefly::snn::check {

// What Reject throws: std::invalid_argument "<field>: <why>", with the
// field and the reason kept apart for callers that report the field.
class FieldError : public std::invalid_argument {
 public:
  FieldError(const std::string& field, const std::string& why)
      : std::invalid_argument(field + ": " + why), field_(field), why_(why) {}
  const std::string& field() const { return field_; }
  const std::string& why() const { return why_; }

 private:
  std::string field_;
  std::string why_;
};

// Throws "<field>: <why> (got <value>)".
[[noreturn]] inline void Reject(const char* field, double value, const std::string& why) {
  std::ostringstream msg;
  msg << why << " (got " << value << ")";
  throw FieldError(field, msg.str());
}

// Requires a finite value > 0.
inline void Positive(const char* field, double value) {
  if (!std::isfinite(value) || value <= 0.0) Reject(field, value, "must be a finite number > 0");
}

// Requires a finite value >= 0.
inline void NonNegative(const char* field, double value) {
  if (!std::isfinite(value) || value < 0.0) Reject(field, value, "must be a finite number >= 0");
}

// Requires finite bounds with lo <= hi; names the field at fault.
inline void RequireRange(const char* lo_name, double lo, const char* hi_name, double hi) {
  if (!std::isfinite(lo)) Reject(lo_name, lo, "must be finite");
  if (!std::isfinite(hi) || hi < lo) Reject(hi_name, hi, std::string("must be finite and >= ") + lo_name);
}

}  // namespace spikefly::snn::check

#endif  // SPIKEFLY_SNN_PARAM_CHECKS_H_
