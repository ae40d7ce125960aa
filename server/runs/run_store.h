// Durable storage of runs in the data directory, one folder per run:
//   run.json         what was asked for and the resolved config + its hash (written once)
//   status.json      the run's last known status (rewritten atomically)
//   metrics.jsonl    one metrics row per unit, append-only, {"unit": n, ...}
//   checkpoint.bin   the trainer's state (atomic: temp file, fsync, rename)
//   init.safetensors the weights a run started from, if any
// and at the top: .lock (held with flock by the one server using the folder)
// and .deleted-<id> (a run being removed; finished at start-up).
// Knows nothing of HTTP or trainers; every call is synchronous file I/O.
// Error messages name files by their name in the run folder, never by a
// server path.
#ifndef SPIKEFLY_SERVER_RUNS_RUN_STORE_H_
#define SPIKEFLY_SERVER_RUNS_RUN_STORE_H_

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

namespace spikefly::server {

// Writes `bytes` to `path` so that a reader sees the old or the new content,
// never a part: temp file in the same folder, fsync, rename, fsync folder.
// Throws std::runtime_error on I/O failure.
void WriteFileAtomic(const std::filesystem::path& path, std::string_view bytes);

// Reads a whole file; nullopt if it does not exist.
std::optional<std::string> ReadFile(const std::filesystem::path& path);

// FNV-1a 64-bit hash of the canonical (sorted-key) JSON text, as 16 hex digits.
std::string ConfigHash(const nlohmann::json& resolved_config);

// The immutable description of a run (run.json).
struct RunRecord {
  std::string id;
  std::string scenario;
  std::uint64_t seed = 0;
  nlohmann::json config = nlohmann::json::object();  // overrides as requested
  nlohmann::json budget = nlohmann::json::object();  // budget overrides as requested
  nlohmann::json resolved_config;                    // Trainer::config()
  std::string config_hash;                           // ConfigHash(resolved_config)
  std::string init_weights;                          // id of the run it started from, or ""
  std::string created_at;                            // ISO 8601 UTC
  std::string sweep;                                 // id of the sweep it belongs to, or ""
};
nlohmann::json ToJson(const RunRecord& r);
RunRecord RunRecordFromJson(const nlohmann::json& j);

// A checkpoint: the trainer bytes and the unit count they correspond to.
struct Checkpoint {
  std::int64_t units_done = 0;
  std::string bytes;
};

// A run as found on disk at start-up.
struct StoredRun {
  RunRecord record;
  nlohmann::json status;              // status.json (object; may be empty)
  std::optional<std::int64_t> checkpoint_units;
};

// Another process holds the data directory.
class DataDirLocked : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

class MetricsLog;

// What start-up needs of a metrics.jsonl without parsing every row: found by
// a scan for line ends and each line's "unit", parsing only the rows kept.
struct MetricsIndex {
  std::int64_t rows = 0;          // row lines up to the first with unit > max_unit
  std::uint64_t end_offset = 0;   // the byte just past the last of them
  nlohmann::json last = nullptr;  // the last of them, parsed
  std::int64_t curve_stride = 1;  // a power of two with rows / stride < curve_points
  std::vector<nlohmann::json> curve;  // the rows whose unit is a multiple of curve_stride
};

// The unit of one metrics line, if it looks like a row ({..."unit":N...});
// no JSON parse. Readers treat lines without one as junk (torn or foreign).
std::optional<std::int64_t> LineUnit(std::string_view line);

// Reads whole lines of a metrics.jsonl, a chunk at a time, up to a byte
// offset fixed when opened: a download streams from it.
class MetricsReader {
 public:
  MetricsReader(const std::filesystem::path& path, std::uint64_t end_offset);
  MetricsReader(MetricsReader&&) noexcept;
  MetricsReader& operator=(MetricsReader&&) noexcept;
  ~MetricsReader();
  // The next whole lines, about max_bytes of them; empty at the end.
  std::string Next(std::size_t max_bytes = 64u << 10);
  std::uint64_t end_offset() const { return end_; }

 private:
  int fd_ = -1;
  std::uint64_t pos_ = 0;
  std::uint64_t end_ = 0;
};

// The data directory.
class RunStore {
 public:
  // Whether the store takes the data directory's lock: a server does
  // (kExclusive); readers and writers of single run folders (tests, tools)
  // need not.
  enum class Lock { kExclusive, kNone };

  // Creates the folder if needed and, with kExclusive, takes an exclusive
  // lock on it (flock on .lock, released when the store is destroyed or the
  // process dies). Throws DataDirLocked if another process holds it.
  explicit RunStore(std::filesystem::path dir, Lock lock = Lock::kExclusive);
  ~RunStore();
  RunStore(const RunStore&) = delete;
  RunStore& operator=(const RunStore&) = delete;

  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path RunDir(const std::string& id) const { return dir_ / id; }

  // Creates the run's folder with run.json (and init.safetensors if given).
  void Create(const RunRecord& record, const std::string* init_safetensors);
  void WriteStatus(const std::string& id, const nlohmann::json& status);
  void WriteCheckpoint(const std::string& id, const Checkpoint& ckpt);
  // Reads and verifies the checkpoint; nullopt if there is none. Throws
  // std::runtime_error if it exists but is corrupt.
  std::optional<Checkpoint> ReadCheckpoint(const std::string& id) const;
  std::optional<std::string> ReadInitWeights(const std::string& id) const;

  // Complete metrics rows with unit <= max_unit (a torn last line is skipped).
  std::vector<nlohmann::json> ReadMetrics(const std::string& id,
                                          std::int64_t max_unit = INT64_MAX) const;
  // The complete lines of metrics.jsonl as they are (no torn last line).
  std::string ReadMetricsText(const std::string& id) const;
  // Scans metrics.jsonl (see MetricsIndex).
  MetricsIndex IndexMetrics(const std::string& id, std::int64_t max_unit, std::size_t curve_points) const;
  // A reader of the row lines up to the first with unit > max_unit.
  MetricsReader OpenMetrics(const std::string& id, std::int64_t max_unit) const;
  // Drops rows past `units` (written after the last checkpoint) and a torn
  // last line before a resume (truncates the file, fsynced).
  void TruncateMetrics(const std::string& id, std::int64_t units);
  // metrics.jsonl opened for appending.
  MetricsLog OpenMetricsLog(const std::string& id) const;

  // Every run folder with a readable run.json; unreadable ones are skipped
  // with a message on stderr. Removes the tombstones of unfinished deletions
  // first, and the temp files a crash left in run folders.
  std::vector<StoredRun> LoadAll() const;
  // One run folder as LoadAll reads it; nullopt if it holds no run.json
  // (yet). Throws if its run.json is unreadable.
  std::optional<StoredRun> LoadOne(const std::string& id) const;
  // The names of the folders that hold a run.json.
  std::vector<std::string> RunIds() const;

  // Removes a run's folder at once (a run that never became visible).
  void Remove(const std::string& id);
  // Deletes a run durably: renames its folder to .deleted-<id> and fsyncs
  // the data directory, so a crash after this never brings it back. Throws
  // std::runtime_error if the rename fails.
  void Tombstone(const std::string& id);
  // Removes the tombstone's files (slow for big runs; may run later).
  void RemoveTombstone(const std::string& id);

 private:
  std::filesystem::path dir_;
  int lock_fd_ = -1;
};

// An open metrics.jsonl. Append buffers one line; Flush hands the buffer to
// the OS (a process crash then loses nothing flushed; a torn line is ignored
// by ReadMetrics). The run manager flushes before every checkpoint, so the
// rows a checkpoint covers are always on disk.
class MetricsLog {
 public:
  MetricsLog() = default;
  explicit MetricsLog(const std::filesystem::path& path);
  MetricsLog(MetricsLog&& other) noexcept;
  MetricsLog& operator=(MetricsLog&& other) noexcept;
  MetricsLog(const MetricsLog&) = delete;
  MetricsLog& operator=(const MetricsLog&) = delete;
  ~MetricsLog();

  bool is_open() const { return file_ != nullptr; }
  void Append(const nlohmann::json& row);
  void Flush();
  void Close();

 private:
  std::FILE* file_ = nullptr;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_RUN_STORE_H_
