#include "server/engine/safetensors.h"

#include <algorithm>
#include <bit>
#include <cstdint>
#include <cstring>
#include <limits>
#include <stdexcept>

namespace spikefly::engine {
namespace {

static_assert(std::endian::native == std::endian::little,
              "safetensors stores little-endian data; add byte swapping for this host");

constexpr std::uint64_t kMaxHeaderBytes = 100u << 20;  // the format's own limit

std::int64_t Elements(const std::vector<std::int64_t>& shape, const std::string& name) {
  std::int64_t n = 1;
  for (const std::int64_t d : shape) {
    if (d < 0) throw std::invalid_argument(name + ": negative dimension");
    if (d != 0 && n > std::numeric_limits<std::int64_t>::max() / d)
      throw std::invalid_argument(name + ": shape too large");
    n *= d;
  }
  return n;
}

}  // namespace

std::string WriteSafetensors(const WeightsExport& weights) {
  nlohmann::json header = nlohmann::json::object();
  nlohmann::json meta = nlohmann::json::object();
  if (weights.metadata.is_object()) {
    for (const auto& [key, value] : weights.metadata.items())
      meta[key] = value.is_string() ? value.get<std::string>() : value.dump();
  }
  header["__metadata__"] = meta;
  std::uint64_t offset = 0;
  for (const Tensor& t : weights.tensors) {
    const auto n = static_cast<std::uint64_t>(Elements(t.shape, t.name));
    if (n != t.data.size()) throw std::invalid_argument(t.name + ": data size does not match shape");
    const std::uint64_t bytes = n * sizeof(float);
    header[t.name] = {{"dtype", "F32"}, {"shape", t.shape}, {"data_offsets", {offset, offset + bytes}}};
    offset += bytes;
  }
  std::string head = header.dump();
  // Pad with spaces so the data starts 8-byte aligned, as the reference writer does.
  head.append((8 - head.size() % 8) % 8, ' ');
  std::string out;
  out.reserve(8 + head.size() + offset);
  const std::uint64_t n = head.size();
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((n >> (8 * i)) & 0xffu));
  out += head;
  for (const Tensor& t : weights.tensors)
    out.append(reinterpret_cast<const char*>(t.data.data()), t.data.size() * sizeof(float));
  return out;
}

WeightsExport ReadSafetensors(std::string_view bytes) {
  if (bytes.size() < 8) throw std::invalid_argument("safetensors: shorter than its 8-byte header length");
  std::uint64_t n = 0;
  for (int i = 0; i < 8; ++i) n |= std::uint64_t{static_cast<unsigned char>(bytes[i])} << (8 * i);
  if (n > kMaxHeaderBytes || n > bytes.size() - 8)
    throw std::invalid_argument("safetensors: header length exceeds the file");
  nlohmann::json header = nlohmann::json::parse(bytes.substr(8, n), nullptr, false);
  if (!header.is_object()) throw std::invalid_argument("safetensors: header is not a JSON object");
  const std::string_view data = bytes.substr(8 + n);
  std::vector<std::uint64_t> begins;  // to give the tensors back in file order
  WeightsExport w;
  w.metadata = nlohmann::json::object();
  for (const auto& [key, value] : header.items()) {
    if (key == "__metadata__") {
      if (!value.is_object()) throw std::invalid_argument("safetensors: __metadata__ must be an object");
      for (const auto& [mk, mv] : value.items()) {
        if (!mv.is_string()) throw std::invalid_argument("safetensors: __metadata__." + mk + " must be a string");
        const std::string s = mv.get<std::string>();
        nlohmann::json parsed = nlohmann::json::parse(s, nullptr, false);
        w.metadata[mk] = parsed.is_discarded() ? nlohmann::json(s) : parsed;
      }
      continue;
    }
    // value("dtype", "") would throw on a dtype that is not a string.
    if (!value.is_object() || !value.contains("dtype") || value["dtype"] != "F32")
      throw std::invalid_argument(key + ": only F32 tensors are supported");
    Tensor t;
    t.name = key;
    try {
      t.shape = value.at("shape").get<std::vector<std::int64_t>>();
      const auto off = value.at("data_offsets").get<std::vector<std::uint64_t>>();
      if (off.size() != 2 || off[0] > off[1] || off[1] > data.size())
        throw std::invalid_argument(key + ": data_offsets outside the data");
      const auto count = static_cast<std::uint64_t>(Elements(t.shape, key));
      if (off[1] - off[0] != count * sizeof(float))
        throw std::invalid_argument(key + ": data_offsets do not match the shape");
      t.data.resize(count);
      // An empty tensor's vector has no storage: memcpy's pointers must not be null.
      if (count > 0) std::memcpy(t.data.data(), data.data() + off[0], count * sizeof(float));
      begins.push_back(off[0]);
    } catch (const nlohmann::json::exception& e) {
      throw std::invalid_argument(key + ": " + e.what());
    }
    w.tensors.push_back(std::move(t));
  }
  std::vector<std::size_t> order(w.tensors.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return begins[a] < begins[b]; });
  std::vector<Tensor> sorted;
  for (const std::size_t i : order) sorted.push_back(std::move(w.tensors[i]));
  w.tensors = std::move(sorted);
  return w;
}

}  // namespace spikefly::engine
