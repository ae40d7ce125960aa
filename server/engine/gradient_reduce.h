// How a batch's per-episode gradients become one update, on one process or
// several. The learner only sees this interface.
//
// The reduction is defined by episode index alone: total = g_0 + g_1 + ...
// + g_{n-1}, summed in that order, starting from zero. One process sums its
// episodes' gradients directly (LocalReducer). Several processes (MPI ranks,
// server/engine/mpi_reducer.h) each run a share of the episodes (a
// contiguous one, ShareOf(n), or any assignment, AssignByCost) and reduce
// in one of two ways (RankReducer): every
// rank gathers every episode's sparse gradient and sums them all in episode
// order (kGather), or by column owner (kOwner): block 0's column c belongs
// to rank c mod R, every rank sends each owner its episodes' entries in the
// owner's columns, each owner sums its columns over all episodes in episode
// order, and the owned slices of the total are gathered by every rank. Each
// entry's sum is the one-process sum either way, so any split over
// processes and threads gives the same bits. (An allreduce of per-rank
// partial sums would not: floating-point addition is not associative, and
// MPI_Allreduce fixes no order.)
#ifndef SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_
#define SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <memory>
#include <span>
#include <stdexcept>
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
  // The rank of each of n units under ShareOf(n).
  std::vector<int> RanksOfShares(int n) const;
  // Which process runs each of the units with these expected costs
  // (rank_of[i]), balanced: the costliest unit first, each to the process
  // with the least cost so far (ties to the lower rank; unit 0, whose
  // episode carries the batch's raster, to process 0). Unlike contiguous
  // shares this is not bound to unit edges: two shares of eight ~8 ms
  // episodes end within a fraction of an episode of each other, not up to
  // one. Every process computes the same assignment from the same costs
  // (summed in a fixed order). One process: all zeros.
  std::vector<int> AssignByCost(std::span<const double> costs) const;
  // The units rank_of gives this process, in index order.
  std::vector<int> MineOf(std::span<const int> rank_of) const;

  // Dynamic scheduling: a counter shared by every process. Draw() returns
  // the round's next value (0, 1, 2, ... over every process's calls
  // together, in the order they come; safe from several threads of a
  // process) and EndRound(draws), called by every process with the same
  // number (every process's draws of the round summed), starts the next
  // round at 0. A process that is slowed (a busy core) then draws fewer
  // units and the others more, where AssignByCost's fixed shares would
  // make every other process wait for it. Only when can_draw().
  virtual bool can_draw() const { return false; }
  virtual std::int64_t Draw() { throw std::logic_error("GradientReducer: no shared counter to draw from"); }
  virtual void EndRound(std::int64_t) {}

  // `parts`: the gradients of this process's units, in index order; rank_of:
  // the process of each of the batch's units (empty: contiguous shares in
  // rank order, as ShareOf gives). total = the sum over every process's
  // parts in unit (episode) order (total cleared first), the same on every
  // process.
  virtual void Reduce(std::span<const AgentGradient* const> parts, std::span<const int> rank_of,
                      AgentGradient& total) = 0;
  void Reduce(std::span<const AgentGradient* const> parts, AgentGradient& total) { Reduce(parts, {}, total); }

  // Every process's records in rank order (rank 0's first), on every
  // process: how per-unit results of a share reach everyone. One process:
  // its own records.
  virtual std::vector<std::string> AllGather(std::vector<std::string> local) = 0;
};

// One process: a fixed-order sum.
class LocalReducer final : public GradientReducer {
 public:
  using GradientReducer::Reduce;
  void Reduce(std::span<const AgentGradient* const> parts, std::span<const int>, AgentGradient& total) override {
    total.Clear();
    for (const AgentGradient* g : parts) total.Add(*g);
  }
  std::vector<std::string> AllGather(std::vector<std::string> local) override { return local; }
};

// How several processes reduce (RankReducer).
//  kGather: each process encodes its episodes' records into one buffer, the
//    buffers of every process are gathered in rank order on every process
//    (one allgather), and every process adds all records to its total in
//    episode order. Per rank per batch: receives (R-1)/R of the records,
//    sums all of them.
//  kOwner: (1) each process encodes, for every other one, its episodes'
//    records restricted to that rank's columns of block 0 (column c belongs
//    to rank c mod R; the other, small blocks go to rank 0), delivered by an
//    all-to-all; (2) each sums its own columns over every episode in episode
//    order, its own episodes read in place; (3) the owned slices of the
//    total (rank 0's with the small blocks) are allgathered and copied into
//    every total. Per rank: receives 1/R of the others' records plus (R-1)/R
//    of the total's touched columns, sums 1/R of the records.
// On 2 ranks of one machine kGather is the faster (docs/multi-machine.md:
// the total's touched columns, the union over a batch, outweigh the records
// kOwner saves); kOwner's traffic and summing per rank shrink as 1/R.
enum class ReduceProtocol { kGather, kOwner };

// Several processes over a byte transport (two collectives: an all-to-all
// and an allgather). The buffers live as long as the reducer (no
// allocation, page fault or copy per batch once they reached the largest
// batch's size).
class RankReducer : public GradientReducer {
 public:
  explicit RankReducer(ReduceProtocol protocol = ReduceProtocol::kGather) : protocol_(protocol) {}
  ReduceProtocol protocol() const { return protocol_; }
  using GradientReducer::Reduce;
  void Reduce(std::span<const AgentGradient* const> parts, std::span<const int> rank_of,
              AgentGradient& total) override;

  // What the reduces cost so far: count, bytes received (records of other
  // ranks' episodes; kOwner: and the other ranks' slices of the total), bytes sent,
  // wall seconds of the whole reduce (encode, exchange, sum, gather; waiting
  // for the slowest rank included) and the part of them spent waiting: the
  // exchange of the buffer sizes, which returns when the slowest rank has
  // finished its share; the time the exchanges of the records took, and the
  // summing (the rest of `seconds` is encoding).
  struct Stats {
    std::int64_t reduces = 0;
    double bytes = 0;
    double bytes_sent = 0;
    double seconds = 0;
    double wait_seconds = 0;
    double exchange_seconds = 0;  // in the transport's exchanges of the records (and kOwner's slices)
    double sum_seconds = 0;       // adding the records (and kOwner's slices) into the total
  };
  const Stats& stats() const { return stats_; }

 protected:
  // The transport. Sizes: `to_each[d]` bytes for rank d (to_each[rank()]
  // is 0); returns what every rank sends this one, in rank order (returns
  // when every process has called it).
  virtual std::vector<std::size_t> ExchangeSizes(std::span<const std::size_t> to_each) = 0;
  // Sends send[offsets of to_each] to each rank and receives each rank's
  // bytes for this one at recv, back to back in rank order.
  virtual void Exchange(const char* send, std::span<const std::size_t> to_each, char* recv,
                        std::span<const std::size_t> from_each) = 0;
  // Every process's buffer size, in rank order.
  virtual std::vector<std::size_t> GatherSizes(std::size_t mine) = 0;
  // `all` holds this process's bytes at its offset (the sum of the sizes
  // of the ranks before it); fills in every other rank's bytes.
  virtual void GatherInPlace(char* all, std::span<const std::size_t> sizes) = 0;

 private:
  struct Free {
    void operator()(char* p) const { std::free(p); }
  };
  using Buffer = std::unique_ptr<char, Free>;
  // A buffer of at least `bytes`, grown with headroom, never shrunk and
  // never zero-filled.
  struct Grown {
    Buffer data;
    std::size_t capacity = 0;
    char* Reserve(std::size_t bytes);
  };
  static Buffer AllocateBuffer(std::size_t bytes);
  void GatherAll(std::span<const AgentGradient* const> parts, std::span<const int> rank_of, AgentGradient& total);
  // Cursors over records back to back, `sizes` bytes per rank from `at`;
  // EndCursors throws unless every other rank's records were all read.
  int CheckedRank(int r) const;
  void StartCursors(const char* at, std::span<const std::size_t> sizes);
  void EndCursors() const;
  void ByOwner(std::span<const AgentGradient* const> parts, std::span<const int> rank_of, AgentGradient& total);

  ReduceProtocol protocol_;
  Grown send_, recv_, gather_;
  std::vector<std::size_t> to_each_;
  std::vector<const char*> cursor_, end_;  // per rank: its next record and its records' end
  Stats stats_;
};

// Block 0's column c belongs to rank OwnerOf(c, ranks) in the reduce.
inline int OwnerOf(std::int32_t c, int ranks) { return static_cast<int>(c % ranks); }

// The sparse record of a gradient: touched column count and indices, the
// touched columns of block 0, then every other block whole (raw Scalars).
// Its size in bytes, and the record written at `out` (that many bytes).
std::size_t EncodedSize(const AgentGradient& g);
void EncodeGradientTo(const AgentGradient& g, char* out);
// Adds the record at [at, end) to `total` (column-wise, as
// AgentGradient::Add does) and returns where the next record starts.
// Throws std::runtime_error if the record does not fit total's shape.
const char* AddEncodedGradient(const char* at, const char* end, AgentGradient& total);

// The same record restricted to the columns of block 0 that rank `owner`
// of `ranks` owns, with the other blocks only if `with_blocks`: its size,
// the record, and adding one to a total (AddEncodedGradient when
// with_blocks and ranks == 1).
std::size_t OwnedSize(const AgentGradient& g, int owner, int ranks, bool with_blocks);
char* EncodeOwnedTo(const AgentGradient& g, int owner, int ranks, bool with_blocks, char* out);
const char* AddEncodedOwned(const char* at, const char* end, bool with_blocks, AgentGradient& total);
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
