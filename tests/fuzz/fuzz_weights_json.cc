// Fuzz target: the weights-JSON reader (`spikefly eval --weights`, the
// format=json download read back). Accepted weights must survive a round
// trip through JSON text.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>

#include <nlohmann/json.hpp>

#include "server/engine/weights_json.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace spikefly::engine;
  const auto j = nlohmann::json::parse(data, data + size, nullptr, false);
  if (j.is_discarded()) return 0;
  WeightsExport w;
  try {
    w = WeightsFromJson(j);
  } catch (const std::invalid_argument&) {
    return 0;
  }
  const WeightsExport again = WeightsFromJson(nlohmann::json::parse(WeightsToJson(w).dump()));
  if (again.tensors.size() != w.tensors.size()) std::abort();
  for (std::size_t i = 0; i < w.tensors.size(); ++i)
    if (again.tensors[i].shape != w.tensors[i].shape || again.tensors[i].data.size() != w.tensors[i].data.size())
      std::abort();
  return 0;
}
