// What a ball POST /runs costs (not a test; prints numbers): the run
// manager's Create (what the request waits for on a training thread: the
// config validated by making the trainer, run.json written, the run queued)
// beside each piece that trainer construction and Create used to do on the
// request path, measured on the same machine in the same run: the agent
// workers (decision slots x network state, per episode slot), the Bullet
// environments and input encoders, the per-episode gradients, the first
// checkpoint (save + fsynced write), and the reference levels (oracle and
// blind-best on the validation throws, measured when the first validation
// needs them). Medians over the trials.
// Usage: server_create_bench [trials=5] [slots=2] [levels=1 (0: skip the levels)]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <time.h>
#include <unistd.h>

#include "scenarios/ball_avoidance.h"
#include "server/engine/ball_trainer.h"
#include "server/engine/trainer.h"
#include "server/runs/run_manager.h"
#include "server/runs/run_store.h"

namespace {

using nlohmann::json;
using Clock = std::chrono::steady_clock;
namespace en = spikefly::engine;
namespace sv = spikefly::server;

double ThreadCpuS() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// The CPU time of this thread that f takes (what it costs: on a shared
// machine the wall time is mostly waiting for a core), and its wall time.
struct Cost {
  std::vector<double> cpu, wall;
};
void Measure(Cost& c, const std::function<void()>& f) {
  const double c0 = ThreadCpuS();
  const auto t0 = Clock::now();
  f();
  c.wall.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
  c.cpu.push_back(ThreadCpuS() - c0);
}

double Median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  const int trials = argc > 1 ? std::max(1, std::atoi(argv[1])) : 5;
  const int slots = argc > 2 ? std::max(1, std::atoi(argv[2])) : 2;
  const bool levels = argc > 3 ? std::atoi(argv[3]) != 0 : true;
  const auto dir = std::filesystem::temp_directory_path() / ("spikefly-create-bench-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  const en::BallConfig defaults = en::BallDefaults("snn");
  Cost create, make, workers, envs, grads, ckpt, levels_cost;
  std::vector<double> first_unit;
  {
    sv::RunManagerOptions ro;
    ro.data_dir = dir / "manager";
    ro.workers = slots;
    sv::RunManager manager(ro, sv::EngineHooks{&en::Scenarios, &en::MakeTrainer});
    sv::RunStore store(dir / "store");
    for (int t = 0; t < trials; ++t) {
      // What a POST waits for now.
      std::string id;
      Measure(create, [&] { id = manager.Create({"ball", 1 + static_cast<std::uint64_t>(t), json::object(), json::object(), "", ""}).id; });
      const auto queued = Clock::now();
      while (manager.Get(id).view.units_done == 0) usleep(2000);
      first_unit.push_back(std::chrono::duration<double>(Clock::now() - queued).count());
      manager.Delete(id);
      // The pieces construction and Create used to do before answering.
      std::unique_ptr<en::Trainer> trainer;
      Measure(make, [&] { trainer = en::MakeTrainer("ball", 7, json::object(), json::object(), nullptr); });
      const auto& ball = dynamic_cast<const en::BallTrainer&>(*trainer);
      std::vector<std::unique_ptr<en::BallAgentWorker>> w;
      Measure(workers, [&] {
        for (int s = 0; s < slots; ++s) w.push_back(ball.agent().MakeWorker(defaults.training.decision_slots));
      });
      std::vector<std::unique_ptr<spikefly::scenarios::BallAvoidance>> e;
      std::vector<std::unique_ptr<en::BallInputEncoder>> enc;
      Measure(envs, [&] {
        for (int s = 0; s < slots; ++s) {
          e.push_back(std::make_unique<spikefly::scenarios::BallAvoidance>(defaults.scenario));
          enc.push_back(std::make_unique<en::BallInputEncoder>(defaults.input, defaults.scenario.camera.width_px,
                                                               defaults.scenario.camera.height_px));
        }
      });
      std::vector<en::AgentGradient> g;
      Measure(grads, [&] {
        for (int b = 0; b <= defaults.training.episodes_per_batch; ++b) g.push_back(ball.agent().MakeGradient());
      });
      Measure(ckpt, [&] {
        sv::RunRecord r;
        r.id = std::to_string(t);
        r.id.insert(r.id.begin(), 'r');  // (not "r" + string&&: GCC 12's -Wrestrict false positive)
        r.scenario = "ball";
        store.Create(r, nullptr);
        store.WriteCheckpoint(r.id, {0, trainer->SaveCheckpoint()});
      });
      if (levels && t == 0)
        Measure(levels_cost, [&] {
          en::MeasureBallLevels(defaults.scenario,
                                en::BallThrowSeeds(7, en::kBallValidationStream, defaults.training.validation_episodes),
                                slots);
        });
      std::printf("trial %d (CPU s): create %.3f, first unit %.2f (wall) | make %.3f, workers %.3f, envs %.3f, "
                  "gradients %.3f, checkpoint %.3f\n",
                  t, create.cpu.back(), first_unit.back(), make.cpu.back(), workers.cpu.back(), envs.cpu.back(),
                  grads.cpu.back(), ckpt.cpu.back());
      std::fflush(stdout);
    }
    manager.Shutdown(std::chrono::seconds(30));
  }
  std::filesystem::remove_all(dir);
  auto line = [](const char* what, const Cost& c) {
    std::printf("  %-58s %8.3f s CPU  %8.3f s wall\n", what, Median(c.cpu), Median(c.wall));
  };
  std::printf("median of %d trials, %d episode slots (this thread's CPU time; wall time beside it):\n", trials, slots);
  line("RunManager::Create now: the POST's wait", create);
  std::printf("  what the request path also did before:\n");
  line("  the trainer as made now (config, agent, initial weights)", make);
  line("  agent workers (decision slots x network state)", workers);
  line("  Bullet environments and input encoders", envs);
  line("  gradients (episodes_per_batch + 1)", grads);
  line("  the first checkpoint (save, fsynced write)", ckpt);
  const double before = Median(create.cpu) + Median(workers.cpu) + Median(envs.cpu) + Median(grads.cpu) + Median(ckpt.cpu);
  std::printf("  before (now + the four above): %.3f s CPU = %.0fx now\n", before, before / std::max(1e-9, Median(create.cpu)));
  if (!levels_cost.cpu.empty())
    std::printf("  reference levels (on the first validation, not at creation): %.2f s wall\n", Median(levels_cost.wall));
  std::printf("  queued -> first unit done (off the request path): %.2f s wall\n", Median(first_unit));
  return 0;
}
