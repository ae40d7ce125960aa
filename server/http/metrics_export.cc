#include "server/http/metrics_export.h"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <set>
#include <stdexcept>

namespace spikefly::server {
namespace {

using nlohmann::json;

// Reads the complete lines of a file (not a torn last one).
class LineReader {
 public:
  explicit LineReader(const std::filesystem::path& path) : in_(path, std::ios::binary) {}
  bool Next(std::string& line) {
    if (!in_ || !std::getline(in_, line)) return false;
    // getline also returns a last line without its '\n': a row still being written.
    return !in_.eof();
  }

 private:
  std::ifstream in_;
};

class Export final : public BodySource {
 public:
  Export(std::vector<ExportRun> runs, bool csv, std::size_t chunk_bytes)
      : runs_(std::move(runs)), csv_(csv), chunk_bytes_(chunk_bytes) {}

  // The next chunk (at most about chunk_bytes); empty at the end.
  std::string Next() override {
    std::string chunk;
    if (csv_ && !header_done_) WriteHeader(chunk);
    while (chunk.size() < chunk_bytes_) {
      if (!reader_) {
        if (next_run_ >= runs_.size()) return chunk;
        reader_ = std::make_unique<LineReader>(runs_[next_run_].metrics_jsonl);
        ++next_run_;
      }
      std::string line;
      if (!reader_->Next(line)) {
        reader_.reset();
        continue;
      }
      const ExportRun& run = runs_[next_run_ - 1];
      json row = json::parse(line, nullptr, false);
      if (!row.is_object()) continue;
      if (run.unit_limit >= 0 && row.value("unit", std::int64_t{0}) >= run.unit_limit) continue;
      if (csv_) {
        chunk += CsvField(json(run.id));
        for (const std::string& c : columns_) {
          chunk += ',';
          if (row.contains(c)) chunk += CsvField(row[c]);
        }
        chunk += '\n';
      } else {
        json out = json::object();
        out["run"] = run.id;
        for (auto& [k, v] : row.items()) out[k] = std::move(v);
        chunk += out.dump(-1, ' ', false, json::error_handler_t::replace);
        chunk += '\n';
      }
    }
    return chunk;
  }

 private:
  // The columns from each run's first row (one line per run read up front).
  void WriteHeader(std::string& chunk) {
    header_done_ = true;
    columns_ = {"unit"};
    std::set<std::string> seen{"unit"};
    for (const ExportRun& r : runs_) {
      LineReader reader(r.metrics_jsonl);
      std::string line;
      if (!reader.Next(line)) continue;
      const json row = json::parse(line, nullptr, false);
      if (!row.is_object()) continue;
      for (const auto& [k, v] : row.items())
        if (seen.insert(k).second) columns_.push_back(k);
    }
    chunk += "run";
    for (const std::string& c : columns_) chunk += "," + c;
    chunk += '\n';
  }

  std::vector<ExportRun> runs_;
  bool csv_;
  std::size_t chunk_bytes_;
  bool header_done_ = false;
  std::vector<std::string> columns_;
  std::size_t next_run_ = 0;
  std::unique_ptr<LineReader> reader_;
};

}  // namespace

std::string CsvField(const json& v) {
  if (v.is_null()) return "";
  if (v.is_string()) {
    std::string s = v.get<std::string>();
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (const char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  }
  if (v.is_number_float()) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.9g", v.get<double>());
    return buf;
  }
  if (v.is_primitive()) return v.dump();
  return CsvField(json(v.dump()));
}

std::shared_ptr<BodySource> MetricsExport(std::vector<ExportRun> runs, bool csv, std::size_t chunk_bytes) {
  return std::make_shared<Export>(std::move(runs), csv, std::max<std::size_t>(chunk_bytes, 1));
}

}  // namespace spikefly::server
