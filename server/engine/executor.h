// Where a trainer's batches run: Run(n, fn) calls fn(task, worker) for task =
// 0 .. n-1 and returns when every task is done. `worker` is a scratch slot in
// [0, slots()): two tasks running at the same time never share one, so a
// trainer keeps one environment and one agent worker per slot. Which slot
// runs which task is not fixed, so a task must depend only on its index
// (results are reduced by index): a run's result does not depend on the
// executor or on how many threads it got.
#ifndef SPIKEFLY_SERVER_ENGINE_EXECUTOR_H_
#define SPIKEFLY_SERVER_ENGINE_EXECUTOR_H_

#include <functional>

namespace spikefly::engine {

class Executor {
 public:
  virtual ~Executor() = default;
  // Scratch slots (= threads that may run tasks at once).
  virtual int slots() const = 0;
  // Runs fn(task, worker) for every task in [0, n); the first exception
  // thrown by a task is rethrown here.
  virtual void Run(int n, const std::function<void(int task, int worker)>& fn) = 0;
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_EXECUTOR_H_
