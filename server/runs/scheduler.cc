#include "server/runs/scheduler.h"

#include <stdexcept>
#include <string>

namespace spikefly::server {

Scheduler::Scheduler(int workers) : workers_(workers) {
  if (workers < 1) throw std::invalid_argument("workers: must be at least 1 (got " + std::to_string(workers) + ")");
  episodes_ = std::make_unique<engine::TaskPool>(workers);
  running_ = workers;
  for (int i = 0; i < workers; ++i) threads_.emplace_back([this] { Loop(); });
}

Scheduler::~Scheduler() { Shutdown(std::chrono::seconds(10)); }

bool Scheduler::Submit(std::function<void()> job) {
  {
    std::lock_guard lock(mu_);
    if (stopping_) return false;
    jobs_.push_back(std::move(job));
  }
  cv_.notify_one();
  return true;
}

void Scheduler::Ready(std::function<void()> unit) {
  {
    std::lock_guard lock(mu_);
    if (stopping_) return;
    units_.push_back(std::move(unit));
  }
  cv_.notify_one();
}

void Scheduler::Loop() {
  for (;;) {
    std::function<void()> work;
    {
      std::unique_lock lock(mu_);
      cv_.wait(lock, [&] { return stopping_ || !jobs_.empty() || !units_.empty(); });
      if (stopping_) break;
      std::deque<std::function<void()>>& q = jobs_.empty() ? units_ : jobs_;
      work = std::move(q.front());
      q.pop_front();
    }
    work();  // jobs and units catch their own errors
  }
  std::lock_guard lock(mu_);
  --running_;
  exit_cv_.notify_all();
}

bool Scheduler::Shutdown(std::chrono::milliseconds deadline) {
  std::deque<std::function<void()>> dropped_jobs, dropped_units;
  bool clean = false;
  {
    std::unique_lock lock(mu_);
    if (stopping_ && threads_.empty()) return true;
    stopping_ = true;
    cv_.notify_all();
    clean = exit_cv_.wait_for(lock, deadline, [&] { return running_ == 0; });
    dropped_jobs.swap(jobs_);
    dropped_units.swap(units_);
  }
  for (std::thread& t : threads_) {
    if (clean) t.join();
    else t.detach();
  }
  threads_.clear();
  return clean;
}

}  // namespace spikefly::server
