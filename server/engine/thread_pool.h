// A fixed pool of worker threads for the engine's batches: Run(n, fn) calls
// fn(task, worker) for task = 0 .. n-1, spread over the workers, and returns
// when every task is done. Which worker runs which task is not fixed, so a
// task must depend only on its index (results are reduced by index).
#ifndef SPIKEFLY_SERVER_ENGINE_THREAD_POOL_H_
#define SPIKEFLY_SERVER_ENGINE_THREAD_POOL_H_

#include <atomic>
#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "server/engine/executor.h"

namespace spikefly::engine {

class ThreadPool final : public Executor {
 public:
  // threads >= 1; with 1 the tasks run on the calling thread.
  explicit ThreadPool(int threads);
  ~ThreadPool() override;
  ThreadPool(const ThreadPool&) = delete;
  ThreadPool& operator=(const ThreadPool&) = delete;

  int size() const { return threads_; }
  int slots() const override { return threads_; }
  // Runs fn(task, worker) for every task in [0, n); worker in [0, size()).
  // The first exception thrown by a task is rethrown here.
  void Run(int n, const std::function<void(int task, int worker)>& fn) override;

 private:
  void Work(int worker);

  int threads_;
  std::vector<std::thread> workers_;
  std::mutex mu_;
  std::condition_variable start_, done_;
  const std::function<void(int, int)>* job_ = nullptr;
  int n_tasks_ = 0;
  std::atomic<int> next_{0};
  int busy_ = 0;
  std::uint64_t generation_ = 0;
  bool stop_ = false;
  std::exception_ptr error_;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_THREAD_POOL_H_
