// WeightsExport as JSON for humans and for `spikefly eval`:
//   {"metadata": {...}, "tensors": {"name": {"shape": [r, c], "data": [...]}}}
#ifndef SPIKEFLY_SERVER_ENGINE_WEIGHTS_JSON_H_
#define SPIKEFLY_SERVER_ENGINE_WEIGHTS_JSON_H_

#include <string>

#include <nlohmann/json.hpp>

#include "server/engine/trainer.h"

namespace spikefly::engine {

nlohmann::json WeightsToJson(const WeightsExport& w);
// Throws std::invalid_argument naming the bad part ("tensors.x.shape: ...").
WeightsExport WeightsFromJson(const nlohmann::json& j);
// The tensor called `name`, or std::invalid_argument "tensors: no <name>".
const Tensor& FindTensor(const WeightsExport& w, const std::string& name);

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_WEIGHTS_JSON_H_
