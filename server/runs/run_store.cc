#include "server/runs/run_store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <algorithm>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>
#include <stdexcept>

namespace spikefly::server {
namespace fs = std::filesystem;
namespace {

constexpr char kCheckpointMagic[8] = {'S', 'F', 'C', 'K', 'P', 'T', '0', '1'};
constexpr std::string_view kTombstonePrefix = ".deleted-";

// Names the file without the server's path (messages reach API clients).
[[noreturn]] void ThrowErrno(const std::string& what, const fs::path& path) {
  throw std::runtime_error(what + " " + path.filename().string() + ": " + std::strerror(errno));
}

void SyncDir(const fs::path& dir) {
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd >= 0) {
    ::fsync(dfd);
    ::close(dfd);
  }
}

std::uint64_t Fnv1a(std::string_view s) {
  std::uint64_t h = 14695981039346656037ull;
  for (const char c : s) {
    h ^= static_cast<unsigned char>(c);
    h *= 1099511628211ull;
  }
  return h;
}

std::string Hex16(std::uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

void PutU64(std::string& out, std::uint64_t v) {
  for (int i = 0; i < 8; ++i) out.push_back(static_cast<char>((v >> (8 * i)) & 0xffu));
}
std::uint64_t GetU64(std::string_view in) {
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= std::uint64_t{static_cast<unsigned char>(in[i])} << (8 * i);
  return v;
}

}  // namespace

void WriteFileAtomic(const fs::path& path, std::string_view bytes) {
  const fs::path tmp = path.string() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) ThrowErrno("cannot create", tmp);
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      ::close(fd);
      ThrowErrno("cannot write", tmp);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    ::close(fd);
    ThrowErrno("cannot fsync", tmp);
  }
  ::close(fd);
  if (::rename(tmp.c_str(), path.c_str()) != 0) ThrowErrno("cannot rename to", path);
  // The rename itself is durable only once the folder is synced.
  SyncDir(path.parent_path());
}

std::optional<std::string> ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream ss;
  ss << in.rdbuf();
  return std::move(ss).str();
}

std::string ConfigHash(const nlohmann::json& resolved_config) {
  return Hex16(Fnv1a(resolved_config.dump()));
}

nlohmann::json ToJson(const RunRecord& r) {
  return {{"id", r.id},
          {"scenario", r.scenario},
          {"seed", r.seed},
          {"config", r.config},
          {"budget", r.budget},
          {"resolved_config", r.resolved_config},
          {"config_hash", r.config_hash},
          {"init_weights", r.init_weights.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.init_weights)},
          {"created_at", r.created_at},
          {"sweep", r.sweep.empty() ? nlohmann::json(nullptr) : nlohmann::json(r.sweep)}};
}

RunRecord RunRecordFromJson(const nlohmann::json& j) {
  RunRecord r;
  r.id = j.at("id").get<std::string>();
  r.scenario = j.at("scenario").get<std::string>();
  r.seed = j.at("seed").get<std::uint64_t>();
  r.config = j.value("config", nlohmann::json::object());
  r.budget = j.value("budget", nlohmann::json::object());
  r.resolved_config = j.value("resolved_config", nlohmann::json::object());
  r.config_hash = j.value("config_hash", "");
  if (j.contains("init_weights") && j["init_weights"].is_string()) r.init_weights = j["init_weights"];
  r.created_at = j.value("created_at", "");
  if (j.contains("sweep") && j["sweep"].is_string()) r.sweep = j["sweep"];
  return r;
}

RunStore::RunStore(fs::path dir, Lock lock_mode) : dir_(std::move(dir)) {
  fs::create_directories(dir_);
  if (lock_mode == Lock::kNone) return;
  const fs::path lock = dir_ / ".lock";
  lock_fd_ = ::open(lock.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (lock_fd_ < 0) throw std::runtime_error("cannot open " + lock.string() + ": " + std::strerror(errno));
  if (::flock(lock_fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    char pid[32] = {0};
    const ssize_t n = ::pread(lock_fd_, pid, sizeof pid - 1, 0);
    ::close(lock_fd_);
    lock_fd_ = -1;
    if (err == EWOULDBLOCK) {
      std::string holder = n > 0 ? std::string(pid, static_cast<std::size_t>(n)) : std::string("?");
      while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
      throw DataDirLocked("data directory " + dir_.string() + " is in use by another spikefly serve (pid " + holder +
                          "); stop it or choose another --data");
    }
    throw std::runtime_error("cannot lock " + lock.string() + ": " + std::strerror(err));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  if (::ftruncate(lock_fd_, 0) == 0) {
    [[maybe_unused]] const ssize_t w = ::pwrite(lock_fd_, pid.data(), pid.size(), 0);
  }
}

RunStore::~RunStore() {
  if (lock_fd_ >= 0) ::close(lock_fd_);  // releases the flock
}

void RunStore::Create(const RunRecord& record, const std::string* init_safetensors) {
  const fs::path d = RunDir(record.id);
  fs::create_directories(d);
  if (init_safetensors != nullptr) WriteFileAtomic(d / "init.safetensors", *init_safetensors);
  WriteFileAtomic(d / "run.json", ToJson(record).dump(2) + "\n");
}

void RunStore::WriteStatus(const std::string& id, const nlohmann::json& status) {
  WriteFileAtomic(RunDir(id) / "status.json", status.dump() + "\n");
}

// checkpoint.bin: magic, units_done, payload length, FNV-1a of the payload
// (8 bytes each after the magic), then the payload.
void RunStore::WriteCheckpoint(const std::string& id, const Checkpoint& ckpt) {
  std::string out(kCheckpointMagic, sizeof kCheckpointMagic);
  PutU64(out, static_cast<std::uint64_t>(ckpt.units_done));
  PutU64(out, ckpt.bytes.size());
  PutU64(out, Fnv1a(ckpt.bytes));
  out += ckpt.bytes;
  WriteFileAtomic(RunDir(id) / "checkpoint.bin", out);
}

std::optional<Checkpoint> RunStore::ReadCheckpoint(const std::string& id) const {
  const auto bytes = ReadFile(RunDir(id) / "checkpoint.bin");
  if (!bytes) return std::nullopt;
  const std::string_view b(*bytes);
  if (b.size() < 32 || b.substr(0, 8) != std::string_view(kCheckpointMagic, 8))
    throw std::runtime_error("checkpoint of run " + id + " is corrupt (bad header)");
  Checkpoint c;
  c.units_done = static_cast<std::int64_t>(GetU64(b.substr(8)));
  const std::uint64_t n = GetU64(b.substr(16));
  if (n != b.size() - 32 || GetU64(b.substr(24)) != Fnv1a(b.substr(32)))
    throw std::runtime_error("checkpoint of run " + id + " is corrupt (size or hash mismatch)");
  c.bytes = std::string(b.substr(32));
  return c;
}

std::optional<std::string> RunStore::ReadInitWeights(const std::string& id) const {
  return ReadFile(RunDir(id) / "init.safetensors");
}

std::vector<nlohmann::json> RunStore::ReadMetrics(const std::string& id, std::int64_t max_unit) const {
  std::vector<nlohmann::json> rows;
  std::ifstream in(RunDir(id) / "metrics.jsonl");
  std::string line;
  while (std::getline(in, line)) {
    if (in.eof()) break;  // no newline: a line torn by a crash
    const auto unit = LineUnit(line);
    if (!unit) continue;
    if (*unit > max_unit) break;
    nlohmann::json row = nlohmann::json::parse(line, nullptr, false);
    if (!row.is_object() || !row.contains("unit") || !row["unit"].is_number_integer()) continue;
    rows.push_back(std::move(row));
  }
  return rows;
}

std::optional<std::int64_t> LineUnit(std::string_view line) {
  if (line.size() < 10 || line.front() != '{' || line.back() != '}') return std::nullopt;
  const auto at = line.find("\"unit\":");
  if (at == std::string_view::npos) return std::nullopt;
  std::size_t i = at + 7;
  const bool neg = i < line.size() && line[i] == '-';
  if (neg) ++i;
  if (i >= line.size() || line[i] < '0' || line[i] > '9') return std::nullopt;
  std::int64_t v = 0;
  for (; i < line.size() && line[i] >= '0' && line[i] <= '9'; ++i) {
    if (v > (INT64_MAX - 9) / 10) return std::nullopt;
    v = v * 10 + (line[i] - '0');
  }
  if (i < line.size() && line[i] != ',' && line[i] != '}') return std::nullopt;
  return neg ? -v : v;
}

namespace {

// Calls fn(line, unit) for each row line (one with a unit) of the file up
// to the first with unit > max_unit, reading it line by line (memory stays
// one line); a last line without its newline is torn and skipped. Returns
// the byte offset just past the last row passed.
template <class Fn>
std::uint64_t ForEachRowLine(const fs::path& path, std::int64_t max_unit, std::uint64_t limit, Fn&& fn) {
  std::ifstream in(path, std::ios::binary);
  std::uint64_t end = 0, pos = 0;
  std::string line;
  while (pos < limit && std::getline(in, line)) {
    if (in.eof()) break;  // no newline: torn
    pos += line.size() + 1;
    const auto unit = LineUnit(line);
    // A row is a line ReadMetrics would parse: the unit scan first (cheap),
    // then a validating pass without building the document.
    if (!unit || !nlohmann::json::accept(line)) continue;
    if (*unit > max_unit) break;
    end = pos;
    fn(std::string_view(line), *unit);
  }
  return end;
}

}  // namespace

MetricsIndex RunStore::IndexMetrics(const std::string& id, std::int64_t max_unit, std::size_t curve_points) const {
  MetricsIndex ix;
  const fs::path path = RunDir(id) / "metrics.jsonl";
  std::string last;
  ix.end_offset = ForEachRowLine(path, max_unit, UINT64_MAX, [&](std::string_view line, std::int64_t) {
    ++ix.rows;
    last.assign(line);
  });
  const auto points = static_cast<std::int64_t>(std::max<std::size_t>(curve_points, 2));
  while (ix.rows / ix.curve_stride >= points) ix.curve_stride *= 2;
  ForEachRowLine(path, max_unit, ix.end_offset, [&](std::string_view line, std::int64_t unit) {
    if (unit % ix.curve_stride != 0) return;
    auto row = nlohmann::json::parse(line, nullptr, false);
    if (row.is_object()) ix.curve.push_back(std::move(row));
  });
  if (!last.empty()) {
    ix.last = nlohmann::json::parse(last, nullptr, false);
    if (!ix.last.is_object()) ix.last = nullptr;
  }
  return ix;
}

MetricsReader RunStore::OpenMetrics(const std::string& id, std::int64_t max_unit) const {
  const fs::path path = RunDir(id) / "metrics.jsonl";
  return MetricsReader(path, ForEachRowLine(path, max_unit, UINT64_MAX, [](std::string_view, std::int64_t) {}));
}

MetricsReader::MetricsReader(const fs::path& path, std::uint64_t end_offset) : end_(end_offset) {
  fd_ = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd_ < 0) end_ = 0;
}
MetricsReader::MetricsReader(MetricsReader&& o) noexcept : fd_(o.fd_), pos_(o.pos_), end_(o.end_) { o.fd_ = -1; }
MetricsReader& MetricsReader::operator=(MetricsReader&& o) noexcept {
  if (this != &o) {
    if (fd_ >= 0) ::close(fd_);
    fd_ = o.fd_;
    pos_ = o.pos_;
    end_ = o.end_;
    o.fd_ = -1;
  }
  return *this;
}
MetricsReader::~MetricsReader() {
  if (fd_ >= 0) ::close(fd_);
}

std::string MetricsReader::Next(std::size_t max_bytes) {
  if (fd_ < 0 || pos_ >= end_) return {};
  std::string out(static_cast<std::size_t>(std::min<std::uint64_t>(max_bytes, end_ - pos_)), '\0');
  std::size_t got = 0;
  while (got < out.size()) {
    const ssize_t n = ::pread(fd_, out.data() + got, out.size() - got, static_cast<off_t>(pos_ + got));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw std::runtime_error("cannot read metrics.jsonl");
    got += static_cast<std::size_t>(n);
  }
  // Whole lines only (the next chunk starts at the next line), unless one
  // line is longer than a chunk.
  if (pos_ + out.size() < end_) {
    const auto nl = out.rfind('\n');
    if (nl != std::string::npos) out.resize(nl + 1);
  }
  pos_ += out.size();
  return out;
}

std::string RunStore::ReadMetricsText(const std::string& id) const {
  std::string text = ReadFile(RunDir(id) / "metrics.jsonl").value_or("");
  const auto nl = text.rfind('\n');
  text.resize(nl == std::string::npos ? 0 : nl + 1);  // no torn last line
  return text;
}

MetricsLog RunStore::OpenMetricsLog(const std::string& id) const { return MetricsLog(RunDir(id) / "metrics.jsonl"); }

void RunStore::TruncateMetrics(const std::string& id, std::int64_t units) {
  const fs::path path = RunDir(id) / "metrics.jsonl";
  if (!fs::exists(path)) return;
  const std::uint64_t end = OpenMetrics(id, units).end_offset();
  const int fd = ::open(path.c_str(), O_WRONLY | O_CLOEXEC);
  if (fd < 0) ThrowErrno("cannot open", path);
  if (::ftruncate(fd, static_cast<off_t>(end)) != 0 || ::fsync(fd) != 0) {
    ::close(fd);
    ThrowErrno("cannot truncate", path);
  }
  ::close(fd);
}

std::vector<StoredRun> RunStore::LoadAll() const {
  std::vector<StoredRun> runs;
  std::error_code ec;
  std::vector<fs::path> tombstones;
  for (const auto& entry : fs::directory_iterator(dir_, ec))
    if (entry.path().filename().string().starts_with(kTombstonePrefix)) tombstones.push_back(entry.path());
  for (const auto& t : tombstones) fs::remove_all(t, ec);
  for (const auto& entry : fs::directory_iterator(dir_, ec)) {
    if (!entry.is_directory()) continue;
    const std::string id = entry.path().filename().string();
    if (id.starts_with(".")) continue;
    // A crash during WriteFileAtomic leaves its temp file; the real file is
    // the old or the new content, whole.
    for (const auto& f : fs::directory_iterator(entry.path(), ec))
      if (f.path().extension() == ".tmp") fs::remove(f.path(), ec);
    try {
      if (auto s = LoadOne(id)) runs.push_back(std::move(*s));
    } catch (const std::exception& e) {
      std::cerr << "spikefly: skipping run folder " << entry.path() << ": " << e.what() << "\n";
    }
  }
  return runs;
}

std::optional<StoredRun> RunStore::LoadOne(const std::string& id) const {
  const fs::path d = RunDir(id);
  const auto run_json = ReadFile(d / "run.json");
  if (!run_json) return std::nullopt;  // a folder that is not (or not yet) a run
  StoredRun s;
  s.record = RunRecordFromJson(nlohmann::json::parse(*run_json));
  if (s.record.id != id) throw std::runtime_error("id does not match its folder");
  const auto status = ReadFile(d / "status.json");
  s.status = status ? nlohmann::json::parse(*status, nullptr, false) : nlohmann::json::object();
  if (!s.status.is_object()) s.status = nlohmann::json::object();
  if (const auto ck = ReadCheckpoint(id)) s.checkpoint_units = ck->units_done;
  return s;
}

std::vector<std::string> RunStore::RunIds() const {
  std::vector<std::string> ids;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir_, ec)) {
    const std::string id = entry.path().filename().string();
    if (id.starts_with(".") || !entry.is_directory(ec)) continue;
    if (fs::exists(entry.path() / "run.json", ec)) ids.push_back(id);
  }
  return ids;
}

void RunStore::Remove(const std::string& id) {
  std::error_code ec;
  fs::remove_all(RunDir(id), ec);
}

void RunStore::Tombstone(const std::string& id) {
  const fs::path from = RunDir(id);
  const fs::path to = dir_ / (std::string(kTombstonePrefix) + id);
  std::error_code ec;
  fs::remove_all(to, ec);
  if (::rename(from.c_str(), to.c_str()) != 0 && errno != ENOENT) ThrowErrno("cannot remove run folder", from);
  SyncDir(dir_);
}

void RunStore::RemoveTombstone(const std::string& id) {
  std::error_code ec;
  fs::remove_all(dir_ / (std::string(kTombstonePrefix) + id), ec);
}

MetricsLog::MetricsLog(const fs::path& path) {
  file_ = std::fopen(path.c_str(), "ae");
  if (file_ == nullptr) ThrowErrno("cannot open", path);
}
MetricsLog::MetricsLog(MetricsLog&& other) noexcept : file_(other.file_) { other.file_ = nullptr; }
MetricsLog& MetricsLog::operator=(MetricsLog&& other) noexcept {
  if (this != &other) {
    Close();
    file_ = other.file_;
    other.file_ = nullptr;
  }
  return *this;
}
MetricsLog::~MetricsLog() { Close(); }

void MetricsLog::Append(const nlohmann::json& row) {
  if (file_ == nullptr) return;
  const std::string line = row.dump() + "\n";
  std::fwrite(line.data(), 1, line.size(), file_);
}

void MetricsLog::Flush() {
  if (file_ != nullptr) std::fflush(file_);
}

void MetricsLog::Close() {
  if (file_ != nullptr) std::fclose(file_);
  file_ = nullptr;
}

}  // namespace spikefly::server
