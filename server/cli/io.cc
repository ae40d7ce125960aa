#include "server/cli/io.h"

#include <cstdint>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

#include "server/engine/weights_json.h"

namespace spikefly::cli {

nlohmann::json ReadJson(const std::string& path, const char* field) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::invalid_argument(std::string(field) + ": cannot open \"" + path + "\"");
  std::stringstream text;
  text << in.rdbuf();
  nlohmann::json j = nlohmann::json::parse(text.str(), nullptr, false);
  if (j.is_discarded()) throw std::invalid_argument(std::string(field) + ": \"" + path + "\" is not JSON");
  return j;
}

nlohmann::json ReadConfigArgument(const std::string& text) {
  if (text.empty()) return nlohmann::json::object();
  if (text[0] == '@') return ReadJson(text.substr(1), "config");
  nlohmann::json j = nlohmann::json::parse(text, nullptr, false);
  if (j.is_discarded() || !j.is_object()) throw std::invalid_argument("config: must be a JSON object (or @FILE)");
  return j;
}

engine::WeightsExport LoadWeights(const std::string& path, const char* field) {
  nlohmann::json j = ReadJson(path, field);
  if (j.contains("weights") && !j.contains("tensors")) j = j["weights"];
  try {
    return engine::WeightsFromJson(j);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(std::string(field) + ": " + e.what());
  }
}

void WriteText(const std::filesystem::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) throw std::runtime_error("cannot write " + path.string());
}

std::string CsvLine(const nlohmann::json& row, bool header) {
  std::string line;
  for (const auto& [key, value] : row.items()) {
    if (value.is_object() || value.is_array()) continue;
    if (!line.empty()) line += ',';
    line += header ? key : value.dump();
  }
  return line + "\n";
}

std::string WeightsDigest(const engine::WeightsExport& w) {
  std::uint64_t h = 14695981039346656037ull;
  auto mix = [&](const void* data, std::size_t n) {
    const auto* p = static_cast<const unsigned char*>(data);
    for (std::size_t i = 0; i < n; ++i) {
      h ^= p[i];
      h *= 1099511628211ull;
    }
  };
  for (const engine::Tensor& t : w.tensors) {
    mix(t.name.data(), t.name.size());
    mix(t.shape.data(), t.shape.size() * sizeof(std::int64_t));
    mix(t.data.data(), t.data.size() * sizeof(float));
  }
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

}  // namespace spikefly::cli
