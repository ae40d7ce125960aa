#include "server/engine/thread_pool.h"

#include <stdexcept>
#include <string>

namespace spikefly::engine {

ThreadPool::ThreadPool(int threads) : threads_(threads) {
  if (threads < 1 || threads > 256)
    throw std::invalid_argument("threads: must be in [1, 256] (got " + std::to_string(threads) + ")");
  // Worker 0 is the calling thread.
  for (int w = 1; w < threads; ++w) workers_.emplace_back([this, w] { Work(w); });
}

ThreadPool::~ThreadPool() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  start_.notify_all();
  for (std::thread& t : workers_) t.join();
}

void ThreadPool::Run(int n, const std::function<void(int, int)>& fn) {
  if (n <= 0) return;
  {
    std::lock_guard<std::mutex> lock(mu_);
    job_ = &fn;
    n_tasks_ = n;
    next_.store(0);
    busy_ = threads_ - 1;
    error_ = nullptr;
    ++generation_;
  }
  start_.notify_all();
  // The caller works too.
  for (int task; (task = next_.fetch_add(1)) < n;) {
    try {
      fn(task, 0);
    } catch (...) {
      std::lock_guard<std::mutex> lock(mu_);
      if (!error_) error_ = std::current_exception();
    }
  }
  std::unique_lock<std::mutex> lock(mu_);
  done_.wait(lock, [this] { return busy_ == 0; });
  job_ = nullptr;
  if (error_) std::rethrow_exception(error_);
}

void ThreadPool::Work(int worker) {
  std::uint64_t seen = 0;
  for (;;) {
    const std::function<void(int, int)>* job = nullptr;
    int n = 0;
    {
      std::unique_lock<std::mutex> lock(mu_);
      start_.wait(lock, [&] { return stop_ || generation_ != seen; });
      if (stop_) return;
      seen = generation_;
      job = job_;
      n = n_tasks_;
    }
    for (int task; (task = next_.fetch_add(1)) < n;) {
      try {
        (*job)(task, worker);
      } catch (...) {
        std::lock_guard<std::mutex> lock(mu_);
        if (!error_) error_ = std::current_exception();
      }
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      --busy_;
    }
    done_.notify_all();
  }
}

}  // namespace spikefly::engine
