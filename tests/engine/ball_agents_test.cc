// The ball agents' input encoder: the event-statistics code (docs/results.md
// "Sixth pass (ball7)"): its neurons fire where a synthetic event blob puts
// them (centroid, extent, count, shift, growth) and none without events, bad
// values are rejected naming the field, the defaults keep the old inputs
// index for index (so old configs train the same weights), and a run with
// the statistics gives the same weights on one and two threads. The tracker
// code (docs/results.md "Seventh pass (ball8)"): its features for known
// hover throws, nothing before the ball is seen, bad values named, off by
// default, no allocation per frame, the same weights on 1 and 2 threads.
#include "server/engine/ball_agents.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <span>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "scenarios/ball_avoidance.h"
#include "scenarios/ball_policies.h"
#include "server/engine/ball_trainer.h"
#include "tests/allocation_counter.h"

namespace spikefly::engine {
namespace {

using physics::PixelEvent;

// Events on a w x h block of pixels with top-left (col, row), camera width `width`.
std::vector<PixelEvent> Blob(int width, int col, int row, int w, int h) {
  std::vector<PixelEvent> e;
  for (int r = row; r < row + h; ++r)
    for (int c = col; c < col + w; ++c) e.push_back({r * width + c, 1});
  return e;
}

std::vector<std::int32_t> Active(BallInputEncoder& enc, double y = 0.0, double v = 0.0) {
  const auto in = enc.Encode(y, v);
  return {in.begin(), in.end()};
}

// Indices >= first, minus first.
std::vector<std::int32_t> From(const std::vector<std::int32_t>& in, int first) {
  std::vector<std::int32_t> out;
  for (const std::int32_t i : in)
    if (i >= first) out.push_back(i - first);
  return out;
}

TEST(BallInputStatsTest, TheStatisticsNeuronsFireWhereTheBlobIs) {
  BallInputParams p;
  p.pixels = 0;
  p.stats_x_bins = 8;       // 64 px wide: 8 px a bin
  p.stats_y_bins = 6;       // 48 px high: 8 px a bin
  p.stats_extent_bins = 4;  // log-spaced over [1, 16] px: 1-2, 2-4, 4-8, 8-16+
  p.stats_extent_max_px = 16.0;
  p.stats_count_bins = 2;   // [1, 10), [10, 100+]
  p.stats_count_max = 100.0;
  p.stats_shift_x_bins = 5;  // +-5 px: 2 px a bin, bin 2 = [-1, 1)
  p.stats_shift_y_bins = 5;
  p.stats_shift_range_px = 5.0;
  p.stats_shift_y_range_px = 5.0;
  p.stats_growth_bins = 3;   // +-3 px: bin 1 = [-1, 1)
  BallInputEncoder enc(p, 64, 48);
  ASSERT_EQ(enc.stats_first(), 0);
  ASSERT_EQ(enc.n_inputs(), 8 + 6 + 4 + 2 + 5 + 5 + 3);
  const int x0 = 0, y0 = 8, e0 = 14, n0 = 18, sx0 = 20, sy0 = 25, g0 = 30;

  // No events: nothing fires, on the first frame and on later ones.
  enc.Reset();
  enc.PushFrame({});
  EXPECT_TRUE(Active(enc).empty());
  enc.PushFrame({});
  EXPECT_TRUE(Active(enc).empty());

  // A 3 x 3 blob at cols 10-12, rows 20-22: centroid (11.5, 21.5), extent 3, 9 events.
  enc.Reset();
  const auto a = Blob(64, 10, 20, 3, 3);
  enc.PushFrame(a);
  EXPECT_EQ(enc.newest_stats().count, 9);
  EXPECT_DOUBLE_EQ(enc.newest_stats().x_px, 11.5);
  EXPECT_DOUBLE_EQ(enc.newest_stats().y_px, 21.5);
  EXPECT_DOUBLE_EQ(enc.newest_stats().extent_px, 3.0);
  // No previous frame yet: no shift, no growth.
  EXPECT_EQ(Active(enc), (std::vector<std::int32_t>{x0 + 1, y0 + 2, e0 + 1, n0 + 0}));

  // Next frame: a 6 x 6 blob at cols 16-21, rows 18-23: centroid (19, 21),
  // shift (+7.5, -0.5), extent 6 (growth +3), 36 events.
  const auto b = Blob(64, 16, 18, 6, 6);
  enc.PushFrame(b);
  EXPECT_EQ(Active(enc), (std::vector<std::int32_t>{x0 + 2, y0 + 2, e0 + 2, n0 + 1, sx0 + 4, sy0 + 2, g0 + 2}));

  // An empty frame: nothing fires (and the next blob has no partner to shift from).
  enc.PushFrame({});
  EXPECT_TRUE(Active(enc).empty());
  enc.PushFrame(a);
  EXPECT_EQ(Active(enc), (std::vector<std::int32_t>{x0 + 1, y0 + 2, e0 + 1, n0 + 0}));
  // The same blob again: no shift, no growth (the centre bins).
  enc.PushFrame(a);
  EXPECT_EQ(From(Active(enc), sx0), (std::vector<std::int32_t>{0 + 2, 5 + 2, 10 + 1}));
  // A single pixel at (6.5, 24.5): left by 5 px and down by 3, shift bins 0
  // (x, the open outer bin) and 4 (y); shrinking by 2 px: growth bin 0.
  enc.PushFrame(Blob(64, 6, 24, 1, 1));
  EXPECT_EQ(From(Active(enc), sx0), (std::vector<std::int32_t>{0 + 0, 5 + 4, 10 + 0}));

  // A new episode forgets the frames.
  enc.Reset();
  enc.PushFrame(b);
  EXPECT_EQ(Active(enc).size(), 4u) << "no shift after Reset";
}

TEST(BallInputStatsTest, SpreadCopiesLagAndLayoutAfterTheOldInputs) {
  BallInputParams p;
  p.pool_px = 16;  // 64 x 48 -> 4 x 3 cells
  p.odometry_bins = 4;
  p.clock_bins = 2;
  p.stats_x_bins = 8;
  p.stats_shift_x_bins = 5;
  p.stats_shift_range_px = 5.0;
  p.stats_lag_frames = 2;
  p.stats_spread = 1;
  p.stats_copies = 2;
  BallInputEncoder enc(p, 64, 48);
  const int first = 12 + 4 + 2 + 2;
  ASSERT_EQ(enc.stats_first(), first) << "the statistics come after the grid, odometry and clock";
  ASSERT_EQ(enc.n_inputs(), first + 2 * (8 + 5));
  enc.Reset();
  enc.PushFrame(Blob(64, 0, 0, 1, 1));  // x 0.5: bin 0, spread to bin 1 (bin -1 is outside)
  auto in = Active(enc);
  EXPECT_EQ(From(in, first), (std::vector<std::int32_t>{0, 1, 2, 3})) << "bins 0 and 1, two copies each";
  EXPECT_EQ(in.front(), 0) << "the grid's cell";
  enc.PushFrame(Blob(64, 32, 0, 1, 1));  // x 32.5: bin 4 (3, 4, 5); lag 2: no frame 2 before yet
  EXPECT_EQ(From(Active(enc), first), (std::vector<std::int32_t>{6, 7, 8, 9, 10, 11}));
  enc.PushFrame(Blob(64, 3, 0, 1, 1));  // x 3.5: shift against 2 frames before, +3 px: bin 4 (3, 4)
  EXPECT_EQ(From(Active(enc), first + 16), (std::vector<std::int32_t>{6, 7, 8, 9}));
}

TEST(BallInputStatsTest, BadValuesAreRejectedNamingTheField) {
  auto rejects = [](BallInputParams p, const std::string& field) {
    try {
      BallInputEncoder enc(p, 64, 48);
      ADD_FAILURE() << field << " accepted";
    } catch (const std::invalid_argument& e) {
      EXPECT_EQ(std::string(e.what()).rfind(field + ": ", 0), 0u) << e.what();
    }
  };
  BallInputParams p;
  p.pixels = 2;
  rejects(p, "pixels");
  p = {};
  p.pixels = 0;
  rejects(p, "pixels");  // no input left
  p = {};
  p.stats_x_bins = -1;
  rejects(p, "stats_x_bins");
  p = {};
  p.stats_growth_bins = 1001;
  rejects(p, "stats_growth_bins");
  p = {};
  p.stats_extent_max_px = 1.0;
  rejects(p, "stats_extent_max_px");
  p = {};
  p.stats_count_max = 0.5;
  rejects(p, "stats_count_max");
  p = {};
  p.stats_shift_range_px = 0.0;
  rejects(p, "stats_shift_range_px");
  p = {};
  p.stats_growth_range_px = -1.0;
  rejects(p, "stats_growth_range_px");
  p = {};
  p.stats_shift_y_range_px = 0.0;
  rejects(p, "stats_shift_y_range_px");
  p = {};
  p.stats_lag_frames = 0;
  rejects(p, "stats_lag_frames");
  p = {};
  p.stats_spread = -1;
  rejects(p, "stats_spread");
  p = {};
  p.stats_copies = 0;
  rejects(p, "stats_copies");
  // And through the trainer's config, with the section's name.
  try {
    BallConfigFromJson(nlohmann::json::parse(R"({"input": {"stats_copies": 0}})"));
    ADD_FAILURE() << "accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("stats_copies"), std::string::npos) << e.what();
  }
}

// The defaults (statistics off, pixels on) are the layout of the configs
// before the statistics existed, index for index: the input count and the
// active inputs of an independent reimplementation of the old code.
TEST(BallInputStatsTest, DefaultsKeepTheOldInputsIndexForIndex) {
  BallInputParams p;
  p.frames = 2;
  p.polarity = 1;
  p.pool_px = 4;
  p.odometry_bins = 8;
  p.clock_bins = 5;
  BallInputEncoder enc(p, 64, 48);
  const int cells = 16 * 12;
  ASSERT_EQ(enc.n_inputs(), cells * 2 * 2 + 8 + 2 + 5);
  ASSERT_EQ(enc.stats_first(), enc.n_inputs());
  std::vector<std::vector<PixelEvent>> frames;
  std::uint64_t s = 12345;
  auto next = [&] { return (s = s * 6364136223846793005ull + 1442695040888963407ull) >> 33; };
  for (int f = 0; f < 6; ++f) {
    std::vector<PixelEvent> e;
    for (int k = 0; k < static_cast<int>(next() % 40); ++k)
      e.push_back({static_cast<std::int32_t>(next() % (64 * 48)), static_cast<std::int8_t>(next() % 2 ? 1 : -1)});
    frames.push_back(e);
  }
  enc.Reset();
  for (int f = 0; f < 6; ++f) {
    enc.PushFrame(frames[static_cast<std::size_t>(f)]);
    const double y = 0.3 * f - 0.8, v = f % 3 - 1.0;
    std::vector<std::int32_t> want;
    std::vector<bool> seen(static_cast<std::size_t>(enc.n_inputs()), false);
    for (int age = 0; age < std::min(f + 1, 2); ++age)
      for (const PixelEvent& e : frames[static_cast<std::size_t>(f - age)]) {
        const int cell = (e.pixel / 64) / 4 * 16 + (e.pixel % 64) / 4;
        const int i = (age * 2 + (e.polarity < 0 ? 1 : 0)) * cells + cell;
        if (!seen[static_cast<std::size_t>(i)]) want.push_back(i);
        seen[static_cast<std::size_t>(i)] = true;
      }
    const int odo = cells * 4;
    want.push_back(odo + std::clamp(static_cast<int>(std::floor((y + 1.0) / 2.0 * 8)), 0, 7));
    if (v > 0.3) want.push_back(odo + 8);
    if (v < -0.3) want.push_back(odo + 9);
    want.push_back(odo + 10 + std::min(f / 3, 4));
    EXPECT_EQ(Active(enc, y, v), want) << "frame " << f;
  }
}

// A short run's config: 2 batches of 4 throws on `threads`, no validation
// or reference levels; and the weights it trains (seed 3, 8 throws).
BallConfig SmallRun(BallConfig c, int threads) {
  c.training.threads = threads;
  c.training.episodes_per_batch = 4;
  c.training.eval_episodes = 4;
  c.training.validation_episodes = 0;
  c.training.validate_every = 0;
  c.training.reference_levels = 0;
  return c;
}

WeightsExport TrainSmall(const BallConfig& c) {
  class Sink final : public EventSink {
   public:
    void Publish(Event) override {}
  } sink;
  BallTrainer t(3, c, 8);
  while (!t.finished()) t.Advance(sink);
  return t.ExportWeights();
}

// Old configs give the same weights: a short run of the default config and
// of the same config with every statistics field written out at its default
// (what an old weights.json lacks) train the same weights; and a run with
// the statistics gives the same weights on one and two threads.
TEST(BallInputStatsTest, SameWeightsForOldConfigsAndOnOneAndTwoThreads) {
  const BallConfig old_config = SmallRun(BallConfigFromJson(nlohmann::json::object()), 1);
  const nlohmann::json written = nlohmann::json::parse(R"({"input": {"pixels": 1, "stats_x_bins": 0,
      "stats_y_bins": 0, "stats_extent_bins": 0, "stats_count_bins": 0, "stats_shift_x_bins": 0,
      "stats_shift_y_bins": 0, "stats_growth_bins": 0, "stats_spread": 0, "stats_copies": 1}})");
  const WeightsExport a = TrainSmall(old_config), b = TrainSmall(SmallRun(BallConfigFromJson(written), 1));
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (std::size_t i = 0; i < a.tensors.size(); ++i) EXPECT_EQ(a.tensors[i].data, b.tensors[i].data);

  BallConfig stats = BallDefaults("snn");
  stats.input.stats_x_bins = 8;
  stats.input.stats_extent_bins = 4;
  stats.input.stats_shift_x_bins = 5;
  stats.input.stats_spread = 1;
  stats.input.stats_copies = 2;
  for (const char* agent : {"snn", "ann"}) {
    BallConfig c = stats;
    c.agent = agent;
    const WeightsExport one = TrainSmall(SmallRun(c, 1)), two = TrainSmall(SmallRun(c, 2));
    ASSERT_EQ(one.tensors.size(), two.tensors.size());
    for (std::size_t i = 0; i < one.tensors.size(); ++i)
      EXPECT_EQ(one.tensors[i].data, two.tensors[i].data) << agent << " " << one.tensors[i].name;
  }
}

// A probe for choosing the ranges (not run by default): the statistics of
// hovering through default throws, per frame.
TEST(BallInputStatsTest, DISABLED_ProbeStatistics) {
  scenarios::BallAvoidanceParams sp;
  scenarios::BallAvoidance env(sp);
  BallInputParams p;
  p.stats_x_bins = 1;
  BallInputEncoder enc(p, sp.camera.width_px, sp.camera.height_px);
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    scenarios::BallObservation obs = env.Reset(seed);
    enc.Reset();
    enc.PushFrame(obs.events);
    std::printf("throw %llu harmless %d\n", static_cast<unsigned long long>(seed), env.current_throw().harmless ? 1 : 0);
    for (;;) {
      const scenarios::BallStep st = env.Step(scenarios::BallAction::kHover);
      if (st.observation.frame_ready) {
        enc.PushFrame(st.observation.events);
        const auto& f = enc.newest_stats();
        if (f.count > 0)
          std::printf("  t %5.0f n %4d x %5.1f y %5.1f ext %4.1f  ball y %5.2f x %5.2f\n", st.observation.time_ms,
                      f.count, f.x_px, f.y_px, f.extent_px, st.info.ball.p_W.y(), st.info.ball.p_W.x());
      }
      if (st.terminated || st.truncated) break;
    }
  }
}


// ---------------------------------------------------------------- the tracker code (ball8)

// The tracker's input on all of its neurons (state, lateral miss over +-2 m
// in 8 bins of 0.5 m, vertical miss, time to arrival, fit size).
BallInputParams TrackInput() {
  BallInputParams p;
  p.pixels = 0;
  p.odometry_bins = 8;
  p.track_state = 1;
  p.track_miss_bins = 8;
  p.track_miss_range_m = 2.0;
  p.track_miss_z_bins = 4;
  p.track_tta_bins = 10;
  p.track_tta_max_ms = 1000.0;
  p.track_frames_bins = 4;
  p.track_frames_max = 40;
  p.track_vy_bins = 6;
  p.track_vy_range_mps = 3.0;
  return p;
}


// Hovering through default throws (raw seeds 1-8: 1, 2, 4, 5 harmless; 3, 6,
// 7, 8 aimed): nothing of the tracker fires before the ball is seen; once
// tracked and within 400 ms of the crossing, the predicted miss of an aimed
// throw is under 0.3 m and that of a harmless one at least 0.7 m, and the
// miss bins read it relative to the UAV's offset.
TEST(BallInputTrackTest, TheTrackerCodesTheMissOfHoverThrows) {
  scenarios::BallAvoidanceParams sp;
  scenarios::BallAvoidance env(sp);
  const BallInputParams p = TrackInput();
  BallInputEncoder enc(p, sp);
  const int first = enc.track_first();
  ASSERT_EQ(first, 8 + 2) << "after the odometry";
  ASSERT_EQ(enc.n_inputs(), first + 4 + 8 + 4 + 10 + 4 + 6);
  int aimed = 0, harmless = 0;
  for (std::uint64_t seed = 1; seed <= 8; ++seed) {
    scenarios::BallObservation obs = env.Reset(seed);
    enc.Reset();
    enc.PushFrame(obs.events, obs.frame_time_ms, 0.0, 0.0);
    bool seen = false;
    double last_cross = 0.0;
    int last_frames = 0;
    for (;;) {
      const scenarios::BallStep st = env.Step(scenarios::BallAction::kHover);
      if (st.observation.frame_ready) {
        enc.PushFrame(st.observation.events, st.observation.frame_time_ms, 0.0, 0.0);
        seen = seen || !st.observation.events.empty();
        const std::vector<std::int32_t> tracker = From(Active(enc), first);
        if (!seen) {
          EXPECT_TRUE(tracker.empty()) << "throw " << seed << " at " << st.observation.time_ms;
          EXPECT_EQ(enc.track().phase, BallInputEncoder::TrackPhase::kNone);
        }
        const BallInputEncoder::TrackFeatures& f = enc.track();
        if (seen) {
          ASSERT_FALSE(tracker.empty());
          EXPECT_EQ(tracker.front(), static_cast<int>(f.phase)) << "the state neuron first";
        }
        if (f.phase == BallInputEncoder::TrackPhase::kApproaching && f.tta_ms < 400.0) {
          last_cross = f.cross_y_m;
          last_frames = f.frames;
          // One miss bin of 0.5 m: the crossing relative to the UAV at 0 and at +0.6 m.
          const int bin = std::clamp(static_cast<int>(std::floor((f.cross_y_m + 2.0) / 0.5)), 0, 7);
          const int bin_moved = std::clamp(static_cast<int>(std::floor((f.cross_y_m - 0.6 + 2.0) / 0.5)), 0, 7);
          EXPECT_EQ(tracker.size(), 6u) << "state, lateral, vertical, time, fit size, lateral velocity";
          EXPECT_EQ(tracker[1], 4 + bin);
          EXPECT_EQ(From(Active(enc, 0.6, 0.0), first)[1], 4 + bin_moved);
        }
      }
      if (st.terminated || st.truncated) break;
    }
    ASSERT_GE(last_frames, 10) << "throw " << seed << " tracked";
    if (env.current_throw().harmless) {
      ++harmless;
      EXPECT_GE(std::abs(last_cross), 0.7) << "harmless throw " << seed;
    } else {
      ++aimed;
      EXPECT_LT(std::abs(last_cross), 0.3) << "aimed throw " << seed;
    }
  }
  EXPECT_EQ(aimed, 4);
  EXPECT_EQ(harmless, 4);
}

// The layout: the tracker after the statistics; off by default (the old
// layout); a tracker code without the frame's time and odometry, or without
// the scenario, is refused.
TEST(BallInputTrackTest, LayoutAfterTheStatisticsAndOffByDefault) {
  scenarios::BallAvoidanceParams sp;
  BallInputParams p;
  p.odometry_bins = 8;
  p.stats_x_bins = 4;
  {
    BallInputEncoder enc(p, sp);
    EXPECT_EQ(enc.track_first(), enc.n_inputs());
    EXPECT_EQ(enc.tracker(), nullptr);
    enc.Reset();
    enc.PushFrame({});  // no tracker: the old call
  }
  p.track_miss_bins = 6;
  p.track_copies = 2;
  p.track_spread = 1;
  BallInputEncoder enc(p, sp);
  EXPECT_EQ(enc.track_first(), enc.stats_first() + 4);
  EXPECT_EQ(enc.n_inputs(), enc.track_first() + 12);
  ASSERT_NE(enc.tracker(), nullptr);
  EXPECT_THROW(enc.PushFrame({}), std::logic_error);
  BallInputEncoder layout_only(p, sp.camera.width_px, sp.camera.height_px);
  EXPECT_EQ(layout_only.n_inputs(), enc.n_inputs());
  EXPECT_THROW(layout_only.PushFrame({}, 0.0, 0.0, 0.0), std::logic_error);
}

TEST(BallInputTrackTest, BadValuesAreRejectedNamingTheField) {
  auto rejects = [](const BallInputParams& p, const std::string& field) {
    try {
      Validate(p);
      ADD_FAILURE() << field << " accepted";
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find(field), std::string::npos) << e.what();
    }
  };
  // Each field with a bad value, alone.
  const std::vector<std::pair<const char*, void (*)(BallInputParams&)>> bad = {
      {"track_state", [](BallInputParams& q) { q.track_state = 2; }},
      {"track_miss_bins", [](BallInputParams& q) { q.track_miss_bins = -1; }},
      {"track_miss_z_bins", [](BallInputParams& q) { q.track_miss_z_bins = 1001; }},
      {"track_tta_bins", [](BallInputParams& q) { q.track_tta_bins = -2; }},
      {"track_frames_bins", [](BallInputParams& q) { q.track_frames_bins = -1; }},
      {"track_miss_range_m", [](BallInputParams& q) { q.track_miss_range_m = 0.0; }},
      {"track_miss_z_range_m", [](BallInputParams& q) { q.track_miss_z_range_m = -1.0; }},
      {"track_tta_max_ms", [](BallInputParams& q) { q.track_tta_max_ms = 0.0; }},
      {"track_frames_max", [](BallInputParams& q) { q.track_frames_max = 0; }},
      {"track_vy_bins", [](BallInputParams& q) { q.track_vy_bins = -1; }},
      {"track_vy_range_mps", [](BallInputParams& q) { q.track_vy_range_mps = 0.0; }},
      {"track_spread", [](BallInputParams& q) { q.track_spread = -1; }},
      {"track_copies", [](BallInputParams& q) { q.track_copies = 0; }},
  };
  for (const auto& [field, set] : bad) {
    BallInputParams q;
    set(q);
    rejects(q, field);
  }
  BallInputParams p;
  // pixels 0 with the tracker alone is an input.
  p.pixels = 0;
  p.track_state = 1;
  EXPECT_NO_THROW(Validate(p));
  try {
    BallConfigFromJson(nlohmann::json::parse(R"({"input": {"track_tta_max_ms": -5}})"));
    ADD_FAILURE() << "accepted";
  } catch (const std::exception& e) {
    EXPECT_NE(std::string(e.what()).find("track_tta_max_ms"), std::string::npos) << e.what();
  }
}

// After one episode has sized everything, a second episode's frames
// (tracking, fitting, encoding) allocate nothing.
TEST(BallInputTrackTest, FramesAllocateNothingAfterTheFirstEpisode) {
  scenarios::BallAvoidanceParams sp;
  scenarios::BallAvoidance env(sp);
  BallInputEncoder enc(TrackInput(), sp);
  for (std::uint64_t seed : {3u, 1u}) {
    scenarios::BallObservation obs = env.Reset(seed);
    enc.Reset();
    enc.PushFrame(obs.events, obs.frame_time_ms, 0.0, 0.0);
    long allocations = 0;
    for (;;) {
      const scenarios::BallStep st = env.Step(scenarios::BallAction::kHover);
      if (st.observation.frame_ready) {
        const long before = HeapAllocations();
        enc.PushFrame(st.observation.events, st.observation.frame_time_ms, 0.0, 0.0);
        const std::span<const std::int32_t> in = enc.Encode(0.0, 0.0);
        allocations += HeapAllocations() - before;
        ASSERT_LE(in.size(), 7u);  // odometry, state, lateral, vertical, time, fit size, velocity
      }
      if (st.terminated || st.truncated) break;
    }
    if (seed == 1u) {
      EXPECT_EQ(allocations, 0) << "throw " << seed;
    }
    EXPECT_GE(enc.track().frames, 10);
  }
}

// The same weights for an old config and that config with every tracker
// field written at its default, and a run with the tracker (pixels 0, the
// camera teacher's warm start) gives the same weights on one and two
// threads, spiking and conventional.
TEST(BallInputTrackTest, SameWeightsForOldConfigsAndOnOneAndTwoThreads) {
  const BallConfig old_config = SmallRun(BallConfigFromJson(nlohmann::json::object()), 1);
  const nlohmann::json written = nlohmann::json::parse(R"({"input": {"track_state": 0, "track_miss_bins": 0,
      "track_miss_range_m": 2.0, "track_miss_z_bins": 0, "track_miss_z_range_m": 1.0, "track_tta_bins": 0,
      "track_tta_max_ms": 1000.0, "track_frames_bins": 0, "track_frames_max": 40, "track_vy_bins": 0, "track_vy_range_mps": 3.0, "track_spread": 0,
      "track_copies": 1}})");
  const WeightsExport a = TrainSmall(old_config), b = TrainSmall(SmallRun(BallConfigFromJson(written), 1));
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (std::size_t i = 0; i < a.tensors.size(); ++i) EXPECT_EQ(a.tensors[i].data, b.tensors[i].data);

  for (const char* agent : {"snn", "ann"}) {
    BallConfig c = BallDefaults(agent);
    c.input = TrackInput();
    c.input.track_spread = 1;
    c.training.imitation_episodes = 4;  // the first batch imitates the camera teacher
    c.training.imitation_teacher = "camera";
    const WeightsExport one = TrainSmall(SmallRun(c, 1)), two = TrainSmall(SmallRun(c, 2));
    ASSERT_EQ(one.tensors.size(), two.tensors.size());
    for (std::size_t i = 0; i < one.tensors.size(); ++i)
      EXPECT_EQ(one.tensors[i].data, two.tensors[i].data) << agent << " " << one.tensors[i].name;
  }
}

// A probe for choosing the ranges (not run by default): the tracker's
// features while hovering through default throws, per frame.
TEST(BallInputTrackTest, DISABLED_ProbeTracker) {
  scenarios::BallAvoidanceParams sp;
  scenarios::BallAvoidance env(sp);
  BallInputEncoder enc(TrackInput(), sp);
  for (std::uint64_t seed = 1; seed <= 12; ++seed) {
    scenarios::BallObservation obs = env.Reset(seed);
    enc.Reset();
    enc.PushFrame(obs.events, obs.frame_time_ms, 0.0, 0.0);
    const auto& th = env.current_throw();
    std::printf("throw %llu harmless %d release %.0f\n", static_cast<unsigned long long>(seed), th.harmless ? 1 : 0,
                th.release_ms);
    double cross_true = 0.0;
    bool crossed = false;
    for (;;) {
      const scenarios::BallStep st = env.Step(scenarios::BallAction::kHover);
      if (!crossed && st.info.ball.p_W.x() < 0.0 && st.info.released) {
        crossed = true;
        cross_true = st.info.ball.p_W.y();
        std::printf("  true crossing y %.3f z %.3f at %.0f\n", cross_true, st.info.ball.p_W.z() - sp.episode.altitude_m,
                    st.observation.time_ms);
      }
      if (st.observation.frame_ready) {
        enc.PushFrame(st.observation.events, st.observation.frame_time_ms, 0.0, 0.0);
        const auto& f = enc.track();
        if (f.phase != BallInputEncoder::TrackPhase::kNone)
          std::printf("  t %5.0f phase %d frames %2d cross_y %6.3f miss_z %6.3f tta %6.0f\n", st.observation.time_ms,
                      static_cast<int>(f.phase), f.frames, f.cross_y_m, f.miss_z_m, f.tta_ms);
      }
      if (st.terminated || st.truncated) break;
    }
  }
}

}  // namespace
}  // namespace spikefly::engine
