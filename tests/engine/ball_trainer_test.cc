// The ball and window trainers: learning outcomes with fixed seeds, the same
// weights with 1 and 2 threads, checkpoints, the registry, config errors,
// and window crossing end to end.
#include "server/engine/ball_trainer.h"

#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "server/engine/window_trainer.h"
#include "server/engine/weights_json.h"

namespace spikefly::engine {
namespace {

class NullSink final : public EventSink {
 public:
  void Publish(Event e) override {
    if (e.type == "raster") ++rasters;
    if (e.type == "episode") ++episodes;
  }
  int rasters = 0;
  int episodes = 0;
};

// The first recipe (one frame, no odometry, 400 ms horizon): the tests of
// the engine's mechanics and the paper-easy learning tests run on it.
BallConfig FirstRecipe(const std::string& agent) {
  BallConfig c = BallDefaults(agent);
  c.input = BallInputParams{};
  c.snn.init_in_std = 0.3;
  c.snn.policy_temperature_ms = 1.0;
  c.training.discount_horizon_ms = 400.0;
  c.training.lambda = 0.9;
  c.training.validate_every = 25;
  return c;
}

BallConfig SmallRun(const std::string& agent, int threads) {
  BallConfig c = FirstRecipe(agent);
  c.training.threads = threads;
  c.training.episodes_per_batch = 8;
  c.training.eval_episodes = 40;
  c.training.validation_episodes = 20;
  c.training.reference_levels = 0;
  return c;
}

// The learning tests below run on the first version's throws (paper-easy),
// where the old outcomes hold; on the default throws no short training
// reaches blind-best yet (docs/results.md).
BallConfig EasyRun(const std::string& agent, int threads) {
  BallConfig c = SmallRun(agent, threads);
  c.scenario = scenarios::PaperEasyBallParams();
  return c;
}

// The short run of DefaultRecipeWaitsForTheThrowWithItsEyes.
constexpr std::uint64_t kShortRunSeed = 1;
constexpr int kShortRunThrows = 960;
constexpr double kShortRunMargin = 0.25;

void Train(Trainer& t, NullSink& sink) {
  while (!t.finished()) t.Advance(sink);
}

double HoverSuccess(const BallConfig& c, int episodes) {
  return RunBallPolicy("hover", c.scenario, BallThrowSeeds(5, kBallEvalStream, episodes), 2).success_rate;
}

// A fixed set of default throws: the blind ceiling and the oracle on it.
TEST(BallReferenceTest, TheTaskNeedsEyesBlindBestIsBelowEightTenthsOfTheOracle) {
  const scenarios::BallAvoidanceParams p;
  const std::vector<std::uint64_t> seeds = BallThrowSeeds(7, kBallEvalStream, 40);
  const BallPolicyResult oracle = RunBallPolicy("oracle", p, seeds, 2);
  const BallPolicyResult blind = RunBallPolicy("blind-best", p, seeds, 2);
  const BallPolicyResult hover = RunBallPolicy("hover", p, seeds, 2);
  const BallPolicyResult left = RunBallPolicy("left", p, seeds, 2);
  std::printf("40 throws: oracle %.3f (success %.3f), blind-best %.3f (%s), hover %.3f, left %.3f\n",
              oracle.mean_return, oracle.success_rate, blind.mean_return, blind.plan.c_str(), hover.mean_return,
              left.mean_return);
  EXPECT_GE(oracle.success_rate, 0.97);
  EXPECT_GT(oracle.mean_return, blind.mean_return) << "the oracle beats the best blind plan";
  EXPECT_LE(blind.mean_return, 0.8 * oracle.mean_return) << "the blind ceiling";
  EXPECT_GE(blind.mean_return, hover.mean_return) << "hover is in the blind family";
  EXPECT_GE(blind.mean_return, left.mean_return) << "constant left is in the blind family";
  EXPECT_EQ(oracle.stay_rate_harmless, 1.0) << "the oracle never dodges a harmless throw";
  EXPECT_EQ(hover.stay_rate_harmless, 1.0);
  EXPECT_EQ(left.stay_rate_harmless, 0.0);
  BallLevels l;
  l.oracle_return = oracle.mean_return;
  l.blind_best_return = blind.mean_return;
  EXPECT_DOUBLE_EQ(l.Score(oracle.mean_return), 1.0);
  EXPECT_DOUBLE_EQ(l.Score(blind.mean_return), 0.0);
  EXPECT_LT(l.Score(left.mean_return), 0.0);
}

// The camera-only heuristic (events and odometry, no true ball state; its
// defaults fitted on other throws, docs/results.md "Sixth pass (ball6)")
// beats the best blind plan in hindsight on a fixed set of default throws.
TEST(BallReferenceTest, CameraHeuristicBeatsBlindBest) {
  const scenarios::BallAvoidanceParams p;
  const std::vector<std::uint64_t> seeds = BallThrowSeeds(7, kBallEvalStream, 12);
  const BallPolicyResult camera = RunBallPolicy("camera", p, seeds, 2);
  const BallPolicyResult blind = RunBallPolicy("blind-best", p, seeds, 2);
  std::printf("12 throws: camera %.3f (success %.3f, hit %.3f, stay %.3f), blind-best %.3f (%s)\n", camera.mean_return,
              camera.success_rate, camera.hit_rate_threatening, camera.stay_rate_harmless, blind.mean_return,
              blind.plan.c_str());
  // Measured: 2.751 against 2.133 (hover 1250 ms, right 350 ms, fly back), no hit, every harmless throw stayed.
  EXPECT_GT(camera.mean_return, blind.mean_return + 0.3);
  EXPECT_GT(camera.stay_rate_harmless, 0.8);
  const std::vector<std::uint64_t> few(seeds.begin(), seeds.begin() + 3);
  EXPECT_EQ(RunBallPolicy("camera", p, few, 1).mean_return, RunBallPolicy("camera", p, few, 2).mean_return)
      << "any thread count";
}

TEST(BallReferenceTest, InputEncoderCountsTheFlightsClockInFrames) {
  BallInputParams p;
  p.clock_bins = 3;
  p.clock_bin_frames = 2;
  BallInputEncoder enc(p, 10);
  EXPECT_EQ(enc.n_inputs(), 10 + 3);
  std::vector<std::int32_t> bins;
  enc.Reset();
  for (int frame = 0; frame < 8; ++frame) {
    enc.PushFrame({});
    const auto in = enc.Encode(0.0, 0.0);
    ASSERT_EQ(in.size(), 1u);
    bins.push_back(in[0] - 10);
  }
  EXPECT_EQ(bins, (std::vector<std::int32_t>{0, 0, 1, 1, 2, 2, 2, 2})) << "2 frames a bin, the last bin open";
  enc.Reset();
  enc.PushFrame({});
  EXPECT_EQ(enc.Encode(0.0, 0.0)[0], 10) << "a new episode starts the clock again";
  p.clock_bin_frames = 0;
  try {
    BallInputEncoder bad(p, 10);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("clock_bin_frames: ", 0), 0u) << e.what();
  }
}

TEST(BallReferenceTest, InputEncoderPutsFrameAgesPolarityAndOdometryOnTheirOwnNeurons) {
  BallInputParams p;
  p.frames = 2;
  p.polarity = 1;
  p.odometry_bins = 4;
  BallInputEncoder enc(p, 10);
  EXPECT_EQ(enc.n_inputs(), 10 * 2 * 2 + 4 + 2);
  const physics::PixelEvent a[] = {{3, 1}, {4, -1}};
  const physics::PixelEvent b[] = {{5, 1}};
  enc.PushFrame(a);
  enc.PushFrame(b);
  const auto in = enc.Encode(0.6, -1.0);  // bin 3 of [-1, 1], moving right
  const std::vector<std::int32_t> got(in.begin(), in.end());
  EXPECT_EQ(got, (std::vector<std::int32_t>{5, 20 + 3, 30 + 4, 40 + 3, 40 + 4 + 1}));
  p.frames = 0;
  try {
    BallInputEncoder bad(p, 10);
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("frames: ", 0), 0u) << e.what();
  }
}

TEST(BallReferenceTest, InputEncoderPoolsEventsIntoCellsOnce) {
  BallInputParams p;
  p.polarity = 1;
  p.pool_px = 2;
  BallInputEncoder enc(p, 4, 3);  // 4 x 3 pixels -> 2 x 2 cells (the last row of cells half full)
  EXPECT_EQ(enc.n_cells(), 4);
  EXPECT_EQ(enc.n_inputs(), 4 * 2);
  // Pixels (0,0) and (0,1) share cell 0; (2,3) is cell 3, darkening; (1,2) is cell 1.
  const physics::PixelEvent e[] = {{0, 1}, {1, 1}, {11, -1}, {6, 1}};
  enc.PushFrame(e);
  const auto in = enc.Encode(0.0, 0.0);
  EXPECT_EQ(std::vector<std::int32_t>(in.begin(), in.end()), (std::vector<std::int32_t>{0, 4 + 3, 1}));
  // The marks are cleared: the same frame encodes the same way again.
  const auto again = enc.Encode(0.0, 0.0);
  EXPECT_EQ(std::vector<std::int32_t>(again.begin(), again.end()), (std::vector<std::int32_t>{0, 4 + 3, 1}));
  p.pool_px = 0;
  try {
    BallInputEncoder bad(p, 4, 3);
    FAIL();
  } catch (const std::invalid_argument& ex) {
    EXPECT_EQ(std::string(ex.what()).rfind("pool_px: ", 0), 0u) << ex.what();
  }
}

TEST(BallTrainerTest, SameSeedSameWeightsWithOneAndTwoThreads) {
  for (const char* agent : {"snn", "ann"}) {
    BallTrainer one(11, SmallRun(agent, 1), 16), two(11, SmallRun(agent, 2), 16);
    NullSink sink;
    Train(one, sink);
    Train(two, sink);
    const WeightsExport a = one.ExportWeights(), b = two.ExportWeights();
    ASSERT_EQ(a.tensors.size(), b.tensors.size());
    for (std::size_t i = 0; i < a.tensors.size(); ++i)
      EXPECT_EQ(a.tensors[i].data, b.tensors[i].data) << agent << " " << a.tensors[i].name;
    // And training moved them.
    BallTrainer fresh(11, SmallRun(agent, 1), 0);
    EXPECT_NE(fresh.ExportWeights().tensors[0].data, a.tensors[0].data) << agent;
    EXPECT_EQ(one.EvaluateAgent(3, 8).success_rate, two.EvaluateAgent(3, 8).success_rate);
  }
}

// The imitation warm start (docs/results.md, "Fourth wave"): the oracle
// flies the throws (share 1) and labels every decision; the same weights
// on one and two threads, the labels reach the update, and the oracle-flown
// training throws earn what the oracle earns (none hit).
// A short imitation warm start whose throws the teacher flies.
BallConfig ImitationRun(const char* agent, int threads, const char* teacher) {
  BallConfig c = SmallRun(agent, threads);
  c.training.episodes_per_batch = 4;
  c.training.imitation_episodes = 4;
  c.training.imitation_teacher = teacher;
  c.training.imitation_oracle_start = 1.0;
  c.training.imitation_oracle_end = 1.0;
  c.training.imitation_hover_weight = 0.2;
  c.training.validate_every = 0;
  return c;
}

TEST(BallTrainerTest, ImitationLearnsTheOraclesLabelsOnAnyThreadCount) {
  for (const char* agent : {"snn", "ann"}) {
    auto config = [&](int threads) { return ImitationRun(agent, threads, "oracle"); };
    BallTrainer one(7, config(1), 4), two(7, config(2), 4);
    NullSink sink;
    nlohmann::json row;
    while (!one.finished()) row = one.Advance(sink);
    Train(two, sink);
    const WeightsExport a = one.ExportWeights(), b = two.ExportWeights();
    for (std::size_t i = 0; i < a.tensors.size(); ++i)
      EXPECT_EQ(a.tensors[i].data, b.tensors[i].data) << agent << " " << a.tensors[i].name;
    BallTrainer fresh(7, config(1), 0);
    EXPECT_NE(fresh.ExportWeights().tensors[0].data, a.tensors[0].data) << agent;
    EXPECT_EQ(row["success_rate"].get<double>(), 1.0) << agent << ": the oracle flew these throws";
    EXPECT_GT(row["return"].get<double>(), 2.0) << agent;
    const double agreement = row["train_agreement"].get<double>();
    EXPECT_GT(agreement, 0.0) << agent;
    EXPECT_LE(agreement, 1.0) << agent;
    // The oracle labels held-out decisions too; the greedy agent flies them.
    const BallEvaluation e = one.EvaluateStream(3, kBallEvalStream, 2, true);
    EXPECT_GE(e.teacher_agreement, 0.0) << agent;
    EXPECT_LT(one.EvaluateStream(3, kBallEvalStream, 2).teacher_agreement, 0.0) << agent << ": no teacher";
  }
}

// The same warm start with the camera-only teacher (its labels are a
// function of the agent's own inputs): deterministic on one and two
// threads, the labels reach the update, the teacher flies its throws.
TEST(BallTrainerTest, ImitationOfTheCameraTeacherOnAnyThreadCount) {
  auto config = [&](int threads) { return ImitationRun("snn", threads, "camera"); };
  BallTrainer one(7, config(1), 4), two(7, config(2), 4);
  NullSink sink;
  nlohmann::json row;
  while (!one.finished()) row = one.Advance(sink);
  Train(two, sink);
  const WeightsExport a = one.ExportWeights(), b = two.ExportWeights();
  for (std::size_t i = 0; i < a.tensors.size(); ++i) EXPECT_EQ(a.tensors[i].data, b.tensors[i].data) << a.tensors[i].name;
  BallTrainer fresh(7, config(1), 0);
  EXPECT_NE(fresh.ExportWeights().tensors[0].data, a.tensors[0].data);
  std::printf("camera-flown imitation batch: success %.3f, return %.3f, agreement %.3f\n",
              row["success_rate"].get<double>(), row["return"].get<double>(), row["train_agreement"].get<double>());
  EXPECT_GT(row["return"].get<double>(), 1.5) << "the camera teacher flew these throws";
  const double agreement = row["train_agreement"].get<double>();
  EXPECT_GT(agreement, 0.0);
  EXPECT_LE(agreement, 1.0);
  EXPECT_EQ(one.config()["training"]["imitation_teacher"], "camera");
}

// An old config (written before snn.imitation_silent_push and
// snn.imitation_latency_weight existed) and the
// same config with it at its default train the same weights, bit for bit
// (the push itself is checked in tests/snn/hidden_actor_critic_test.cc).
TEST(BallTrainerTest, ImitationSilentPushAtItsDefaultIsTheOldStep) {
  nlohmann::json old_config = ToJson(ImitationRun("snn", 2, "oracle"));
  old_config["snn"].erase("imitation_silent_push");
  old_config["snn"].erase("imitation_latency_weight");
  nlohmann::json explicit_default = old_config;
  explicit_default["snn"]["imitation_silent_push"] = 0.01;
  explicit_default["snn"]["imitation_latency_weight"] = 0.0;
  BallTrainer a(7, BallConfigFromJson(old_config), 4), b(7, BallConfigFromJson(explicit_default), 4);
  NullSink sink;
  Train(a, sink);
  Train(b, sink);
  const WeightsExport wa = a.ExportWeights(), wb = b.ExportWeights();
  for (std::size_t i = 0; i < wa.tensors.size(); ++i) EXPECT_EQ(wa.tensors[i].data, wb.tensors[i].data) << wa.tensors[i].name;
  BallTrainer fresh(7, BallConfigFromJson(old_config), 0);
  EXPECT_NE(fresh.ExportWeights().tensors[1].data, wa.tensors[1].data) << "the imitation moved the weights";
}

TEST(BallTrainerTest, SpikingAgentLearnsToDodgeInAShortRun) {
  BallConfig c = EasyRun("snn", 2);
  c.training.episodes_per_batch = 16;
  BallTrainer t(1, c, 480);
  NullSink sink;
  std::vector<double> success, ret;
  while (!t.finished()) {
    const nlohmann::json row = t.Advance(sink);
    success.push_back(row["success_rate"].get<double>());
    ret.push_back(row["return"].get<double>());
  }
  EXPECT_EQ(sink.episodes, 480);
  EXPECT_GT(sink.rasters, 0);
  // The exploring (sampled) policy learns: its success over the last five
  // batches against the first five.
  auto mean = [](const std::vector<double>& x, std::size_t from, std::size_t n) {
    double s = 0;
    for (std::size_t i = from; i < from + n; ++i) s += x[i];
    return s / static_cast<double>(n);
  };
  const std::size_t n = success.size();
  EXPECT_GT(mean(success, n - 5, 5), mean(success, 0, 5) + 0.3);
  EXPECT_GT(mean(ret, n - 5, 5), mean(ret, 0, 5) + 0.3);
  // The greedy policy on held-out throws, against hovering on the same throws.
  const BallEvaluation after = t.EvaluateAgent(5, 40);
  const double hover = HoverSuccess(c, 40);
  EXPECT_LT(hover, 0.1);
  EXPECT_GT(after.success_rate, hover + 0.6);
  EXPECT_GT(after.mean_decision_ms, 2.0);
  EXPECT_LE(after.mean_decision_ms, c.lif.window_ms + 1);
}

// The default recipe on the default throws, briefly (960 throws, 26 s of
// CPU): a fixed seed, the greedy agent on the 40 fixed throws of the
// blind-ceiling test above, against the blind policies on the same throws.
// An agent with no clock can only tell that the ball has left the hand from
// the camera's events, so a return well above every constant blind policy
// (the best of them flies away at once: 0.368) is the agent waiting for the
// throw with its eyes (it reads 0.703). It does NOT beat blind-best (1.681
// on these throws, a plan timed in hindsight): no short run does yet, and
// the full run stays below it too (docs/results.md).
TEST(BallTrainerTest, DefaultRecipeWaitsForTheThrowWithItsEyes) {
  BallConfig c = BallDefaults("snn");
  c.training.threads = 2;
  c.training.reference_levels = 0;
  c.training.validation_episodes = 50;
  BallTrainer t(kShortRunSeed, c, kShortRunThrows);
  NullSink sink;
  Train(t, sink);
  const std::vector<std::uint64_t> seeds = BallThrowSeeds(7, kBallEvalStream, 40);
  const BallEvaluation agent = t.EvaluateAgent(7, 40);
  double best_constant = -1e9;
  for (const char* p : {"left", "right", "hover"})
    best_constant = std::max(best_constant, RunBallPolicy(p, c.scenario, seeds, 2).mean_return);
  const BallPolicyResult blind = RunBallPolicy("blind-best", c.scenario, seeds, 2);
  std::printf("%d throws: agent return %.3f (success %.3f, threatening %.3f, harmless %.3f, ends %.2f m away), "
              "best constant %.3f, blind-best %.3f (%s)\n",
              kShortRunThrows, agent.mean_return, agent.success_rate, agent.mean_return_threatening,
              agent.mean_return_harmless, agent.mean_final_distance_m, best_constant, blind.mean_return,
              blind.plan.c_str());
  EXPECT_GE(agent.success_rate, 0.6);
  EXPECT_GT(agent.mean_return, best_constant + kShortRunMargin) << "it waits for the release";
  EXPECT_GT(agent.mean_return_harmless, best_constant + kShortRunMargin) << "it stays for some harmless throws";
}

// The tracker-imitation recipe (docs/configs/ball_tracker_imitation.json,
// docs/results.md "Eighth pass (ball10)") shortened to kTrackerRunThrows
// throws in batches of 8 without validation: a fixed seed, the greedy spiking agent on the
// 40 fixed default throws of the blind-ceiling test, against the best blind
// plan in hindsight on the same throws. Beating blind-best needs the
// camera: which throws to dodge, when, which way (and flying back).
constexpr int kTrackerRunThrows = 160;
constexpr double kTrackerRunMargin = 0.3;

TEST(BallTrainerTest, TrackerImitationBeatsBlindBestInAShortRun) {
  nlohmann::json recipe = nlohmann::json::parse(R"({
    "input": {"pixels": 0, "track_state": 1, "track_miss_bins": 16, "track_miss_range_m": 2.0,
              "track_miss_z_bins": 6, "track_miss_z_range_m": 1.0, "track_tta_bins": 16, "track_tta_max_ms": 800,
              "track_frames_bins": 4, "track_frames_max": 40, "track_vy_bins": 9, "track_spread": 1},
    "snn": {"n_actions": 4, "init_bias_mean": 0.5, "init_bias_std": 0.5, "init_in_std": 2.0},
    "camera_policy": {"lead_ms": 150, "margin_m": 0.25},
    "training": {"imitation_episodes": 200, "imitation_rate": 0.0002, "imitation_hover_weight": 0.5,
                 "imitation_home": 1, "imitation_teacher": "camera"}})");
  recipe["training"]["imitation_episodes"] = kTrackerRunThrows;
  recipe["training"]["episodes_per_batch"] = 8;  // twice the updates of the recipe's 16 (a short run needs them)
  recipe["training"]["validate_every"] = 0;
  recipe["training"]["reference_levels"] = 0;
  recipe["training"]["threads"] = 2;
  const BallConfig c = BallConfigFromJson(recipe);
  BallTrainer t(1, c, kTrackerRunThrows);
  NullSink sink;
  Train(t, sink);
  const std::vector<std::uint64_t> seeds = BallThrowSeeds(7, kBallEvalStream, 40);
  const BallEvaluation agent = t.EvaluateAgent(7, 40);
  const BallPolicyResult blind = RunBallPolicy("blind-best", c.scenario, seeds, 2);
  std::printf("%d throws: agent return %.3f (success %.3f, threatening hit %.3f, harmless stayed %.3f, ends %.2f m "
              "away, decision %.1f ms), blind-best %.3f (%s)\n",
              kTrackerRunThrows, agent.mean_return, agent.success_rate, agent.hit_rate_threatening,
              agent.stay_rate_harmless, agent.mean_final_distance_m, agent.mean_decision_ms, blind.mean_return,
              blind.plan.c_str());
  EXPECT_GT(agent.mean_return, blind.mean_return + kTrackerRunMargin) << "it sees which throws to dodge, when and where";
  EXPECT_GT(agent.stay_rate_harmless, 0.2) << "it stays for some harmless throws";
}

TEST(BallTrainerTest, ConventionalBaselineLearnsToo) {
  BallConfig c = EasyRun("ann", 2);
  c.training.episodes_per_batch = 16;
  BallTrainer untrained(1, c, 0), t(1, c, 800);
  NullSink sink;
  Train(t, sink);
  const BallEvaluation before = untrained.EvaluateAgent(5, 60), after = t.EvaluateAgent(5, 60);
  EXPECT_GT(after.success_rate, HoverSuccess(c, 60) + 0.4);
  EXPECT_GT(after.success_rate, before.success_rate + 0.2) << "before " << before.success_rate;
  // One decision per camera frame.
  EXPECT_NEAR(after.mean_decision_ms, 1000.0 / c.scenario.camera.fps, 1.5);
}

TEST(BallTrainerTest, CheckpointRoundTripAndRegistry) {
  BallTrainer t(4, SmallRun("snn", 2), 16);
  NullSink sink;
  t.Advance(sink);
  const std::string bytes = t.SaveCheckpoint();
  BallTrainer u(4, SmallRun("snn", 2), 16);
  u.LoadCheckpoint(bytes);
  EXPECT_EQ(u.units_done(), 8);
  EXPECT_EQ(u.ExportWeights().tensors[1].data, t.ExportWeights().tensors[1].data);
  // Continuing from the checkpoint gives what continuing the original gives.
  t.Advance(sink);
  u.Advance(sink);
  EXPECT_EQ(u.ExportWeights().tensors[0].data, t.ExportWeights().tensors[0].data);

  bool ball = false, window = false;
  for (const ScenarioInfo& s : Scenarios()) {
    ball = ball || (s.name == "ball" && s.default_config.contains("snn") && s.default_budget.contains("episodes"));
    window = window || s.name == "window";
  }
  EXPECT_TRUE(ball);
  EXPECT_TRUE(window);
  auto made = MakeTrainer("ball", 2, {{"agent", "ann"}, {"training", {{"threads", 1}}}}, {{"episodes", 8}});
  EXPECT_EQ(made->scenario(), "ball");
  EXPECT_EQ(made->units_total(), 8);
  const WeightsExport w = made->ExportWeights();
  EXPECT_EQ(w.metadata["agent"], "ann");
  // The default input: 2 frames x on/off events per pixel, then 8 odometry bins and 2 direction neurons.
  EXPECT_EQ(FindTensor(w, "hidden.weight").shape[1], 64 * 48 * 2 * 2 + 8 + 2);
}

TEST(BallTrainerTest, BadConfigIsRejectedNamingTheField) {
  auto message = [](const nlohmann::json& overrides) {
    try {
      BallConfigFromJson(overrides);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(message({{"snn", {{"n_hidden", 0}}}}).rfind("snn.n_hidden: ", 0), 0u);
  EXPECT_EQ(message({{"snn", {{"no_such_field", 1}}}}).rfind("snn.no_such_field: unknown field", 0), 0u);
  EXPECT_EQ(message({{"training", {{"threads", 0}}}}).rfind("training.threads: ", 0), 0u);
  EXPECT_EQ(message({{"ann", {{"alpha", -1.0}}}}).rfind("ann.alpha: ", 0), 0u);
  EXPECT_EQ(message({{"agent", "cnn"}}).rfind("agent: ", 0), 0u);
  EXPECT_EQ(message({{"scenario", {{"reward", {{"hit_penalty_factor", 0.5}}}}}}).rfind("scenario.hit_penalty_factor", 0), 0u);
  EXPECT_EQ(message({{"scenario", {{"nope", nlohmann::json::object()}}}}).rfind("scenario.nope: ", 0), 0u);
  EXPECT_EQ(message({{"lif", {{"tau0_ms", 10.0}}}}).rfind("lif.", 0), 0u);
  EXPECT_EQ(message({{"input", {{"pool_px", 0}}}}).rfind("input.pool_px: ", 0), 0u);
  EXPECT_EQ(message({{"input", {{"clock_bins", -1}}}}).rfind("input.clock_bins: ", 0), 0u);
  EXPECT_EQ(message({{"snn", {{"n_actions", 5}}}}).rfind("snn.n_actions: ", 0), 0u);
  EXPECT_EQ(message({{"snn", {{"n_actions", 4}}}}), "accepted") << "left, right, hover and home";
  EXPECT_EQ(message({{"training", {{"curriculum_episodes", -1}}}}).rfind("training.curriculum_episodes: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_episodes", -1}}}}).rfind("training.imitation_episodes: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_rate", -1.0}}}}).rfind("training.imitation_rate: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_temperature_ms", 0.0}}}}).rfind("training.imitation_temperature_ms: ", 0),
            0u);
  EXPECT_EQ(message({{"training", {{"imitation_oracle_start", 1.5}}}}).rfind("training.imitation_oracle_start: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_oracle_end", -0.1}}}}).rfind("training.imitation_oracle_end: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_home", 2}}}}).rfind("training.imitation_home: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_hover_weight", -1.0}}}}).rfind("training.imitation_hover_weight: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_margin_m", -0.1}}}}).rfind("training.imitation_margin_m: ", 0), 0u);
  EXPECT_EQ(message({{"snn", {{"imitation_silent_push", -0.5}}}}).rfind("snn.imitation_silent_push: ", 0), 0u);
  EXPECT_EQ(message({{"snn", {{"imitation_latency_weight", -0.5}}}}).rfind("snn.imitation_latency_weight: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_teacher", "teacher"}}}}).rfind("training.imitation_teacher: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_teacher", 1}}}}).rfind("training.imitation_teacher: ", 0), 0u);
  EXPECT_EQ(message({{"training", {{"imitation_teacher", "camera"}}}}), "accepted");
  EXPECT_EQ(message({{"camera_policy", {{"margin_m", -1.0}}}}).rfind("camera_policy.margin_m: ", 0), 0u);
  EXPECT_EQ(message({{"camera_policy", {{"min_frames", 1}}}}).rfind("camera_policy.min_frames: ", 0), 0u);
  EXPECT_EQ(message({{"camera_policy", {{"no_such", 1}}}}).rfind("camera_policy.no_such: unknown field", 0), 0u);
  EXPECT_EQ(message({{"curriculum", {{"reward", {{"hit_penalty_factor", 0.5}}}}}}).rfind("curriculum.hit_penalty_factor", 0),
            0u);
  EXPECT_EQ(message({{"curriculum", {{"nope", nlohmann::json::object()}}}}).rfind("curriculum.nope: ", 0), 0u);
  EXPECT_EQ(message({{"curriculum", {{"camera", {{"width_px", 32}}}}}}).rfind("curriculum.camera: ", 0), 0u);
  EXPECT_THROW(MakeTrainer("ball", 1, nlohmann::json::object(), {{"iterations", 3}}), std::invalid_argument);
  // The curriculum starts from the scenario's overrides and adds its own.
  const BallConfig c = BallConfigFromJson({{"scenario", {{"ball", {{"harmless_fraction", 0.5}}}}},
                                           {"curriculum", {{"ball", {{"release_time_max_ms", 0}, {"release_time_min_ms", 0}}}}}});
  EXPECT_EQ(c.curriculum.ball.harmless_fraction, 0.5);
  EXPECT_EQ(c.curriculum.ball.release_time_max_ms, 0.0);
  EXPECT_EQ(c.scenario.ball.release_time_max_ms, scenarios::BallAvoidanceParams{}.ball.release_time_max_ms);
  EXPECT_EQ(BallConfigFromJson(ToJson(c)).curriculum.ball.release_time_max_ms, 0.0) << "round trip";
}

// The first curriculum_episodes training throws come from the curriculum:
// a curriculum equal to the scenario trains the very same weights.
TEST(BallTrainerTest, CurriculumThrowsAreTheFirstTrainingThrows) {
  BallConfig same = SmallRun("snn", 2), other = SmallRun("snn", 2);
  same.training.curriculum_episodes = other.training.curriculum_episodes = 8;
  other.curriculum.ball.release_time_min_ms = other.curriculum.ball.release_time_max_ms = 0.0;
  BallTrainer plain(5, SmallRun("snn", 2), 16), a(5, same, 16), b(5, other, 16);
  NullSink sink;
  Train(plain, sink);
  Train(a, sink);
  Train(b, sink);
  EXPECT_EQ(plain.ExportWeights().tensors[0].data, a.ExportWeights().tensors[0].data);
  EXPECT_NE(plain.ExportWeights().tensors[0].data, b.ExportWeights().tensors[0].data);
}

}  // namespace
}  // namespace spikefly::engine
