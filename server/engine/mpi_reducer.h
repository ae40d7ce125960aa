// The MPI backend of the engine's reduce (gradient_reduce.h): one process
// per MPI rank, the episodes of a batch split across ranks by index, each
// column of the gradient summed by its owner rank in episode order and the
// owners' slices of the total gathered by every rank.
// This header shows no MPI type; only mpi_reducer.cc includes <mpi.h>, and
// only the engine's MPI library and the CLI link MPI.
#ifndef SPIKEFLY_SERVER_ENGINE_MPI_REDUCER_H_
#define SPIKEFLY_SERVER_ENGINE_MPI_REDUCER_H_

#include <cstddef>
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include "server/engine/gradient_reduce.h"

namespace spikefly::engine {

// True when this process was started by an MPI launcher (mpirun, srun
// --mpi=pmix): the launcher's environment variables are set.
bool LaunchedByMpi();

// MPI for the life of the object: MPI_Init_thread (funneled: only the
// calling thread talks MPI) on construction, MPI_Finalize on destruction.
// One per process. Errors return (MPI_ERRORS_RETURN) and become
// std::runtime_error naming the call.
class MpiWorld {
 public:
  MpiWorld();
  ~MpiWorld();
  MpiWorld(const MpiWorld&) = delete;
  MpiWorld& operator=(const MpiWorld&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  // Every rank's records in rank order, on every rank (MPI_Allgather of the
  // sizes, then MPI_Allgatherv of the bytes).
  std::vector<std::string> AllGather(const std::vector<std::string>& local) const;
  // Every rank's `mine`, in rank order (MPI_Allgather).
  std::vector<std::size_t> AllGatherSizes(std::size_t mine) const;
  // `all` holds this rank's sizes[rank()] bytes at its offset (the sum of
  // the sizes before it); receives every other rank's bytes at theirs
  // (MPI_Allgatherv in place: no staging copy).
  void AllGatherInPlace(char* all, std::span<const std::size_t> sizes) const;
  // What every rank sends this one, given what this one sends each
  // (MPI_Alltoall).
  std::vector<std::size_t> AllToAllSizes(std::span<const std::size_t> to_each) const;
  // Each rank's slice of `send` (to_each, back to back in rank order) to
  // that rank; every rank's bytes for this one into `recv`, back to back in
  // rank order (MPI_Alltoallv).
  void AllToAll(const char* send, std::span<const std::size_t> to_each, char* recv,
                std::span<const std::size_t> from_each) const;
  // Rank 0's bytes on every rank.
  std::string Broadcast(std::string bytes) const;
  void Barrier() const;
  // Ends every rank of the job with `code` (after a message on stderr).
  [[noreturn]] void Abort(int code) const;
  // Every rank runs on this rank's machine (one shared-memory node).
  bool one_node() const { return one_node_; }
  // MPI gave MPI_THREAD_SERIALIZED (any thread may call, one at a time).
  bool serialized() const { return serialized_; }

 private:
  int rank_ = 0;
  int size_ = 1;
  bool one_node_ = true;
  bool serialized_ = false;
};

// A 64-bit counter on rank 0 that every rank fetches and increments
// (MPI one-sided: MPI_Fetch_and_op in a passive-target epoch that lasts
// the object's life). Constructed and destroyed by every rank together.
// On one node the increment is an atomic in shared memory and never waits
// for rank 0; across machines it may wait for rank 0 to enter MPI, so the
// trainer draws from it only on one node (MpiReducer's `dynamic`).
class MpiCounter {
 public:
  explicit MpiCounter(const MpiWorld& world);
  ~MpiCounter();
  MpiCounter(const MpiCounter&) = delete;
  MpiCounter& operator=(const MpiCounter&) = delete;
  // The counter's value before adding 1 (thread-safe: calls are serialized).
  std::int64_t FetchIncrement();

 private:
  struct Window;
  std::unique_ptr<Window> window_;
};

// A reducer over the ranks of `world` (which must outlive it).
// With `dynamic` (and more than one rank, and MPI_THREAD_SERIALIZED), it
// has a shared counter to draw units from (can_draw()); every rank must
// pass the same `dynamic`.
class MpiReducer final : public RankReducer {
 public:
  explicit MpiReducer(const MpiWorld& world, ReduceProtocol protocol = ReduceProtocol::kGather, bool dynamic = false)
      : RankReducer(protocol), world_(world) {
    if (dynamic && world.size() > 1 && world.serialized()) counter_ = std::make_unique<MpiCounter>(world);
  }
  int size() const override { return world_.size(); }
  int rank() const override { return world_.rank(); }
  bool can_draw() const override { return counter_ != nullptr; }
  std::int64_t Draw() override;
  void EndRound(std::int64_t draws) override { base_ += draws; }
  std::vector<std::string> AllGather(std::vector<std::string> local) override { return world_.AllGather(local); }

 protected:
  std::vector<std::size_t> ExchangeSizes(std::span<const std::size_t> to_each) override {
    return world_.AllToAllSizes(to_each);
  }
  void Exchange(const char* send, std::span<const std::size_t> to_each, char* recv,
                std::span<const std::size_t> from_each) override {
    world_.AllToAll(send, to_each, recv, from_each);
  }
  std::vector<std::size_t> GatherSizes(std::size_t mine) override { return world_.AllGatherSizes(mine); }
  void GatherInPlace(char* all, std::span<const std::size_t> sizes) override { world_.AllGatherInPlace(all, sizes); }

 private:
  const MpiWorld& world_;
  std::unique_ptr<MpiCounter> counter_;
  std::int64_t base_ = 0;  // the counter's value when the round began
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_MPI_REDUCER_H_
