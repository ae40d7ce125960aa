#include "server/engine/task_pool.h"

#include <algorithm>
#include <stdexcept>
#include <string>

namespace spikefly::engine {

TaskPool::TaskPool(int threads) {
  if (threads < 1 || threads > 256)
    throw std::invalid_argument("workers: must be in [1, 256] (got " + std::to_string(threads) + ")");
  for (int w = 0; w < threads; ++w) threads_.emplace_back([this, w] { Work(w); });
}

TaskPool::~TaskPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  work_.notify_all();
  for (std::thread& t : threads_) t.join();
}

void TaskPool::Run(int n, const std::function<void(int, int)>& fn) {
  if (n <= 0) return;
  Batch b;
  b.fn = &fn;
  b.n = n;
  std::unique_lock<std::mutex> lock(mu_);
  batches_.push_back(&b);
  work_.notify_all();
  b.finished.wait(lock, [&] { return b.done == b.n; });
  if (b.error) std::rethrow_exception(b.error);
}

void TaskPool::Work(int worker) {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    work_.wait(lock, [&] { return stop_ || !batches_.empty(); });
    if (stop_) return;
    // Round robin over the queued batches: one task each in turn.
    turn_ %= batches_.size();
    Batch* b = batches_[turn_];
    const int task = b->next++;
    if (b->next == b->n) {
      batches_.erase(batches_.begin() + static_cast<std::ptrdiff_t>(turn_));
    } else {
      ++turn_;
    }
    lock.unlock();
    std::exception_ptr error;
    try {
      (*b->fn)(task, worker);
    } catch (...) {
      error = std::current_exception();
    }
    lock.lock();
    if (error && !b->error) b->error = error;
    if (++b->done == b->n) b->finished.notify_all();
  }
}

}  // namespace spikefly::engine
