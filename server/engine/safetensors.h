// The safetensors file format (https://github.com/huggingface/safetensors):
// an 8-byte little-endian header length N, N bytes of JSON header
// ({"name": {"dtype": "F32", "shape": [...], "data_offsets": [begin, end]},
// "__metadata__": {string: string}}), then the tensor bytes. Exported
// weights are float32; the metadata carries the timing semantics.
#ifndef SPIKEFLY_SERVER_ENGINE_SAFETENSORS_H_
#define SPIKEFLY_SERVER_ENGINE_SAFETENSORS_H_

#include <string>
#include <string_view>

#include "server/engine/trainer.h"

namespace spikefly::engine {

// Serialises weights as safetensors. Metadata values that are strings are
// stored as is, others as their JSON text (the format allows strings only).
std::string WriteSafetensors(const WeightsExport& weights);

// Parses a safetensors file with F32 tensors back into weights, tensors in
// file order. Metadata
// values that are valid JSON are parsed back. Throws std::invalid_argument
// naming what is wrong for truncated or inconsistent files.
WeightsExport ReadSafetensors(std::string_view bytes);

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_SAFETENSORS_H_
