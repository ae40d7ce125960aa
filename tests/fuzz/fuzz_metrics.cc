// Fuzz target: the metrics reader on whatever a crash can leave in
// metrics.jsonl (torn lines, junk, rows out of order). The rows read, the
// raw text served and the index used at start-up must agree.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <string>

#include "server/runs/run_store.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace spikefly::server;
  static const std::filesystem::path dir = [] {
    auto d = std::filesystem::temp_directory_path() / ("spikefly-fuzz-metrics-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d / "run");
    return d;
  }();
  static RunStore store(dir, RunStore::Lock::kNone);
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  WriteFileAtomic(dir / "run" / "metrics.jsonl", bytes);
  const std::int64_t max_unit = size > 0 ? data[0] % 50 : 0;
  const auto rows = store.ReadMetrics("run", max_unit);
  for (const auto& r : rows)
    if (!r.is_object() || !r["unit"].is_number_integer() || r["unit"].get<std::int64_t>() > max_unit) std::abort();
  const std::string text = store.ReadMetricsText("run");
  if (!text.empty() && text.back() != '\n') std::abort();
  if (text.size() > bytes.size() || bytes.compare(0, text.size(), text) != 0) std::abort();
  const MetricsIndex index = store.IndexMetrics("run", max_unit, 8);
  if (index.rows != static_cast<std::int64_t>(rows.size())) std::abort();
  if (index.end_offset > text.size()) std::abort();
  if (!rows.empty() && index.last != rows.back()) std::abort();
  if (index.curve.size() > 8) std::abort();
  return 0;
}
