// A ball checkpoint holds what resuming needs: the weights as float32 (and
// the best weights when keep_best found some) plus a few counters, so its
// size is the weights' own; the first format (weights as JSON text, twice)
// still loads.
#include <gtest/gtest.h>

#include "server/engine/ball_trainer.h"
#include "server/engine/weights_json.h"

namespace spikefly::engine {
namespace {

class NullSink : public EventSink {
 public:
  void Publish(Event) override {}
};

BallConfig Small() {
  BallConfig c = BallDefaults("snn");
  c.training.threads = 1;
  c.training.episodes_per_batch = 4;
  return c;
}

std::size_t WeightBytes(const BallTrainer& t) {
  std::size_t n = 0;
  for (const Tensor& x : t.ExportWeights().tensors) n += x.data.size() * sizeof(float);
  return n;
}

TEST(BallCheckpointTest, SizeIsTheWeightsAndResumeIsExact) {
  BallTrainer t(7, Small(), 12);
  NullSink sink;
  t.Advance(sink);
  const std::string bytes = t.SaveCheckpoint();
  const std::size_t weights = WeightBytes(t);
  // Current weights, and at most once more for the best ones, plus headers.
  EXPECT_LE(bytes.size(), 2 * weights + 64 * 1024) << "weights " << weights;
  EXPECT_GE(bytes.size(), weights);
  std::printf("ball checkpoint: %zu bytes for %zu bytes of float32 weights\n", bytes.size(), weights);
  BallTrainer u(7, Small(), 12);
  u.LoadCheckpoint(bytes);
  EXPECT_EQ(u.units_done(), t.units_done());
  EXPECT_EQ(u.SaveCheckpoint(), bytes);
  t.Advance(sink);
  u.Advance(sink);
  EXPECT_EQ(u.ExportWeights().tensors[0].data, t.ExportWeights().tensors[0].data);
  EXPECT_THROW(u.LoadCheckpoint(bytes.substr(0, bytes.size() / 2)), std::invalid_argument);
}

TEST(BallCheckpointTest, TheFirstFormatStillLoads) {
  BallConfig c = Small();
  c.snn.n_hidden = 8;  // JSON text of the default's 1.6 M weights takes seconds to parse
  BallTrainer t(3, c, 8);
  NullSink sink;
  t.Advance(sink);
  const nlohmann::json legacy = {{"episodes_done", t.units_done()}, {"batches", 1}, {"wall_s", 0.5},
                                 {"weights", WeightsToJson(t.ExportWeights())}, {"best_batch", 0}};
  BallTrainer u(3, c, 8);
  u.LoadCheckpoint(legacy.dump());
  EXPECT_EQ(u.units_done(), t.units_done());
  EXPECT_EQ(u.ExportWeights().tensors[1].data, t.ExportWeights().tensors[1].data);
  std::printf("the first format: %zu bytes for %zu bytes of float32 weights\n", legacy.dump().size(), WeightBytes(t));
}

}  // namespace
}  // namespace spikefly::engine
