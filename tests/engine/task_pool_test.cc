// The server's one episode pool: every task of every caller's batch runs
// once, a worker slot is never used by two tasks at once, errors reach the
// caller, batches of concurrent callers are interleaved; and ball runs that
// share the pool train exactly the weights they train alone.
#include "server/engine/task_pool.h"

#include <atomic>
#include <stdexcept>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "server/engine/ball_trainer.h"

namespace spikefly::engine {
namespace {

TEST(TaskPoolTest, ConcurrentBatchesRunEveryTaskOnceWithoutSharingASlot) {
  TaskPool pool(3);
  constexpr int kCallers = 4, kTasks = 200;
  std::vector<std::vector<std::atomic<int>>> runs(kCallers);
  for (auto& r : runs) r = std::vector<std::atomic<int>>(kTasks);
  std::vector<std::atomic<int>> in_slot(3);
  std::atomic<int> shared{0};
  std::vector<std::thread> callers;
  for (int c = 0; c < kCallers; ++c)
    callers.emplace_back([&, c] {
      pool.Run(kTasks, [&](int task, int worker) {
        if (in_slot[static_cast<std::size_t>(worker)].fetch_add(1) != 0) ++shared;
        ++runs[static_cast<std::size_t>(c)][static_cast<std::size_t>(task)];
        std::this_thread::yield();
        --in_slot[static_cast<std::size_t>(worker)];
      });
    });
  for (std::thread& t : callers) t.join();
  for (const auto& r : runs)
    for (const auto& n : r) EXPECT_EQ(n.load(), 1);
  EXPECT_EQ(shared.load(), 0);
}

TEST(TaskPoolTest, TheFirstErrorReachesTheCallerAndThePoolGoesOn) {
  TaskPool pool(2);
  EXPECT_THROW(pool.Run(10, [](int task, int) {
    if (task == 3) throw std::runtime_error("episode 3 failed");
  }),
               std::runtime_error);
  std::atomic<int> n{0};
  pool.Run(10, [&](int, int) { ++n; });
  EXPECT_EQ(n.load(), 10);
}

class NullSink final : public EventSink {
 public:
  void Publish(Event) override {}
};

BallConfig Small() {
  BallConfig c = BallDefaults("snn");
  c.training.threads = 1;
  c.training.episodes_per_batch = 4;
  c.training.validate_every = 0;
  c.training.raster_every = 0;
  return c;
}

TEST(TaskPoolTest, BallRunsSharingThePoolTrainTheWeightsTheyTrainAlone) {
  BallTrainer alone_a(21, Small(), 8), alone_b(22, Small(), 8);
  NullSink sink;
  while (!alone_a.finished()) alone_a.Advance(sink);
  while (!alone_b.finished()) alone_b.Advance(sink);

  TaskPool pool(2);
  BallTrainer a(21, Small(), 8), b(22, Small(), 8);
  a.UseExecutor(&pool);
  b.UseExecutor(&pool);
  std::thread ta([&] {
    NullSink s;
    while (!a.finished()) a.Advance(s);
  });
  std::thread tb([&] {
    NullSink s;
    while (!b.finished()) b.Advance(s);
  });
  ta.join();
  tb.join();
  EXPECT_EQ(a.ExportWeights().tensors[0].data, alone_a.ExportWeights().tensors[0].data);
  EXPECT_EQ(a.ExportWeights().tensors[1].data, alone_a.ExportWeights().tensors[1].data);
  EXPECT_EQ(b.ExportWeights().tensors[0].data, alone_b.ExportWeights().tensors[0].data);
  EXPECT_NE(a.ExportWeights().tensors[0].data, b.ExportWeights().tensors[0].data);
}

}  // namespace
}  // namespace spikefly::engine
