// The fuzz targets build real trainers from fuzzed configs. A few fields
// decide only how much work a trainer does up front (a window run first
// trains its gridworld actor for 2000 sweeps; a ball run sizes 64 decision
// slots per worker and validates every 25 batches), which under ASan costs
// a minute per input. These are pinned to their cheapest valid values; every other
// field of the input is parsed and checked as sent.
#ifndef SPIKEFLY_TESTS_FUZZ_CHEAP_CONFIG_H_
#define SPIKEFLY_TESTS_FUZZ_CHEAP_CONFIG_H_

#include <string>

#include <nlohmann/json.hpp>

namespace spikefly::fuzz {

inline nlohmann::json CheapConfig(const std::string& scenario, nlohmann::json c) {
  if (!c.is_object() || (c.contains("training") && !c["training"].is_object())) return c;
  if (scenario == "ball") {
    c["training"]["decision_slots"] = 2;
    c["training"]["validate_every"] = 0;
  } else if (scenario == "window") {
    c["training"]["gridworld_sweeps"] = 2;
  }
  return c;
}

}  // namespace spikefly::fuzz

#endif  // SPIKEFLY_TESTS_FUZZ_CHEAP_CONFIG_H_
