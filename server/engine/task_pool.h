// One pool of worker threads shared by every run of a server: each run's
// batch (Executor::Run from the run's own thread) is queued, and the workers
// take tasks from the queued batches in turn, one task at a time, so runs
// share the workers fairly and the machine never runs more episode threads
// than the pool has. The caller of Run only waits.
#ifndef SPIKEFLY_SERVER_ENGINE_TASK_POOL_H_
#define SPIKEFLY_SERVER_ENGINE_TASK_POOL_H_

#include <condition_variable>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "server/engine/executor.h"

namespace spikefly::engine {

class TaskPool final : public Executor {
 public:
  // threads in [1, 256].
  explicit TaskPool(int threads);
  ~TaskPool() override;
  TaskPool(const TaskPool&) = delete;
  TaskPool& operator=(const TaskPool&) = delete;

  int slots() const override { return static_cast<int>(threads_.size()); }
  // Safe to call from several threads at once (not from a task).
  void Run(int n, const std::function<void(int task, int worker)>& fn) override;

 private:
  struct Batch {
    const std::function<void(int, int)>* fn = nullptr;
    int n = 0;
    int next = 0;  // next task to hand out
    int done = 0;
    std::exception_ptr error;
    std::condition_variable finished;
  };
  void Work(int worker);

  std::mutex mu_;
  std::condition_variable work_;
  std::vector<Batch*> batches_;  // batches with tasks left to hand out
  std::size_t turn_ = 0;         // the batch that gives the next task
  bool stop_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_TASK_POOL_H_
