// The window trainer: learning from Bullet flights. Bad fields are rejected
// naming them, the same seed gives the same weights with 1 and 2 threads, a
// short fixed-seed training from scratch beats the untrained actor by a
// clear margin, and the stream carries the events the dashboard draws.
#include <algorithm>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "server/engine/trainer.h"
#include "server/engine/window_trainer.h"

namespace spikefly::engine {
namespace {

class Collect final : public EventSink {
 public:
  void Publish(Event e) override { events.push_back(std::move(e)); }
  std::vector<Event> events;
};

void ExpectRejected(const nlohmann::json& overrides, const std::string& field) {
  try {
    WindowConfigFromJson(overrides);
    FAIL() << "accepted " << overrides.dump();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind(field + ":", 0), 0u) << e.what();
  }
}

TEST(WindowTrainerTest, RejectsBadFieldsNamingThem) {
  ExpectRejected({{"training", {{"input_code", 7}}}}, "training.input_code");
  ExpectRejected({{"training", {{"threads", 0}}}}, "training.threads");
  ExpectRejected({{"scenario", {{"wind", {{"gust_tau_ms", -1.0}}}}}}, "scenario.gust_tau_ms");
  ExpectRejected({{"scenario", {{"wind", {{"gusts", 1.0}}}}}}, "scenario.wind.gusts");
  ExpectRejected({{"scenario", {{"sensor", {{"noise_std_gray", "loud"}}}}}}, "scenario.sensor.noise_std_gray");
  ExpectRejected({{"scenario", {{"episode", {{"window_side_spread_m", 2.0}}}}}}, "scenario.window_side_spread_m");
  ExpectRejected({{"scenario", {{"weather", {}}}}}, "scenario.weather");
  ExpectRejected({{"scripted", {{"gain", 9.0}}}}, "scripted.gain");
  ExpectRejected({{"placements", 0}}, "placements");
  ExpectRejected({{"training", {{"diagonal_moves", 2}}}}, "training.diagonal_moves");
  ExpectRejected({{"training", {{"centring_moves", -1}}}}, "training.centring_moves");
  ExpectRejected({{"training", {{"input_code", 4}}}}, "training.input_code");
  ExpectRejected({{"training", {{"search_move", 8}}}}, "training.search_move");
  ExpectRejected({{"training", {{"search_move", 5}, {"diagonal_moves", 0}}}}, "training.search_move");
  ExpectRejected({{"training", {{"search_looks", 3}}}}, "training.search_looks");
  ExpectRejected({{"training", {{"forward_on_memory", 2}}}}, "training.forward_on_memory");
  ExpectRejected({{"training", {{"search_sweep", 2}}}}, "training.search_sweep");
  ExpectRejected({{"training", {{"search_give_up", -1}}}}, "training.search_give_up");
  ExpectRejected({{"training", {{"mirror_updates", 3}}}}, "training.mirror_updates");
  ExpectRejected({{"training", {{"validation_placements", 0}}}}, "training.validation_placements");
  ExpectRejected({{"training", {{"keep_best", -1}}}}, "training.keep_best");
  ExpectRejected({{"scenario", {{"episode", {{"start_yaw_max_deg", 45.0}}}}}}, "scenario.start_yaw_max_deg");
  ExpectRejected({{"scenario", {{"perception", {{"merge_split", 3}}}}}}, "scenario.merge_split");
  // The clean task is one switch away.
  const WindowConfig clean = WindowConfigFromJson({{"scenario", {{"clean", true}}}});
  EXPECT_EQ(clean.scenario.sensor.noise_std_gray, 0.0);
  EXPECT_EQ(clean.scenario.wind.steady_lateral_max_mps, 0.0);
  EXPECT_EQ(clean.scenario.wall.window_side_m, 1.0);
  EXPECT_EQ(clean.scenario.episode.start_yaw_max_deg, 0.0);
  // The default's start heading is +-10 degrees; facing the wall is one field away.
  EXPECT_EQ(WindowConfigFromJson({}).scenario.episode.start_yaw_max_deg, 10.0);
  EXPECT_EQ(WindowConfigFromJson({{"scenario", {{"episode", {{"start_yaw_max_deg", 0.0}}}}}})
                .scenario.episode.start_yaw_max_deg,
            0.0);
}

// A small, quick configuration: short flights.
nlohmann::json Small(int threads, int code, int init) {
  return {{"training", {{"threads", threads}, {"episodes_per_batch", 8}, {"input_code", code},
                        {"init_gridworld", init}, {"raster_every", 1}, {"validate_every", 1},
                        {"validation_placements", 8}}},
          {"scenario", {{"episode", {{"max_moves", 6}, {"settle_ms", 1500.0}}}}},
          {"placements", 20}};
}

TEST(WindowTrainerTest, SameSeedGivesTheSameWeightsWithOneAndTwoThreads) {
  std::vector<WeightsExport> out;
  for (int threads : {1, 2}) {
    auto t = MakeTrainer("window", 5, Small(threads, 3, 1), {{"episodes", 16}});
    Collect sink;
    while (!t->finished()) t->Advance(sink);
    out.push_back(t->ExportWeights());
  }
  ASSERT_EQ(out[0].tensors.size(), 1u);
  EXPECT_EQ(out[0].tensors[0].data, out[1].tensors[0].data);
}

TEST(WindowTrainerTest, KeepBestEndsTheRunWithTheBestValidatedWeights) {
  // Validated before the first batch, after each and after the last, on placements of their own stream;
  // the run ends with the weights of the best score (the start's, if no batch beat it).
  auto t = MakeTrainer("window", 2, Small(2, 3, 1), {{"episodes", 24}});
  Collect sink;
  nlohmann::json row;
  double best_seen = 1e9;
  while (!t->finished()) {
    row = t->Advance(sink);
    ASSERT_GE(row["validation_score"].get<double>(), 0.0) << row.dump();
    best_seen = std::min(best_seen, row["validation_score"].get<double>());
  }
  const auto& w = dynamic_cast<const WindowTrainer&>(*t);
  EXPECT_LE(row["best_validation_score"].get<double>(), best_seen);
  // The weights the run ends with score the best validation score.
  EXPECT_DOUBLE_EQ(w.ValidationScore(w.Validate()), row["best_validation_score"].get<double>()) << row.dump();
  if (row["best_batch"].get<int>() != row["batch"].get<int>()) {
    EXPECT_EQ(row["restored_batch"], row["best_batch"]);
  }
  // The validation placements are not the held-out ones.
  EXPECT_NE(w.Validate().ToJson().dump(), w.EvaluatePilot(WindowPilot::kSpiking, 2, 8).ToJson().dump());
}

TEST(WindowTrainerTest, TheSearchSweepsBothWaysAndGivesUpInsteadOfLoopingToTheMoveLimit) {
  // A blind camera (Canny finds no edge): the window is never found. The search flies down to the altitude
  // limit, turns, flies up to the other one and gives the flight up; without the sweep and the give-up it
  // looked again at the limit until max_moves.
  const nlohmann::json blind = {{"perception", {{"canny_low", 2000.0}, {"canny_high", 2000.0}}}};
  const auto fly = [&](const nlohmann::json& training, std::vector<nlohmann::json>* log) {
    nlohmann::json c = {{"training", training}, {"scenario", blind}, {"placements", 4}};
    c["training"]["raster_every"] = 0;
    auto t = MakeTrainer("window", 1, c, {{"episodes", 0}});
    return dynamic_cast<const WindowTrainer&>(*t).EvaluatePilot(WindowPilot::kSpiking, 3, 4, log, false);
  };
  std::vector<nlohmann::json> log;
  const WindowEvaluation e = fly(nlohmann::json::object(), &log);
  EXPECT_EQ(e.lost_rate, 1.0) << e.ToJson().dump();
  EXPECT_LE(e.mean_moves, 10.0) << e.ToJson().dump();  // at most 4 rows down and 4 up, and a look or two
  for (const nlohmann::json& f : log) {
    int down = 0, up = 0;
    for (const nlohmann::json& d : f["decisions"]) {
      down += d["action"] == "down";
      up += d["action"] == "up";
      if (up > 0) {
        EXPECT_NE(d["action"], "down") << f.dump();  // one sweep: down, then up
      }
    }
    EXPECT_GE(up, 1) << f.dump();
    EXPECT_LE(f["moves"].get<int>(), down + up + 2) << f.dump();
  }
  const WindowEvaluation looping = fly({{"search_sweep", 0}, {"search_give_up", 0}}, nullptr);
  EXPECT_EQ(looping.mean_moves, 30.0) << looping.ToJson().dump();
  EXPECT_EQ(looping.lost_rate, 0.0);
}

TEST(WindowTrainerTest, MirrorImageCellsShareTheirUpdates) {
  // One batch from the gridworld start: with mirror_updates each weight moves as its left-right mirror image's
  // (cell (r, c) <-> (r, 4 - c), left <-> right, up-left <-> up-right, ...), but where a clip stops it.
  const nlohmann::json c = {{"training", {{"episodes_per_batch", 8}, {"raster_every", 0}, {"validate_every", 0}}},
                            {"scenario", {{"episode", {{"max_moves", 6}}}}}};
  auto t = MakeTrainer("window", 4, c, {{"episodes", 8}});
  const auto& w = dynamic_cast<const WindowTrainer&>(*t);
  const snn::Weights before = w.agent().weights();
  Collect sink;
  t->Advance(sink);
  const snn::Weights after = w.agent().weights();
  const snn::Weights d = after - before;
  const auto& ap = w.agent().params();
  const int mirror_action[] = {0, 1, 3, 2, 5, 4, 7, 6, 8};  // up, down, left, right, the diagonals, look again
  const auto inside = [&](int r, int col) {
    const double x = after(r, col);
    return r < ap.n_critic ? x > ap.critic_w_min && x < ap.critic_w_max : x > ap.actor_w_min && x < ap.actor_w_max;
  };
  int compared = 0, moved = 0;
  for (int r = 0; r < d.rows(); ++r) {
    const int mr = r < ap.n_critic ? r : ap.n_critic + mirror_action[r - ap.n_critic];
    for (int col = 0; col < d.cols(); ++col) {
      const int mc = col < 25 ? (col / 5) * 5 + 4 - col % 5 : col;
      if (!inside(r, col) || !inside(mr, mc)) continue;
      ++compared;
      moved += d(r, col) != 0;
      EXPECT_NEAR(d(r, col), d(mr, mc), 1e-6) << "row " << r << " input " << col;
    }
  }
  EXPECT_GT(moved, 20) << compared;
}

TEST(WindowTrainerTest, ShortTrainingFromScratchBeatsTheUntrainedActor) {
  // The clean task, short flights: the random actor rarely reaches the centre in 6 moves.
  // The grid moves only (no diagonals, one cell exactly), as the gridworld's; the from-scratch recipe has no
  // mirrored updates (with them, 3 seeds x 60 placements: 28% against 38% success, docs/results.md).
  const nlohmann::json c = {{"training", {{"threads", 2}, {"episodes_per_batch", 16}, {"input_code", 0},
                                          {"init_gridworld", 0}, {"temperature_start_ms", 40.0},
                                          {"diagonal_moves", 0}, {"centring_moves", 0},
                                          {"update_scale", 1.0}, {"max_update_norm", 0.0}, {"raster_every", 0},
                                          {"validate_every", 0}, {"mirror_updates", 0}}},
                            {"scenario", {{"clean", true}, {"episode", {{"max_moves", 6}, {"settle_ms", 1200.0}}}}},
                            {"placements", 30}};
  auto untrained = MakeTrainer("window", 3, c, {{"episodes", 0}});
  const double before = untrained->Evaluate(11)["success_rate"].get<double>();
  auto t = MakeTrainer("window", 3, c, {{"episodes", 256}});
  Collect sink;
  while (!t->finished()) t->Advance(sink);
  const nlohmann::json after = t->Evaluate(11);
  std::printf("window from scratch: success %.3f untrained -> %.3f after 256 flights (moves ratio %.2f)\n", before,
              after["success_rate"].get<double>(), after["moves_ratio"].get<double>());
  EXPECT_GE(after["success_rate"].get<double>(), before + 0.3);
}

constexpr int kFlights = 96;

TEST(WindowTrainerTest, FlightTrainingFromTheGridworldStartLearnsTheDiagonalsOnWindyFlights) {
  // The default windy, yawed task. The gridworld start already crosses (it
  // has no diagonal moves to transfer: they start as good as the worse of
  // their two components); flights teach it to take them, so it needs
  // clearly fewer moves, keeping its success. (With the earlier rules,
  // recruit on silent neurons, no TD baseline, a critic stuck at 1, the
  // transferred policy free, 320 flights took success from 99% to 75%.)
  const nlohmann::json c = {{"training", {{"threads", 2}, {"raster_every", 0}}}, {"placements", 40}};
  auto untrained = MakeTrainer("window", 1, c, {{"episodes", 0}});
  const nlohmann::json before = untrained->Evaluate(11);
  auto t = MakeTrainer("window", 1, c, {{"episodes", kFlights}});
  Collect sink;
  nlohmann::json row;
  while (!t->finished()) row = t->Advance(sink);
  const nlohmann::json after = t->Evaluate(11);
  std::printf("window, gridworld start: success %.3f -> %.3f, moves of successful flights %.2f -> %.2f after %d flights\n",
              before["success_rate"].get<double>(), after["success_rate"].get<double>(),
              before["mean_moves_success"].get<double>(), after["mean_moves_success"].get<double>(), kFlights);
  EXPECT_GE(after["success_rate"].get<double>(), before["success_rate"].get<double>() - 0.026);
  EXPECT_LE(after["mean_moves_success"].get<double>(), before["mean_moves_success"].get<double>() - 0.3);
  // The diagnostics ride on every batch row.
  for (const char* k : {"value_rmse", "success_first_value", "success_first_return", "failure_last_td", "mean_td",
                        "td_baseline", "mean_reversals", "mean_not_found_decisions", "mean_relooks"})
    EXPECT_TRUE(row.contains(k)) << k;
}

TEST(WindowTrainerTest, GridworldActorCrossesCleanWindowsEndToEnd) {
  // The paper's clean task, no flight training: the gridworld actor as flown before issue 12.
  auto t = MakeTrainer("window", 1, {{"scenario", {{"clean", true}}}, {"placements", 8}}, {{"episodes", 0}});
  const auto& w = dynamic_cast<const WindowTrainer&>(*t);
  for (WindowPilot pilot : {WindowPilot::kGridworld, WindowPilot::kSpiking}) {
    const WindowEvaluation e = w.EvaluatePilot(pilot, 9, 8);
    EXPECT_EQ(e.success_rate, 1.0) << e.ToJson().dump();
    EXPECT_LE(e.moves_ratio, 1.15) << e.ToJson().dump();
    EXPECT_EQ(e.perception_error_rate, 0.0) << e.ToJson().dump();
  }
  const WeightsExport x = t->ExportWeights();
  EXPECT_EQ(x.metadata["scenario"], "window");
  EXPECT_EQ(x.metadata["gridworld"]["dest_row"], 2);
}

TEST(WindowTrainerTest, StreamsEpisodesWithATrajectoryDecisionsWithTheCameraAndARaster) {
  auto t = MakeTrainer("window", 2, Small(1, 1, 1), {{"episodes", 8}});
  Collect sink;
  const nlohmann::json row = t->Advance(sink);
  for (const char* k : {"success_rate", "contact_rate", "moves_ratio", "mean_moves", "perception_error_rate"})
    EXPECT_TRUE(row.contains(k)) << k;
  int episodes = 0, decisions = 0, rasters = 0, with_path = 0, with_camera = 0;
  for (const Event& e : sink.events) {
    if (e.type == "episode") {
      ++episodes;
      for (const char* k : {"episode", "success", "contact", "moves", "optimal_moves", "return", "duration_ms"})
        EXPECT_TRUE(e.data.contains(k)) << k;
      if (e.data.contains("trajectory")) {
        ++with_path;
        EXPECT_GE(e.data["trajectory"].size(), 2u);
        EXPECT_EQ(e.data["trajectory"][0].size(), 4u);
        EXPECT_EQ(e.data["window"]["center"].size(), 3u);
        EXPECT_TRUE(e.data["window"].contains("side_m"));
        EXPECT_TRUE(e.data["window"].contains("wall_x_m"));
      }
    }
    if (e.type == "decision") {
      ++decisions;
      for (const char* k : {"t_ms", "state", "true_state", "action", "confidence"}) EXPECT_TRUE(e.data.contains(k)) << k;
      if (e.data.contains("camera")) {
        ++with_camera;
        EXPECT_EQ(e.data["camera"]["width"], 160);
        EXPECT_EQ(e.data["camera"]["png_base64"].get<std::string>().rfind("iVBORw0KGgo", 0), 0u);  // PNG signature
        EXPECT_TRUE(e.data.contains("detected"));
      }
    }
    if (e.type == "raster") {
      ++rasters;
      EXPECT_FALSE(e.data["spikes"].empty());
    }
  }
  EXPECT_EQ(episodes, 8);
  EXPECT_EQ(with_path, 1);
  EXPECT_GE(decisions, 1);
  EXPECT_EQ(with_camera, decisions);
  EXPECT_LE(rasters, 1);
}

}  // namespace
}  // namespace spikefly::engine
