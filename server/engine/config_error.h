// The engine's typed configuration error: the offending field as a path in
// the JSON the caller passed ("lif.tau0_ms"; once MakeTrainer has said which
// argument it came from, "config.lif.tau0_ms" or "budget.episodes") and why,
// so drivers report the field without parsing the message.
#ifndef SPIKEFLY_SERVER_ENGINE_CONFIG_ERROR_H_
#define SPIKEFLY_SERVER_ENGINE_CONFIG_ERROR_H_

#include <stdexcept>
#include <string>

namespace spikefly::engine {

class ConfigError : public std::invalid_argument {
 public:
  // what() is "<field>: <why>" (the convention of the lower layers' errors).
  ConfigError(std::string field, std::string why)
      : std::invalid_argument(field.empty() ? why : field + ": " + why), field_(std::move(field)), why_(std::move(why)) {}

  const std::string& field() const { return field_; }
  const std::string& why() const { return why_; }

  // The same error with "<prefix>." in front of its field.
  ConfigError Within(const std::string& prefix) const {
    return ConfigError(field_.empty() ? prefix : prefix + "." + field_, why_);
  }

 private:
  std::string field_;
  std::string why_;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_CONFIG_ERROR_H_
