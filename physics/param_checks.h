// Small helpers that parameter Validate functions share: each throws
// std::invalid_argument whose message starts with "<field>: " and quotes the
// bad value, the convention of snn/lif.h.
#ifndef SPIKEFLY_PHYSICS_PARAM_CHECKS_H_
#define SPIKEFLY_PHYSICS_PARAM_CHECKS_H_

#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace spikefly::physics::check {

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

// Requires a finite value in [lo, hi].
inline void InRange(const char* field, double value, double lo, double hi) {
  if (!std::isfinite(value) || value < lo || value > hi) {
    std::ostringstream why;
    why << "must be in [" << lo << ", " << hi << "]";
    Reject(field, value, why.str());
  }
}

// Requires min_value <= max_value for a pair of range fields.
inline void Ordered(const char* max_field, double min_value, double max_value) {
  if (max_value < min_value) {
    std::ostringstream why;
    why << "must not be below its minimum " << min_value;
    Reject(max_field, max_value, why.str());
  }
}

}  // namespace spikefly::physics::check

#endif  // SPIKEFLY_PHYSICS_PARAM_CHECKS_H_
