#include "server/engine/gradient_reduce.h"

#include <chrono>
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

std::string EncodeGradient(const AgentGradient& g) {
  std::vector<std::uint32_t> cols;
  for (std::size_t c = 0; c < g.touched.size(); ++c)
    if (g.touched[c]) cols.push_back(static_cast<std::uint32_t>(c));
  const Weights& b0 = g.blocks[0];
  std::string out;
  std::size_t size = sizeof(std::uint32_t) * (1 + cols.size()) + cols.size() * static_cast<std::size_t>(b0.rows()) * sizeof(Scalar);
  for (std::size_t b = 1; b < g.blocks.size(); ++b) size += static_cast<std::size_t>(g.blocks[b].size()) * sizeof(Scalar);
  out.reserve(size);
  const auto n = static_cast<std::uint32_t>(cols.size());
  Put(out, &n, sizeof n);
  Put(out, cols.data(), cols.size() * sizeof(std::uint32_t));
  // Weights are column-major: a column is contiguous.
  for (std::uint32_t c : cols) Put(out, b0.col(c).data(), static_cast<std::size_t>(b0.rows()) * sizeof(Scalar));
  for (std::size_t b = 1; b < g.blocks.size(); ++b) PutBlock(out, g.blocks[b]);
  return out;
}

void DecodeGradient(std::string_view bytes, AgentGradient& g) {
  g.Clear();
  std::size_t at = 0;
  std::uint32_t n = 0;
  Get(bytes, at, &n, sizeof n);
  if (n > g.touched.size()) throw std::runtime_error("gradient record: more columns than the agent has");
  std::vector<std::uint32_t> cols(n);
  Get(bytes, at, cols.data(), n * sizeof(std::uint32_t));
  Weights& b0 = g.blocks[0];
  for (std::uint32_t c : cols) {
    if (c >= g.touched.size()) throw std::runtime_error("gradient record: column out of range");
    Get(bytes, at, b0.col(c).data(), static_cast<std::size_t>(b0.rows()) * sizeof(Scalar));
    g.touched[c] = 1;
  }
  for (std::size_t b = 1; b < g.blocks.size(); ++b) GetBlock(bytes, at, g.blocks[b]);
  if (at != bytes.size()) throw std::runtime_error("gradient record: trailing bytes (shape mismatch between ranks?)");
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
  const auto t0 = std::chrono::steady_clock::now();
  std::vector<std::string> local;
  local.reserve(parts.size());
  for (const AgentGradient* g : parts) local.push_back(EncodeGradient(*g));
  const std::vector<std::string> all = AllGather(std::move(local));
  if (scratch_.blocks.size() != total.blocks.size()) scratch_ = total;
  total.Clear();
  for (const std::string& bytes : all) {
    DecodeGradient(bytes, scratch_);
    total.Add(scratch_);
    stats_.bytes += static_cast<double>(bytes.size());
  }
  ++stats_.reduces;
  stats_.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace spikefly::engine
