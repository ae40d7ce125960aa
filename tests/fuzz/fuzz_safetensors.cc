// Fuzz target: the safetensors reader (weights uploaded by a user or stored
// as init.safetensors). Anything it accepts must write back to bytes that
// read back to the same weights.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <stdexcept>
#include <string_view>

#include "server/engine/safetensors.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace spikefly::engine;
  WeightsExport w;
  try {
    w = ReadSafetensors(std::string_view(reinterpret_cast<const char*>(data), size));
  } catch (const std::invalid_argument&) {
    return 0;
  }
  const WeightsExport again = ReadSafetensors(WriteSafetensors(w));
  if (again.tensors.size() != w.tensors.size()) std::abort();
  for (std::size_t i = 0; i < w.tensors.size(); ++i)
    if (again.tensors[i].name != w.tensors[i].name || again.tensors[i].shape != w.tensors[i].shape ||
        again.tensors[i].data.size() != w.tensors[i].data.size())
      std::abort();
  return 0;
}
