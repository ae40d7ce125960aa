// The replay's episode record: deterministic, consistent with the episode it
// records (trajectories sampled on time, decisions in order, events inside
// the frame), bounded in size.
#include "server/engine/episode_record.h"

#include <cstdio>
#include <cstdlib>
#include <random>

#include <gtest/gtest.h>

#include "server/engine/ball_trainer.h"

namespace spikefly::engine {
namespace {

std::unique_ptr<BallAgent> Agent(const BallConfig& c) {
  // Sized by the input encoder (frames, polarity, odometry), as the trainer does.
  const int n_inputs = BallInputEncoder(c.input, c.scenario.camera.width_px, c.scenario.camera.height_px).n_inputs();
  auto a = MakeSpikingBallAgent(c.lif, c.snn, n_inputs);
  std::mt19937_64 rng(7);
  a->InitWeights(rng);
  return a;
}

TEST(EpisodeRecord, IsDeterministicConsistentAndSmall) {
  const BallConfig c = BallDefaults("snn");
  const auto agent = Agent(c);
  EpisodeRecordParams p;
  p.max_rasters = 6;
  const nlohmann::json a = RecordBallEpisode(*agent, c.scenario, c.input, 42, p);
  const nlohmann::json b = RecordBallEpisode(*agent, c.scenario, c.input, 42, p);
  EXPECT_EQ(a, b);

  const auto& t = a["t_ms"];
  ASSERT_GE(t.size(), 3u);
  EXPECT_EQ(a["uav"].size(), t.size());
  EXPECT_EQ(a["ball"].size(), t.size());
  for (std::size_t i = 1; i + 1 < t.size(); ++i) EXPECT_NEAR(t[i].get<double>() - t[i - 1].get<double>(), p.sample_ms, 1.0);
  EXPECT_NEAR(t.back().get<double>(), a["duration_ms"].get<double>(), 1e-9);
  // The UAV starts at the episode's altitude; the ball is thrown towards it.
  EXPECT_NEAR(a["uav"][0][2].get<double>(), c.scenario.episode.altitude_m, 0.05);

  const auto& d = a["decisions"];
  ASSERT_GE(d.size(), 2u);
  const int pixels = c.scenario.camera.width_px * c.scenario.camera.height_px;
  int rasters = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    if (i > 0) {
      EXPECT_GT(d[i]["t_ms"].get<double>(), d[i - 1]["t_ms"].get<double>());
    }
    EXPECT_GE(d[i]["action"].get<int>(), 0);
    EXPECT_LT(d[i]["action"].get<int>(), 3);
    for (const auto& e : d[i]["events"]) {
      const int v = e.get<int>();
      EXPECT_NE(v, 0);
      EXPECT_LE(std::abs(v), pixels);
    }
    if (d[i].contains("raster")) {
      ++rasters;
    }
  }
  EXPECT_EQ(rasters, std::min<int>(6, static_cast<int>(d.size())));
  EXPECT_TRUE(d[0].contains("raster"));
  EXPECT_TRUE(d[d.size() - 1].contains("raster"));
  // A different seed is a different episode.
  EXPECT_NE(RecordBallEpisode(*agent, c.scenario, c.input, 43, p)["ball"], a["ball"]);
}

TEST(EpisodeRecord, DefaultRecordStaysUnder256KiB) {
  const BallConfig c = BallDefaults("snn");
  const auto agent = Agent(c);
  const std::string text = RecordBallEpisode(*agent, c.scenario, c.input, 5).dump();
  std::printf("episode record: %zu bytes\n", text.size());
  if (const char* out = std::getenv("SPIKEFLY_RECORD_OUT")) { FILE* f = std::fopen(out, "w"); std::fputs(text.c_str(), f); std::fclose(f); }
  EXPECT_LT(text.size(), 256u * 1024u);
}

}  // namespace
}  // namespace spikefly::engine
