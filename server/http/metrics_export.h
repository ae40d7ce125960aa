// Bulk export of metric rows of several runs, streamed: a BodySource that
// reads each run's metrics.jsonl a piece at a time and hands out CSV (one
// `run` column first) or JSONL (each row with a "run" field) chunks, so an
// export of many long runs never sits in memory whole.
#ifndef SPIKEFLY_SERVER_HTTP_METRICS_EXPORT_H_
#define SPIKEFLY_SERVER_HTTP_METRICS_EXPORT_H_

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/http/body_source.h"

namespace spikefly::server {

// One run of an export: its metrics file and the rows to take (unit < unit_limit;
// a negative limit: every complete row).
struct ExportRun {
  std::string id;
  std::filesystem::path metrics_jsonl;
  std::int64_t unit_limit = -1;
};

// The CSV field of a JSON value (strings quoted when needed, floats %.9g).
std::string CsvField(const nlohmann::json& v);

// Streams the rows of `runs` in order. CSV columns: run, unit, then every
// other key of each run's first row in order of first appearance (a key only
// later rows carry is left out of the CSV; JSONL keeps every key). A torn
// last line (a row being written) is skipped. `chunk_bytes` bounds a chunk.
std::shared_ptr<BodySource> MetricsExport(std::vector<ExportRun> runs, bool csv, std::size_t chunk_bytes = 64 * 1024);

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_HTTP_METRICS_EXPORT_H_
