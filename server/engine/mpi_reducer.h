// The MPI backend of the engine's reduce (gradient_reduce.h): one process
// per MPI rank, the episodes of a batch split across ranks by index, every
// episode's gradient gathered by every rank and summed in episode order.
// This header shows no MPI type; only mpi_reducer.cc includes <mpi.h>, and
// only the engine's MPI library and the CLI link MPI.
#ifndef SPIKEFLY_SERVER_ENGINE_MPI_REDUCER_H_
#define SPIKEFLY_SERVER_ENGINE_MPI_REDUCER_H_

#include <cstddef>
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
  // Rank 0's bytes on every rank.
  std::string Broadcast(std::string bytes) const;
  void Barrier() const;
  // Ends every rank of the job with `code` (after a message on stderr).
  [[noreturn]] void Abort(int code) const;

 private:
  int rank_ = 0;
  int size_ = 1;
};

// A reducer over the ranks of `world` (which must outlive it).
class MpiReducer final : public GatherReducer {
 public:
  explicit MpiReducer(const MpiWorld& world) : world_(world) {}
  int size() const override { return world_.size(); }
  int rank() const override { return world_.rank(); }
  std::vector<std::string> AllGather(std::vector<std::string> local) override { return world_.AllGather(local); }

 protected:
  std::vector<std::size_t> GatherSizes(std::size_t mine) override { return world_.AllGatherSizes(mine); }
  void GatherInPlace(char* all, std::span<const std::size_t> sizes) override { world_.AllGatherInPlace(all, sizes); }

 private:
  const MpiWorld& world_;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_MPI_REDUCER_H_
