#include "server/engine/gradient_reduce.h"

#include <sys/mman.h>

#include <chrono>
#include <cstdlib>
#include <new>
#include <cstdint>
#include <cstring>
#include <stdexcept>

namespace spikefly::engine {
namespace {

using snn::Scalar;
using snn::Weights;

void Put(std::string& out, const void* data, std::size_t bytes) {
  out.append(static_cast<const char*>(data), bytes);
}

// Reads `bytes` from `in` at `at`, advancing it.
void Get(std::string_view in, std::size_t& at, void* data, std::size_t bytes) {
  if (at + bytes > in.size()) throw std::runtime_error("gradient record: truncated (shape mismatch between ranks?)");
  std::memcpy(data, in.data() + at, bytes);
  at += bytes;
}

void PutBlock(std::string& out, const Weights& w) {
  Put(out, w.data(), static_cast<std::size_t>(w.size()) * sizeof(Scalar));
}

void GetBlock(std::string_view in, std::size_t& at, Weights& w) {
  Get(in, at, w.data(), static_cast<std::size_t>(w.size()) * sizeof(Scalar));
}

}  // namespace

GatherReducer::Buffer GatherReducer::AllocateBuffer(std::size_t bytes) {
  // Aligned to and advised as transparent huge pages (2 MiB): the first
  // touch of a 20 MB buffer is then ten page faults, not five thousand.
  constexpr std::size_t kHuge = std::size_t{2} << 20;
  bytes = (bytes + kHuge - 1) / kHuge * kHuge;
  void* p = nullptr;
  if (posix_memalign(&p, kHuge, bytes) != 0) throw std::bad_alloc();
  madvise(p, bytes, MADV_HUGEPAGE);  // advice only: without THP, ordinary pages
  return Buffer(static_cast<char*>(p));
}

namespace {

// Block 0's touched columns: their count, then calls col(index, data) in
// the order the record lists them (sparse: first-touch order; dense:
// ascending).
std::size_t TouchedColumns(const AgentGradient& g) {
  if (g.sparse()) return static_cast<std::size_t>(g.input.n_touched());
  std::size_t cols = 0;
  for (const std::uint8_t t : g.touched) cols += t ? 1 : 0;
  return cols;
}

template <class Fn>
void ForEachTouchedColumn(const AgentGradient& g, Fn&& fn) {
  if (g.sparse()) {
    for (int k = 0; k < g.input.n_touched(); ++k) fn(g.input.touched()[static_cast<std::size_t>(k)], g.input.stored(k).data());
    return;
  }
  for (std::size_t c = 0; c < g.touched.size(); ++c)
    if (g.touched[c]) fn(static_cast<std::int32_t>(c), g.blocks[0].col(static_cast<Eigen::Index>(c)).data());
}

}  // namespace

std::size_t EncodedSize(const AgentGradient& g) {
  const std::size_t cols = TouchedColumns(g);
  std::size_t size = sizeof(std::uint32_t) * (1 + cols) + cols * static_cast<std::size_t>(g.input_rows()) * sizeof(Scalar);
  for (std::size_t b = 1; b < g.blocks.size(); ++b) size += static_cast<std::size_t>(g.blocks[b].size()) * sizeof(Scalar);
  return size;
}

void EncodeGradientTo(const AgentGradient& g, char* out) {
  const std::size_t col_bytes = static_cast<std::size_t>(g.input_rows()) * sizeof(Scalar);
  const auto n = static_cast<std::uint32_t>(TouchedColumns(g));
  std::memcpy(out, &n, sizeof n);
  char* index = out + sizeof n;
  char* data = index + n * sizeof(std::uint32_t);
  // Weights are column-major: a column is contiguous (sparse: its storage column).
  ForEachTouchedColumn(g, [&](std::int32_t c, const Scalar* column) {
    const auto c32 = static_cast<std::uint32_t>(c);
    std::memcpy(index, &c32, sizeof c32);
    index += sizeof c32;
    std::memcpy(data, column, col_bytes);
    data += col_bytes;
  });
  for (std::size_t b = 1; b < g.blocks.size(); ++b) {
    const std::size_t bytes = static_cast<std::size_t>(g.blocks[b].size()) * sizeof(Scalar);
    std::memcpy(data, g.blocks[b].data(), bytes);
    data += bytes;
  }
}

const char* AddEncodedGradient(const char* at, const char* end, AgentGradient& total) {
  using Column = Eigen::Map<const Eigen::Matrix<Scalar, Eigen::Dynamic, 1>, Eigen::Unaligned>;
  using Block = Eigen::Map<const Weights, Eigen::Unaligned>;
  const auto need = [&](std::size_t bytes) {
    if (static_cast<std::size_t>(end - at) < bytes)
      throw std::runtime_error("gradient record: truncated (shape mismatch between ranks?)");
  };
  std::uint32_t n = 0;
  need(sizeof n);
  std::memcpy(&n, at, sizeof n);
  at += sizeof n;
  const auto cols = static_cast<std::size_t>(total.input_cols());
  if (n > cols) throw std::runtime_error("gradient record: more columns than the agent has");
  const Eigen::Index rows = total.input_rows();
  need(n * (sizeof(std::uint32_t) + static_cast<std::size_t>(rows) * sizeof(Scalar)));
  const char* index = at;
  const char* data = at + n * sizeof(std::uint32_t);
  // The same additions as AgentGradient::Add, in the same order per entry:
  // the sum's bits do not depend on where the record came from.
  for (std::uint32_t i = 0; i < n; ++i) {
    std::uint32_t c = 0;
    std::memcpy(&c, index + i * sizeof c, sizeof c);
    if (c >= cols) throw std::runtime_error("gradient record: column out of range");
    const Column column(reinterpret_cast<const Scalar*>(data), rows);
    if (total.sparse()) {
      total.input.col(static_cast<int>(c)) += column;
    } else {
      total.blocks[0].col(static_cast<Eigen::Index>(c)) += column;
      total.touched[c] = 1;
    }
    data += static_cast<std::size_t>(rows) * sizeof(Scalar);
  }
  at = data;
  for (std::size_t b = 1; b < total.blocks.size(); ++b) {
    Weights& w = total.blocks[b];
    const std::size_t bytes = static_cast<std::size_t>(w.size()) * sizeof(Scalar);
    need(bytes);
    w += Block(reinterpret_cast<const Scalar*>(at), w.rows(), w.cols());
    at += bytes;
  }
  return at;
}

std::string EncodeGradient(const AgentGradient& g) {
  std::string out(EncodedSize(g), '\0');
  EncodeGradientTo(g, out.data());
  return out;
}

void DecodeGradient(std::string_view bytes, AgentGradient& g) {
  g.Clear();
  const char* end = bytes.data() + bytes.size();
  if (AddEncodedGradient(bytes.data(), end, g) != end)
    throw std::runtime_error("gradient record: trailing bytes (shape mismatch between ranks?)");
}

std::string EncodeBlocks(const std::vector<Weights>& blocks) {
  std::string out;
  for (const Weights& w : blocks) PutBlock(out, w);
  return out;
}

void DecodeBlocks(std::string_view bytes, std::vector<Weights>& blocks) {
  std::size_t at = 0;
  for (Weights& w : blocks) GetBlock(bytes, at, w);
  if (at != bytes.size()) throw std::runtime_error("update record: size mismatch between ranks");
}

void GatherReducer::Reduce(std::span<const AgentGradient* const> parts, AgentGradient& total) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  std::size_t mine = 0;
  for (const AgentGradient* g : parts) mine += EncodedSize(*g);
  const std::vector<std::size_t> sizes = GatherSizes(mine);
  const auto t1 = Clock::now();
  if (sizes.size() != static_cast<std::size_t>(size())) throw std::logic_error("GatherReducer: one size per rank expected");
  std::size_t offset = 0, bytes = 0;
  for (int r = 0; r < size(); ++r) {
    if (r == rank()) offset = bytes;
    bytes += sizes[static_cast<std::size_t>(r)];
  }
  // Grown with headroom to the largest batch seen, never shrunk and never
  // zero-filled: its pages are faulted in once, not per batch (on a VM a
  // fresh page costs far more than copying it).
  if (capacity_ < bytes) {
    capacity_ = bytes + bytes / 4;
    buffer_ = AllocateBuffer(capacity_);
  }
  char* at = buffer_.get() + offset;
  for (const AgentGradient* g : parts) {
    EncodeGradientTo(*g, at);
    at += EncodedSize(*g);
  }
  GatherInPlace(buffer_.get(), sizes);
  // Every rank's records in rank order are the episodes in index order
  // (contiguous shares): sum them in that order.
  total.Clear();
  const char* next = buffer_.get();
  const char* end = buffer_.get() + bytes;
  while (next != end) next = AddEncodedGradient(next, end, total);
  ++stats_.reduces;
  stats_.bytes += static_cast<double>(bytes);
  stats_.wait_seconds += std::chrono::duration<double>(t1 - t0).count();
  stats_.seconds += std::chrono::duration<double>(Clock::now() - t0).count();
}

}  // namespace spikefly::engine
