#include "server/engine/weights_json.h"

#include <cmath>
#include <stdexcept>

namespace spikefly::engine {

nlohmann::json WeightsToJson(const WeightsExport& w) {
  nlohmann::json tensors = nlohmann::json::object();
  for (const Tensor& t : w.tensors) tensors[t.name] = {{"dtype", "F32"}, {"shape", t.shape}, {"data", t.data}};
  return {{"metadata", w.metadata}, {"tensors", tensors}};
}

WeightsExport WeightsFromJson(const nlohmann::json& j) {
  if (!j.is_object() || !j.contains("tensors") || !j["tensors"].is_object())
    throw std::invalid_argument("tensors: a weights file needs a \"tensors\" object");
  WeightsExport w;
  w.metadata = j.value("metadata", nlohmann::json::object());
  for (const auto& [name, t] : j["tensors"].items()) {
    const std::string where = "tensors." + name;
    if (!t.is_object() || !t.contains("shape") || !t.contains("data"))
      throw std::invalid_argument(where + ": needs \"shape\" and \"data\"");
    Tensor out;
    out.name = name;
    std::int64_t n = 1;
    for (const auto& d : t["shape"]) {
      if (!d.is_number_integer() || d.get<std::int64_t>() < 0)
        throw std::invalid_argument(where + ".shape: dimensions must be non-negative integers");
      out.shape.push_back(d.get<std::int64_t>());
      n *= out.shape.back();
    }
    if (!t["data"].is_array() || static_cast<std::int64_t>(t["data"].size()) != n)
      throw std::invalid_argument(where + ".data: expected " + std::to_string(n) + " numbers");
    out.data.reserve(static_cast<std::size_t>(n));
    for (const auto& x : t["data"]) {
      if (!x.is_number()) throw std::invalid_argument(where + ".data: every entry must be a number");
      // Weights are float32: a number beyond its range would become inf
      // (and be written back as null).
      const float v = x.get<float>();
      if (!std::isfinite(v)) throw std::invalid_argument(where + ".data: every entry must be a finite float32 number");
      out.data.push_back(v);
    }
    w.tensors.push_back(std::move(out));
  }
  return w;
}

const Tensor& FindTensor(const WeightsExport& w, const std::string& name) {
  for (const Tensor& t : w.tensors)
    if (t.name == name) return t;
  throw std::invalid_argument("tensors: no tensor named \"" + name + "\"");
}

}  // namespace spikefly::engine
