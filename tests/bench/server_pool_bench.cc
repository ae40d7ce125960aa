// The server's one worker pool (not a test; prints numbers): training
// throughput (episodes/s summed over the runs) of 1 ball run alone and of 8
// ball runs together on the same `serve --workers` pool, in interleaved
// trials so the load of a shared machine hits both alike; medians.
// Usage: server_pool_bench [seconds per trial=10] [workers=2] [runs=8] [trials=3]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>
#include <unistd.h>

#include "server/engine/trainer.h"
#include "server/runs/run_manager.h"

namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace sv = spikefly::server;

// Episodes per second of `runs` ball runs on one manager of `workers`
// threads, over `seconds` after each run finished its first batch.
double Throughput(int workers, int runs, double seconds) {
  const auto dir = std::filesystem::temp_directory_path() / ("spikefly-pool-bench-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  double rate = 0.0;
  {
    sv::RunManagerOptions ro;
    ro.data_dir = dir;
    ro.workers = workers;
    ro.checkpoint_interval_s = 2.0;
    sv::RunManager manager(ro, sv::EngineHooks{&spikefly::engine::Scenarios, &spikefly::engine::MakeTrainer});
    // Training episodes only: no evaluation or validation throws, no rasters.
    const json config = {{"training", {{"eval_every", 0}, {"validate_every", 0}, {"raster_every", 0}}}};
    std::vector<std::string> ids;
    for (int r = 0; r < runs; ++r)
      ids.push_back(manager.Create({"ball", 100 + static_cast<std::uint64_t>(r), config, {{"episodes", 100000000}}, ""}).id);
    auto units = [&](bool all_started) {
      std::int64_t n = 0;
      bool started = true;
      for (const auto& id : ids) {
        const std::int64_t u = manager.Get(id).view.units_done;
        started = started && u > 0;
        n += u;
      }
      return all_started && !started ? std::int64_t{-1} : n;
    };
    while (units(true) < 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
    const std::int64_t u0 = units(false);
    const auto t0 = Clock::now();
    std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
    const std::int64_t u1 = units(false);
    rate = static_cast<double>(u1 - u0) / std::chrono::duration<double>(Clock::now() - t0).count();
    manager.Shutdown(std::chrono::seconds(30));
  }
  std::filesystem::remove_all(dir);
  return rate;
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 10.0;
  const int workers = argc > 2 ? std::atoi(argv[2]) : 2;
  const int runs = argc > 3 ? std::atoi(argv[3]) : 8;
  const int trials = argc > 4 ? std::atoi(argv[4]) : 3;
  std::vector<double> one, many;
  for (int t = 0; t < trials; ++t) {
    one.push_back(Throughput(workers, 1, seconds));
    many.push_back(Throughput(workers, runs, seconds));
    std::printf("trial %d: 1 run %.1f episodes/s, %d runs %.1f episodes/s\n", t, one.back(), runs, many.back());
    std::fflush(stdout);
  }
  std::sort(one.begin(), one.end());
  std::sort(many.begin(), many.end());
  const double a = one[one.size() / 2], b = many[many.size() / 2];
  std::printf("ball training on --workers %d, %.0f s per trial, median of %d: 1 run alone %.1f episodes/s, "
              "%d runs together %.1f episodes/s = %.1f%%\n",
              workers, seconds, trials, a, runs, b, 100.0 * b / a);
  return 0;
}
