// The training threads. Two queues of closures: jobs (work a request waits
// for: create, resume, stop, delete, weights, evaluation) always run first;
// units (one unit of one run's training; the run re-queues its next unit
// when one ends) run in turn, so every active run advances. Knows nothing
// of runs, files or HTTP. Inside a unit, a trainer's parallel work (a ball
// run's episodes) goes to episodes(): one pool of `workers` threads shared
// by every run, so the machine runs at most `workers` episodes at a time
// however many runs are active, and the runs share it fairly.
#ifndef SPIKEFLY_SERVER_RUNS_SCHEDULER_H_
#define SPIKEFLY_SERVER_RUNS_SCHEDULER_H_

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "server/engine/task_pool.h"

namespace spikefly::server {

class Scheduler {
 public:
  // Starts `workers` threads (>= 1; std::invalid_argument otherwise).
  explicit Scheduler(int workers);
  ~Scheduler();
  Scheduler(const Scheduler&) = delete;
  Scheduler& operator=(const Scheduler&) = delete;

  // Queues a job ahead of every unit. Returns false (and drops the job) when
  // shutting down.
  bool Submit(std::function<void()> job);
  // Queues one unit of training behind the other units. Dropped when
  // shutting down.
  void Ready(std::function<void()> unit);

  int workers() const { return workers_; }
  // The episode pool (workers() threads), for Trainer::UseExecutor.
  engine::Executor& episodes() const { return *episodes_; }

  // Stops taking work; the threads finish their current job or unit. Returns
  // false if one did not finish by the deadline (its thread is detached: the
  // caller must then exit without destroying what it uses). Queued jobs are
  // destroyed unrun (their captured responders with them). Idempotent.
  bool Shutdown(std::chrono::milliseconds deadline);

 private:
  void Loop();

  int workers_;
  std::unique_ptr<engine::TaskPool> episodes_;  // outlives the unit threads (declared first)
  std::mutex mu_;  // guards the queues, stopping_ and running_
  std::condition_variable cv_;
  std::condition_variable exit_cv_;
  std::deque<std::function<void()>> jobs_;
  std::deque<std::function<void()>> units_;
  bool stopping_ = false;
  int running_ = 0;  // threads not yet out of Loop
  std::vector<std::thread> threads_;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_SCHEDULER_H_
