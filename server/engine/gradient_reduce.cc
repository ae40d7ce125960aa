#include "server/engine/gradient_reduce.h"

#include <sys/mman.h>

#include <algorithm>
#include <chrono>
#include <cmath>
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
  if (bytes > 0) std::memcpy(data, in.data() + at, bytes);  // an empty block's data() may be null
  at += bytes;
}

void PutBlock(std::string& out, const Weights& w) {
  Put(out, w.data(), static_cast<std::size_t>(w.size()) * sizeof(Scalar));
}

void GetBlock(std::string_view in, std::size_t& at, Weights& w) {
  Get(in, at, w.data(), static_cast<std::size_t>(w.size()) * sizeof(Scalar));
}

}  // namespace

std::vector<int> GradientReducer::RanksOfShares(int n) const {
  std::vector<int> rank_of(static_cast<std::size_t>(std::max(n, 0)), 0);
  for (int r = 0, e = 0; r < size(); ++r)
    for (const int end = n * (r + 1) / size(); e < end; ++e) rank_of[static_cast<std::size_t>(e)] = r;
  return rank_of;
}

std::vector<int> GradientReducer::AssignByCost(std::span<const double> costs) const {
  const int n = static_cast<int>(costs.size());
  std::vector<int> rank_of(static_cast<std::size_t>(n), 0);
  for (const double c : costs)
    if (!(c >= 0.0)) throw std::invalid_argument("AssignByCost: costs must be >= 0");
  if (size() == 1 || n == 0) return rank_of;
  std::vector<int> order;
  for (int i = 1; i < n; ++i) order.push_back(i);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) {
    return costs[static_cast<std::size_t>(a)] > costs[static_cast<std::size_t>(b)];
  });
  std::vector<double> load(static_cast<std::size_t>(size()), 0.0);
  load[0] = costs[0];
  for (const int i : order) {
    const auto r = static_cast<std::size_t>(std::min_element(load.begin(), load.end()) - load.begin());
    rank_of[static_cast<std::size_t>(i)] = static_cast<int>(r);
    load[r] += costs[static_cast<std::size_t>(i)];
  }
  // Then moves and swaps between the heaviest and the lightest rank while
  // one narrows their gap (the greedy pass leaves up to its last unit's cost
  // between them), the largest narrowing first; unit 0 stays.
  for (int round = 0; round < 4 * n; ++round) {
    const auto h = static_cast<int>(std::max_element(load.begin(), load.end()) - load.begin());
    const auto l = static_cast<int>(std::min_element(load.begin(), load.end()) - load.begin());
    const double gap = load[static_cast<std::size_t>(h)] - load[static_cast<std::size_t>(l)];
    double best = 0.0;  // the cost that moves from h to l
    int give = -1, take = -1;
    for (int i = 1; i < n; ++i) {
      if (rank_of[static_cast<std::size_t>(i)] != h) continue;
      const double ci = costs[static_cast<std::size_t>(i)];
      if (ci < gap && std::abs(gap - 2 * ci) < std::abs(gap - 2 * best)) best = ci, give = i, take = -1;
      for (int j = 1; j < n; ++j) {
        if (rank_of[static_cast<std::size_t>(j)] != l) continue;
        const double d = ci - costs[static_cast<std::size_t>(j)];
        if (d > 0 && d < gap && std::abs(gap - 2 * d) < std::abs(gap - 2 * best)) best = d, give = i, take = j;
      }
    }
    if (give < 0) break;
    rank_of[static_cast<std::size_t>(give)] = l;
    if (take >= 0) rank_of[static_cast<std::size_t>(take)] = h;
    load[static_cast<std::size_t>(h)] -= best;
    load[static_cast<std::size_t>(l)] += best;
  }
  return rank_of;
}

std::vector<int> GradientReducer::MineOf(std::span<const int> rank_of) const {
  std::vector<int> mine;
  for (std::size_t i = 0; i < rank_of.size(); ++i)
    if (rank_of[i] == rank()) mine.push_back(static_cast<int>(i));
  return mine;
}

RankReducer::Buffer RankReducer::AllocateBuffer(std::size_t bytes) {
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

// Calls col(index, data) for block 0's touched columns in the order the
// record lists them (sparse: first-touch order; dense: ascending).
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

std::size_t EncodedSize(const AgentGradient& g) { return OwnedSize(g, 0, 1, true); }

void EncodeGradientTo(const AgentGradient& g, char* out) { EncodeOwnedTo(g, 0, 1, true, out); }

const char* AddEncodedOwned(const char* at, const char* end, bool with_blocks, AgentGradient& total) {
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
  if (!with_blocks) return at;
  for (std::size_t b = 1; b < total.blocks.size(); ++b) {
    Weights& w = total.blocks[b];
    const std::size_t bytes = static_cast<std::size_t>(w.size()) * sizeof(Scalar);
    need(bytes);
    w += Block(reinterpret_cast<const Scalar*>(at), w.rows(), w.cols());
    at += bytes;
  }
  return at;
}

std::size_t OwnedSize(const AgentGradient& g, int owner, int ranks, bool with_blocks) {
  std::size_t cols = 0;
  ForEachTouchedColumn(g, [&](std::int32_t c, const Scalar*) { cols += OwnerOf(c, ranks) == owner ? 1 : 0; });
  std::size_t size = sizeof(std::uint32_t) * (1 + cols) + cols * static_cast<std::size_t>(g.input_rows()) * sizeof(Scalar);
  if (with_blocks)
    for (std::size_t b = 1; b < g.blocks.size(); ++b) size += static_cast<std::size_t>(g.blocks[b].size()) * sizeof(Scalar);
  return size;
}

char* EncodeOwnedTo(const AgentGradient& g, int owner, int ranks, bool with_blocks, char* out) {
  const std::size_t col_bytes = static_cast<std::size_t>(g.input_rows()) * sizeof(Scalar);
  std::uint32_t n = 0;
  ForEachTouchedColumn(g, [&](std::int32_t c, const Scalar*) { n += OwnerOf(c, ranks) == owner ? 1 : 0; });
  std::memcpy(out, &n, sizeof n);
  char* index = out + sizeof n;
  char* data = index + n * sizeof(std::uint32_t);
  ForEachTouchedColumn(g, [&](std::int32_t c, const Scalar* column) {
    if (OwnerOf(c, ranks) != owner) return;
    const auto c32 = static_cast<std::uint32_t>(c);
    std::memcpy(index, &c32, sizeof c32);
    index += sizeof c32;
    std::memcpy(data, column, col_bytes);
    data += col_bytes;
  });
  if (with_blocks) {
    for (std::size_t b = 1; b < g.blocks.size(); ++b) {
      const std::size_t bytes = static_cast<std::size_t>(g.blocks[b].size()) * sizeof(Scalar);
      std::memcpy(data, g.blocks[b].data(), bytes);
      data += bytes;
    }
  }
  return data;
}

const char* AddEncodedGradient(const char* at, const char* end, AgentGradient& total) {
  return AddEncodedOwned(at, end, true, total);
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

char* RankReducer::Grown::Reserve(std::size_t bytes) {
  if (capacity < bytes) {
    capacity = bytes + bytes / 4;
    data = AllocateBuffer(capacity);
  }
  return data.get();
}

namespace {

// Adds g's columns of block 0 that `owner` owns (and, with_blocks, the other
// blocks) to total: what AddEncodedOwned does with g's record, read in place.
void AddOwned(const AgentGradient& g, int owner, int ranks, bool with_blocks, AgentGradient& total) {
  ForEachTouchedColumn(g, [&](std::int32_t c, const Scalar* column) {
    if (OwnerOf(c, ranks) != owner) return;
    const Eigen::Map<const Eigen::Matrix<Scalar, Eigen::Dynamic, 1>> col(column, g.input_rows());
    if (total.sparse()) {
      total.input.col(static_cast<int>(c)) += col;
    } else {
      total.blocks[0].col(static_cast<Eigen::Index>(c)) += col;
      total.touched[static_cast<std::size_t>(c)] = 1;
    }
  });
  if (with_blocks)
    for (std::size_t b = 1; b < total.blocks.size(); ++b) total.blocks[b] += g.blocks[b];
}

}  // namespace

int RankReducer::CheckedRank(int r) const {
  if (r < 0 || r >= size()) throw std::logic_error("RankReducer: an episode assigned to no rank");
  return r;
}

void RankReducer::StartCursors(const char* at, std::span<const std::size_t> sizes) {
  cursor_.resize(sizes.size());
  end_.resize(sizes.size());
  for (std::size_t r = 0; r < sizes.size(); ++r) {
    cursor_[r] = at;
    at += sizes[r];
    end_[r] = at;
  }
}

void RankReducer::EndCursors() const {
  for (std::size_t r = 0; r < cursor_.size(); ++r)
    if (cursor_[r] != end_[r])
      throw std::runtime_error("RankReducer: a rank sent more records than it was assigned");
}

void RankReducer::Reduce(std::span<const AgentGradient* const> parts, std::span<const int> rank_of,
                         AgentGradient& total) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  total.Clear();
  if (size() == 1) {
    for (const AgentGradient* g : parts) total.Add(*g);
  } else if (protocol_ == ReduceProtocol::kGather) {
    GatherAll(parts, rank_of, total);
  } else {
    ByOwner(parts, rank_of, total);
  }
  ++stats_.reduces;
  stats_.seconds += std::chrono::duration<double>(Clock::now() - t0).count();
}

void RankReducer::GatherAll(std::span<const AgentGradient* const> parts, std::span<const int> rank_of,
                            AgentGradient& total) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  std::size_t mine = 0;
  for (const AgentGradient* g : parts) mine += EncodedSize(*g);
  const std::vector<std::size_t> sizes = GatherSizes(mine);
  stats_.wait_seconds += std::chrono::duration<double>(Clock::now() - t0).count();
  if (sizes.size() != static_cast<std::size_t>(size())) throw std::logic_error("RankReducer: one size per rank expected");
  std::size_t offset = 0, bytes = 0;
  for (int r = 0; r < size(); ++r) {
    if (r == rank()) offset = bytes;
    bytes += sizes[static_cast<std::size_t>(r)];
  }
  char* all = gather_.Reserve(bytes);
  char* at = all + offset;
  for (const AgentGradient* g : parts) at = EncodeOwnedTo(*g, 0, 1, true, at);  // the whole record
  const auto t_exchange = Clock::now();
  GatherInPlace(all, sizes);
  StartCursors(all, sizes);
  const auto t_sum = Clock::now();
  stats_.exchange_seconds += std::chrono::duration<double>(t_sum - t_exchange).count();
  // Sum every rank's records in episode order: rank r's records are its
  // episodes in index order, so episode e's is the next one of rank_of[e]
  // (contiguous shares, rank_of empty: rank order is episode order).
  if (rank_of.empty()) {
    for (std::size_t k = 0; k < cursor_.size(); ++k)
      while (cursor_[k] != end_[k]) cursor_[k] = AddEncodedGradient(cursor_[k], end_[k], total);
  }
  for (const int r : rank_of) {
    const auto k = static_cast<std::size_t>(CheckedRank(r));
    if (cursor_[k] == end_[k]) throw std::runtime_error("RankReducer: a rank sent fewer records than it was assigned");
    cursor_[k] = AddEncodedGradient(cursor_[k], end_[k], total);
  }
  EndCursors();
  stats_.sum_seconds += std::chrono::duration<double>(Clock::now() - t_sum).count();
  stats_.bytes += static_cast<double>(bytes - mine);
  stats_.bytes_sent += static_cast<double>(mine);
}

void RankReducer::ByOwner(std::span<const AgentGradient* const> parts, std::span<const int> rank_of,
                          AgentGradient& total) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  const int ranks = size(), me = rank();
  // (1) My episodes' records for each other rank's columns (the small
  // blocks for rank 0), back to back in rank order, episodes in order.
  to_each_.assign(static_cast<std::size_t>(ranks), 0);
  for (int d = 0; d < ranks; ++d) {
    if (d == me) continue;
    for (const AgentGradient* g : parts) to_each_[static_cast<std::size_t>(d)] += OwnedSize(*g, d, ranks, d == 0);
  }
  const std::vector<std::size_t> from_each = ExchangeSizes(to_each_);
  const auto t1 = Clock::now();
  if (from_each.size() != static_cast<std::size_t>(ranks)) throw std::logic_error("RankReducer: one size per rank expected");
  std::size_t sent = 0, received = 0;
  for (int r = 0; r < ranks; ++r) {
    sent += to_each_[static_cast<std::size_t>(r)];
    received += from_each[static_cast<std::size_t>(r)];
  }
  char* out = send_.Reserve(sent);
  for (int d = 0; d < ranks; ++d) {
    if (d == me) continue;
    for (const AgentGradient* g : parts) out = EncodeOwnedTo(*g, d, ranks, d == 0, out);
  }
  char* in = recv_.Reserve(received);
  const auto t_exchange = Clock::now();
  Exchange(send_.data.get(), to_each_, in, from_each);
  const auto t_sum = Clock::now();
  // (2) My columns over every episode in episode order: rank r's records
  // are its episodes in index order (contiguous shares, rank_of empty: rank
  // order is episode order), mine are read in place.
  const bool blocks_here = me == 0;
  if (rank_of.empty()) {
    const char* next = in;
    for (int r = 0; r < ranks; ++r) {
      if (r == me) {
        for (const AgentGradient* g : parts) AddOwned(*g, me, ranks, blocks_here, total);
        continue;
      }
      const char* end = next + from_each[static_cast<std::size_t>(r)];
      while (next != end) next = AddEncodedOwned(next, end, blocks_here, total);
    }
  } else {
    StartCursors(in, from_each);
    std::size_t own = 0;
    for (const int r : rank_of) {
      const auto k = static_cast<std::size_t>(CheckedRank(r));
      if (r == me) {
        if (own == parts.size()) throw std::logic_error("RankReducer: fewer parts than episodes assigned here");
        AddOwned(*parts[own++], me, ranks, blocks_here, total);
        continue;
      }
      if (cursor_[k] == end_[k]) throw std::runtime_error("RankReducer: a rank sent fewer records than it was assigned");
      cursor_[k] = AddEncodedOwned(cursor_[k], end_[k], blocks_here, total);
    }
    if (own != parts.size()) throw std::logic_error("RankReducer: more parts than episodes assigned here");
    EndCursors();
  }
  const auto t_slices = Clock::now();
  // (3) Every rank's slice of the total, to every rank.
  const std::size_t mine = OwnedSize(total, me, ranks, blocks_here);
  const std::vector<std::size_t> sizes = GatherSizes(mine);
  if (sizes.size() != static_cast<std::size_t>(ranks)) throw std::logic_error("RankReducer: one size per rank expected");
  std::size_t bytes = 0, offset = 0;
  for (int r = 0; r < ranks; ++r) {
    if (r == me) offset = bytes;
    bytes += sizes[static_cast<std::size_t>(r)];
  }
  char* all = gather_.Reserve(bytes);
  EncodeOwnedTo(total, me, ranks, blocks_here, all + offset);
  const auto t_gather = Clock::now();
  GatherInPlace(all, sizes);
  const auto t_copy = Clock::now();
  const char* at = all;
  for (int r = 0; r < ranks; ++r) {
    const char* end = at + sizes[static_cast<std::size_t>(r)];
    // Adding into total's untouched (zero) columns copies the owner's sums
    // exactly: x + 0 is x for every x a sum from +0 can hold (never -0).
    if (r != me && AddEncodedOwned(at, end, r == 0, total) != end)
      throw std::runtime_error("gradient slice: size mismatch between ranks");
    at = end;
  }
  const auto t_end = Clock::now();
  stats_.exchange_seconds += std::chrono::duration<double>((t_sum - t_exchange) + (t_copy - t_gather)).count();
  stats_.sum_seconds += std::chrono::duration<double>((t_slices - t_sum) + (t_end - t_copy)).count();
  stats_.bytes += static_cast<double>(received + bytes - mine);
  stats_.bytes_sent += static_cast<double>(sent + mine);
  stats_.wait_seconds += std::chrono::duration<double>(t1 - t0).count();
}

}  // namespace spikefly::engine
