// File helpers of the CLI commands, one of each: reading JSON and weights,
// writing text, CSV lines from metrics rows, a digest of trained weights.
#ifndef SPIKEFLY_SERVER_CLI_IO_H_
#define SPIKEFLY_SERVER_CLI_IO_H_

#include <filesystem>
#include <string>

#include <nlohmann/json.hpp>

#include "server/engine/trainer.h"

namespace spikefly::cli {

// The JSON document in `path`; a missing or malformed file throws
// std::invalid_argument naming `field` (the flag that named the file).
nlohmann::json ReadJson(const std::string& path, const char* field);

// A --config argument: inline JSON (an object) or @FILE; "" gives {}.
// Throws std::invalid_argument naming "config".
nlohmann::json ReadConfigArgument(const std::string& text);

// A weights JSON export, or a final.json holding one under "weights"
// (errors name `field`, the flag that named the file).
engine::WeightsExport LoadWeights(const std::string& path, const char* field = "weights");

// Writes `text` to `path` (replacing it); throws std::runtime_error on failure.
void WriteText(const std::filesystem::path& path, const std::string& text);

// A CSV line of a JSON row: its keys (header) or its values; arrays and
// objects (e.g. a value map) are left out.
std::string CsvLine(const nlohmann::json& row, bool header);

// Collects a run's "episode" events as CSV (header from the first), for
// the metrics.csv of `train ball|window --out`.
class EpisodeCsvSink final : public engine::EventSink {
 public:
  void Publish(engine::Event e) override {
    if (e.type != "episode") return;
    if (csv.empty()) csv = CsvLine(e.data, true);
    csv += CsvLine(e.data, false);
  }
  std::string csv;
};

// A hex digest (FNV-1a 64) of the tensors' names, shapes and float bytes:
// equal digests, equal weights bit for bit (what the determinism tests and
// a user comparing runs across machines check).
std::string WeightsDigest(const engine::WeightsExport& w);

}  // namespace spikefly::cli

#endif  // SPIKEFLY_SERVER_CLI_IO_H_
