// How a batch's per-episode gradients become one update, on one process or
// several. The learner only sees this interface.
//
// The reduction is defined by episode index alone: total = g_0 + g_1 + ...
// + g_{n-1}, summed in that order, starting from zero. One process sums its
// episodes' gradients directly (LocalReducer). Several processes (MPI ranks,
// server/engine/mpi_reducer.h) each run a contiguous share of the episodes
// (rank r: ShareOf(n)), then every process gathers every episode's sparse
// gradient and sums them in the same episode order (GatherReducer), so any
// split over processes and threads gives the same bits. (An allreduce of
// per-rank partial sums would not: floating-point addition is not
// associative, and MPI_Allreduce fixes no order.)
#ifndef SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_
#define SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "server/engine/ball_agents.h"
#include "snn/network.h"

namespace spikefly::engine {

// The units [begin, end) of a batch (episodes, gridworld states) one process runs.
struct Share {
  int begin = 0;
  int end = 0;
  int size() const { return end - begin; }
};

class GradientReducer {
 public:
  virtual ~GradientReducer() = default;

  // Processes taking part (1 without MPI) and this one's index in [0, size()).
  virtual int size() const { return 1; }
  virtual int rank() const { return 0; }
  // This process's share of n units: contiguous blocks in rank order, sizes
  // differing by at most one. One process: all of them.
  Share ShareOf(int n) const { return {n * rank() / size(), n * (rank() + 1) / size()}; }

  // `parts`: the gradients of this process's share, in episode order.
  // total = the sum over every process's parts in episode order (total
  // cleared first), the same on every process.
  virtual void Reduce(std::span<const AgentGradient* const> parts, AgentGradient& total) = 0;

  // Every process's records in rank order (rank 0's first), on every
  // process: how per-unit results of a share reach everyone. One process:
  // its own records.
  virtual std::vector<std::string> AllGather(std::vector<std::string> local) = 0;
};

// One process: a fixed-order sum.
class LocalReducer final : public GradientReducer {
 public:
  void Reduce(std::span<const AgentGradient* const> parts, AgentGradient& total) override {
    total.Clear();
    for (const AgentGradient* g : parts) total.Add(*g);
  }
  std::vector<std::string> AllGather(std::vector<std::string> local) override { return local; }
};

// Several processes whose transport is a byte gather: each process encodes
// its parts into one buffer (sparse: the touched columns of block 0, then
// the other blocks whole), the buffers of every process are gathered in
// rank order into one buffer on every process, and the records are added to
// the total straight from it in episode order, exactly as LocalReducer sums
// them. The buffer lives as long as the reducer (no allocation, page fault
// or copy per batch once it reached the largest batch's size).
class GatherReducer : public GradientReducer {
 public:
  void Reduce(std::span<const AgentGradient* const> parts, AgentGradient& total) override;

  // What the reduces cost so far: count, gathered bytes (every episode's
  // gradient, as each rank holds them after the gather), wall seconds of
  // the whole reduce (encode, gather, sum; waiting for the slowest rank
  // included) and the part of them spent waiting: the exchange of the
  // buffer sizes, which returns when the slowest rank has finished its share.
  struct Stats {
    std::int64_t reduces = 0;
    double bytes = 0;
    double seconds = 0;
    double wait_seconds = 0;
  };
  const Stats& stats() const { return stats_; }

 protected:
  // The transport, in two steps. Every process's buffer size, in rank
  // order (returns when every process has called it).
  virtual std::vector<std::size_t> GatherSizes(std::size_t mine) = 0;
  // `all` holds this process's bytes at its offset (the sum of the sizes
  // of the ranks before it); fills in every other rank's bytes.
  virtual void GatherInPlace(char* all, std::span<const std::size_t> sizes) = 0;

 private:
  struct Free {
    void operator()(char* p) const { std::free(p); }
  };
  using Buffer = std::unique_ptr<char, Free>;
  static Buffer AllocateBuffer(std::size_t bytes);

  Buffer buffer_;
  std::size_t capacity_ = 0;
  Stats stats_;
};

// The sparse record of a gradient: touched column count and indices, the
// touched columns of block 0, then every other block whole (raw Scalars).
// Its size in bytes, and the record written at `out` (that many bytes).
std::size_t EncodedSize(const AgentGradient& g);
void EncodeGradientTo(const AgentGradient& g, char* out);
// Adds the record at [at, end) to `total` (column-wise, as
// AgentGradient::Add does) and returns where the next record starts.
// Throws std::runtime_error if the record does not fit total's shape.
const char* AddEncodedGradient(const char* at, const char* end, AgentGradient& total);
// The same record as a string, and back into `g` (shaped like the encoded
// gradient; cleared first).
std::string EncodeGradient(const AgentGradient& g);
void DecodeGradient(std::string_view bytes, AgentGradient& g);

// Dense blocks (the gridworld's update) as raw Scalars, and back into
// blocks of the same shapes.
std::string EncodeBlocks(const std::vector<snn::Weights>& blocks);
void DecodeBlocks(std::string_view bytes, std::vector<snn::Weights>& blocks);

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_
