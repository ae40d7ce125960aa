#include "server/engine/mpi_reducer.h"

#include <mpi.h>

#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <mutex>
#include <stdexcept>

namespace spikefly::engine {
namespace {

void Check(int rc, const char* call) {
  if (rc == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, text, &len);
  throw std::runtime_error(std::string(call) + " failed: " + std::string(text, static_cast<std::size_t>(len)) +
                           " (did another rank die?)");
}

// MPI's int counts and displacements of buffers laid out back to back.
void Layout(std::span<const std::size_t> sizes, std::vector<int>& counts, std::vector<int>& displs) {
  counts.resize(sizes.size());
  displs.resize(sizes.size());
  std::uint64_t total = 0;
  for (std::size_t r = 0; r < sizes.size(); ++r) {
    if (total + sizes[r] > static_cast<std::uint64_t>(INT32_MAX))
      throw std::runtime_error("MPI: more than 2 GiB in one collective");
    displs[r] = static_cast<int>(total);
    counts[r] = static_cast<int>(sizes[r]);
    total += sizes[r];
  }
}

}  // namespace

bool LaunchedByMpi() {
  for (const char* var : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (std::getenv(var) != nullptr) return true;
  return false;
}

MpiWorld::MpiWorld() {
  int provided = 0;
  // Serialized: the episode threads draw from MpiCounter (under its lock);
  // every other call comes from the main thread.
  Check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_SERIALIZED, &provided), "MPI_Init_thread");
  serialized_ = provided >= MPI_THREAD_SERIALIZED;
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  Check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
  Check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "MPI_Comm_size");
  MPI_Comm node = MPI_COMM_NULL;
  Check(MPI_Comm_split_type(MPI_COMM_WORLD, MPI_COMM_TYPE_SHARED, 0, MPI_INFO_NULL, &node), "MPI_Comm_split_type");
  int node_size = 0;
  Check(MPI_Comm_size(node, &node_size), "MPI_Comm_size");
  MPI_Comm_free(&node);
  // The same answer on every rank: all on one node, or not.
  one_node_ = node_size == size_;
}

MpiWorld::~MpiWorld() { MPI_Finalize(); }

std::vector<std::string> MpiWorld::AllGather(const std::vector<std::string>& local) const {
  // Per rank: record count, then each record's size, then the bytes.
  std::vector<std::uint64_t> header{local.size()};
  std::string bytes;
  for (const std::string& r : local) {
    header.push_back(r.size());
    bytes += r;
  }
  const int n = size_;
  std::vector<int> header_counts(static_cast<std::size_t>(n)), byte_counts(static_cast<std::size_t>(n));
  const int my_header = static_cast<int>(header.size());
  const std::uint64_t my_bytes_u = bytes.size();
  if (my_bytes_u > static_cast<std::uint64_t>(INT32_MAX)) throw std::runtime_error("MPI gather: more than 2 GiB from one rank");
  const int my_bytes = static_cast<int>(my_bytes_u);
  int mine[2] = {my_header, my_bytes};
  std::vector<int> counts(2 * static_cast<std::size_t>(n));
  Check(MPI_Allgather(mine, 2, MPI_INT, counts.data(), 2, MPI_INT, MPI_COMM_WORLD), "MPI_Allgather");
  std::vector<int> header_displs(static_cast<std::size_t>(n)), byte_displs(static_cast<std::size_t>(n));
  int header_total = 0;
  long long byte_total = 0;
  for (int r = 0; r < n; ++r) {
    header_counts[static_cast<std::size_t>(r)] = counts[2 * static_cast<std::size_t>(r)];
    byte_counts[static_cast<std::size_t>(r)] = counts[2 * static_cast<std::size_t>(r) + 1];
    header_displs[static_cast<std::size_t>(r)] = header_total;
    byte_displs[static_cast<std::size_t>(r)] = static_cast<int>(byte_total);
    header_total += header_counts[static_cast<std::size_t>(r)];
    byte_total += byte_counts[static_cast<std::size_t>(r)];
  }
  if (byte_total > INT32_MAX) throw std::runtime_error("MPI gather: more than 2 GiB in one gather");
  std::vector<std::uint64_t> all_header(static_cast<std::size_t>(header_total));
  std::string all_bytes(static_cast<std::size_t>(byte_total), '\0');
  Check(MPI_Allgatherv(header.data(), my_header, MPI_UINT64_T, all_header.data(), header_counts.data(),
                       header_displs.data(), MPI_UINT64_T, MPI_COMM_WORLD),
        "MPI_Allgatherv");
  Check(MPI_Allgatherv(bytes.data(), my_bytes, MPI_BYTE, all_bytes.data(), byte_counts.data(), byte_displs.data(),
                       MPI_BYTE, MPI_COMM_WORLD),
        "MPI_Allgatherv");
  std::vector<std::string> out;
  std::size_t h = 0, at = 0;
  for (int r = 0; r < n; ++r) {
    const std::uint64_t records = all_header[h++];
    for (std::uint64_t i = 0; i < records; ++i) {
      const std::uint64_t len = all_header[h++];
      out.push_back(all_bytes.substr(at, len));
      at += len;
    }
  }
  return out;
}

std::vector<std::size_t> MpiWorld::AllGatherSizes(std::size_t mine) const {
  const auto m = static_cast<std::uint64_t>(mine);
  std::vector<std::uint64_t> all(static_cast<std::size_t>(size_));
  Check(MPI_Allgather(&m, 1, MPI_UINT64_T, all.data(), 1, MPI_UINT64_T, MPI_COMM_WORLD), "MPI_Allgather");
  return {all.begin(), all.end()};
}

void MpiWorld::AllGatherInPlace(char* all, std::span<const std::size_t> sizes) const {
  if (sizes.size() != static_cast<std::size_t>(size_)) throw std::logic_error("AllGatherInPlace: one size per rank expected");
  std::vector<int> counts, displs;
  Layout(sizes, counts, displs);
  Check(MPI_Allgatherv(MPI_IN_PLACE, 0, MPI_DATATYPE_NULL, all, counts.data(), displs.data(), MPI_BYTE, MPI_COMM_WORLD),
        "MPI_Allgatherv");
}

std::vector<std::size_t> MpiWorld::AllToAllSizes(std::span<const std::size_t> to_each) const {
  if (to_each.size() != static_cast<std::size_t>(size_)) throw std::logic_error("AllToAllSizes: one size per rank expected");
  const std::vector<std::uint64_t> mine(to_each.begin(), to_each.end());
  std::vector<std::uint64_t> from(mine.size());
  Check(MPI_Alltoall(mine.data(), 1, MPI_UINT64_T, from.data(), 1, MPI_UINT64_T, MPI_COMM_WORLD), "MPI_Alltoall");
  return {from.begin(), from.end()};
}


void MpiWorld::AllToAll(const char* send, std::span<const std::size_t> to_each, char* recv,
                        std::span<const std::size_t> from_each) const {
  if (to_each.size() != static_cast<std::size_t>(size_) || from_each.size() != static_cast<std::size_t>(size_))
    throw std::logic_error("AllToAll: one size per rank expected");
  std::vector<int> send_counts, send_displs, recv_counts, recv_displs;
  Layout(to_each, send_counts, send_displs);
  Layout(from_each, recv_counts, recv_displs);
  Check(MPI_Alltoallv(send, send_counts.data(), send_displs.data(), MPI_BYTE, recv, recv_counts.data(),
                      recv_displs.data(), MPI_BYTE, MPI_COMM_WORLD),
        "MPI_Alltoallv");
}

std::string MpiWorld::Broadcast(std::string bytes) const {
  std::uint64_t len = bytes.size();
  Check(MPI_Bcast(&len, 1, MPI_UINT64_T, 0, MPI_COMM_WORLD), "MPI_Bcast");
  if (len > static_cast<std::uint64_t>(INT32_MAX)) throw std::runtime_error("MPI broadcast: more than 2 GiB");
  bytes.resize(len);
  Check(MPI_Bcast(bytes.data(), static_cast<int>(len), MPI_BYTE, 0, MPI_COMM_WORLD), "MPI_Bcast");
  return bytes;
}

struct MpiCounter::Window {
  MPI_Win win = MPI_WIN_NULL;
  std::int64_t* value = nullptr;
  std::mutex mu;
};

MpiCounter::MpiCounter(const MpiWorld& world) : window_(std::make_unique<Window>()) {
  const MPI_Aint bytes = world.rank() == 0 ? static_cast<MPI_Aint>(sizeof(std::int64_t)) : 0;
  Check(MPI_Win_allocate(bytes, sizeof(std::int64_t), MPI_INFO_NULL, MPI_COMM_WORLD, &window_->value, &window_->win),
        "MPI_Win_allocate");
  MPI_Win_set_errhandler(window_->win, MPI_ERRORS_RETURN);
  if (world.rank() == 0) *window_->value = 0;
  Check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");  // rank 0's zero before anyone adds
  Check(MPI_Win_lock_all(MPI_MODE_NOCHECK, window_->win), "MPI_Win_lock_all");
}

MpiCounter::~MpiCounter() {
  MPI_Win_unlock_all(window_->win);
  MPI_Win_free(&window_->win);
}

std::int64_t MpiCounter::FetchIncrement() {
  std::lock_guard<std::mutex> lock(window_->mu);
  const std::int64_t one = 1;
  std::int64_t before = 0;
  Check(MPI_Fetch_and_op(&one, &before, MPI_INT64_T, 0, 0, MPI_SUM, window_->win), "MPI_Fetch_and_op");
  Check(MPI_Win_flush(0, window_->win), "MPI_Win_flush");
  return before;
}

std::int64_t MpiReducer::Draw() {
  if (!counter_) throw std::logic_error("MpiReducer: no shared counter to draw from");
  return counter_->FetchIncrement() - base_;
}

void MpiWorld::Barrier() const { Check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier"); }

void MpiWorld::Abort(int code) const {
  std::fflush(stdout);
  std::fflush(stderr);
  MPI_Abort(MPI_COMM_WORLD, code);
  std::abort();
}

}  // namespace spikefly::engine
