// `spikefly render|baseline|perceive`: the Bullet scenarios on their own —
// look at an episode's camera and event frames, measure the reference
// policies of the ball task and the window perception.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgproc.hpp>

#include "physics/events.h"
#include "physics/png.h"
#include "scenarios/ball_avoidance.h"
#include "scenarios/ball_policies.h"
#include "scenarios/window_crossing.h"
#include "server/cli/commands.h"
#include "server/cli/io.h"
#include "server/cli/param_flags.h"
#include "server/engine/ball_trainer.h"
#include "server/engine/config_json.h"
#include "server/engine/seeding.h"

namespace spikefly::cli {
namespace {

using nlohmann::json;

// Seed streams of these commands (server/engine/seeding.h); `baseline ball`
// flies the evaluation's throws through engine::EvaluateBallPolicy.
constexpr std::uint64_t kRenderPolicyStream = 16;
constexpr std::uint64_t kPerceiveStream = 17;

// One flag per field of every group: field `aim_noise_m` of group `ball` is
// `--ball-aim-noise-m`, so that equal field names of different groups differ.
template <class Params>
void AddGroupFlags(CLI::App* cmd, Params& params) {
  VisitGroups(params, [&](const char* group, auto& sub) {
    VisitFields(sub, [&](const char* name, auto& field, const char* comment) {
      cmd->add_option(FlagName(std::string(group) + "_" + name), field, comment)
          ->capture_default_str()
          ->group(std::string("Scenario: ") + group);
    });
  });
}

template <class Params>
json ParamsJson(const Params& params) {
  json out = json::object();
  VisitGroups(params, [&](const char* group, auto& sub) {
    VisitFields(sub, [&](const char* name, auto& field, const char*) { out[group][name] = field; });
  });
  return out;
}

json Vec(const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); }

void WriteScaledPng(const std::filesystem::path& path, const cv::Mat& image, int scale) {
  cv::Mat out = image;
  if (scale > 1) cv::resize(image, out, cv::Size(), scale, scale, cv::INTER_NEAREST);
  physics::WritePng(path, out);
}

std::filesystem::path PrepareOut(const std::string& dir) {
  std::filesystem::path out(dir);
  std::error_code ec;
  std::filesystem::create_directories(out, ec);
  if (ec || !std::filesystem::is_directory(out))
    throw std::invalid_argument("out: cannot create directory \"" + dir + "\"");
  return out;
}

json ContactJson(double t_ms, const physics::Contacts& c) {
  json j{{"t_ms", t_ms}};
  json pairs = json::array();
  if (c.uav_ball) pairs.push_back("uav-ball");
  if (c.uav_wall) pairs.push_back("uav-wall");
  if (c.uav_ground) pairs.push_back("uav-ground");
  if (c.ball_ground) pairs.push_back("ball-ground");
  if (c.ball_wall) pairs.push_back("ball-wall");
  j["pairs"] = pairs;
  return j;
}

void RenderBall(const scenarios::BallAvoidanceParams& params, const std::string& policy_name,
                std::uint64_t seed, const std::filesystem::path& out, int scale) {
  scenarios::BallAvoidance env(params);
  auto policy = scenarios::MakeBallPolicy(policy_name, params);
  policy->Reset(engine::SeedFor(seed, kRenderPolicyStream, 0));
  scenarios::BallObservation obs = env.Reset(seed);
  scenarios::BallInfo info;
  const physics::Throw& th = env.current_throw();
  json frames = json::array(), trajectory = json::array(), contacts = json::array();
  cv::Mat event_image;
  const auto save_frame = [&](const scenarios::BallObservation& o) {
    char name[64];
    std::snprintf(name, sizeof name, "frame_%03d.png", o.frame_index);
    char ev[64];
    std::snprintf(ev, sizeof ev, "events_%03d.png", o.frame_index);
    WriteScaledPng(out / name, env.frame(), scale);
    physics::DrawEvents(o.events, env.camera().width(), env.camera().height(), event_image);
    WriteScaledPng(out / ev, event_image, scale);
    frames.push_back({{"index", o.frame_index}, {"t_ms", o.frame_time_ms}, {"frame", name},
                      {"events", ev}, {"n_events", o.events.size()}});
  };
  save_frame(obs);
  info.uav = env.world().uav();
  info.ball = env.world().ball();
  trajectory.push_back({{"t_ms", 0.0}, {"uav", Vec(info.uav.p_W)}, {"ball", Vec(info.ball.p_W)}});
  scenarios::BallStep step;
  do {
    const scenarios::BallAction a = policy->Act(obs, info);
    step = env.Step(a);
    obs = step.observation;
    info = step.info;
    trajectory.push_back({{"t_ms", obs.time_ms}, {"action", scenarios::BallActionName(a)},
                          {"uav", Vec(info.uav.p_W)}, {"ball", Vec(info.ball.p_W)}});
    if (env.world().contacts().any()) contacts.push_back(ContactJson(obs.time_ms, env.world().contacts()));
    if (obs.frame_ready) save_frame(obs);
  } while (!step.terminated && !step.truncated);
  json episode{{"scenario", "ball"},
               {"seed", seed},
               {"policy", policy_name},
               {"params", ParamsJson(env.params())},
               {"throw", {{"p0", Vec(th.p0_W)}, {"v0", Vec(th.v0_W)}, {"aim", Vec(th.aim_W)}}},
               {"outcome",
                {{"success", info.success}, {"hit", info.hit}, {"ball_passed", info.ball_passed},
                 {"ball_landed", info.ball_landed}, {"truncated", step.truncated},
                 {"duration_ms", obs.time_ms}, {"return", info.episode_return}}},
               {"frames", frames},
               {"trajectory", trajectory},
               {"contacts", contacts}};
  std::FILE* f = std::fopen((out / "episode.json").string().c_str(), "w");
  if (!f) throw std::runtime_error("cannot write episode.json");
  std::fputs(episode.dump(1).c_str(), f);
  std::fclose(f);
  std::printf("%s\n", json{{"out", out.string()}, {"frames", frames.size()}, {"success", info.success},
                           {"duration_ms", obs.time_ms}}.dump().c_str());
}

void RenderWindow(const scenarios::WindowCrossingParams& params, std::uint64_t seed,
                  const std::filesystem::path& out, int scale) {
  scenarios::WindowCrossing env(params);
  env.set_record_trajectory(true);
  scenarios::WindowObservation obs = env.Reset(seed);
  json frames = json::array(), trajectory = json::array(), contacts = json::array();
  cv::Mat previous, event_image;
  std::vector<physics::PixelEvent> events;
  events.reserve(obs.image.total());
  int index = 0;
  const auto save = [&](const scenarios::WindowObservation& o, const scenarios::WindowInfo& info,
                        const char* action) {
    char name[64], ev[64], edges[64];
    std::snprintf(name, sizeof name, "frame_%03d.png", index);
    std::snprintf(ev, sizeof ev, "events_%03d.png", index);
    std::snprintf(edges, sizeof edges, "edges_%03d.png", index);
    WriteScaledPng(out / name, o.image, scale);
    WriteScaledPng(out / edges, env.perception().edges(), scale);
    events.clear();
    if (!previous.empty()) physics::EncodeEvents(previous, o.image, physics::EventParams{}, events);
    physics::DrawEvents(events, o.image.cols, o.image.rows, event_image);
    WriteScaledPng(out / ev, event_image, scale);
    o.image.copyTo(previous);
    json f{{"index", index}, {"t_ms", info.time_ms}, {"frame", name}, {"events", ev}, {"edges", edges},
           {"n_events", events.size()}, {"window_seen", o.window_seen},
           {"true_state", {info.true_state.row, info.true_state.col}}, {"action", action}};
    if (o.window_seen) f["perceived_state"] = {o.state.row, o.state.col};
    frames.push_back(f);
    trajectory.push_back({{"t_ms", info.time_ms}, {"uav", Vec(info.uav.p_W)}});
    ++index;
  };
  scenarios::WindowInfo info;
  info.uav = env.world().uav();
  info.true_state = env.start_cell();
  save(obs, info, "reset");
  scenarios::WindowStep step;
  while (true) {
    const auto a = scenarios::GreedyWindowAction(obs);
    if (!a) break;
    step = env.Step(*a);
    obs = step.observation;
    info = step.info;
    if (info.wall_contact) contacts.push_back(ContactJson(info.time_ms, env.world().contacts_ever()));
    save(obs, info, scenarios::WindowActionName(*a));
    if (step.terminated || step.truncated) break;
  }
  const Eigen::Vector2d w = env.window_yz();
  // The whole path, every trajectory_every_ms (the frames' samples are per decision).
  trajectory = json::array();
  for (const auto& p : env.trajectory()) trajectory.push_back({{"t_ms", p[0]}, {"uav", {p[1], p[2], p[3]}}});
  const Eigen::Vector3d wind = env.steady_wind();
  json episode{{"scenario", "window"},
               {"steady_wind_mps", {wind.x(), wind.y(), wind.z()}},
               {"window_side_m", env.wall().window_side_m},
               {"wall_distance_m", env.wall().distance_m},
               {"seed", seed},
               {"policy", "greedy"},
               {"params", ParamsJson(env.params())},
               {"window_centre_yz", {w.x(), w.y()}},
               {"start_cell", {env.start_cell().row, env.start_cell().col}},
               {"outcome",
                {{"success", info.success}, {"crossed", info.crossed}, {"wall_contact", info.wall_contact},
                 {"moves", info.moves}, {"optimal_moves", info.optimal_moves}, {"duration_ms", info.time_ms}}},
               {"frames", frames},
               {"trajectory", trajectory},
               {"contacts", contacts}};
  std::FILE* f = std::fopen((out / "episode.json").string().c_str(), "w");
  if (!f) throw std::runtime_error("cannot write episode.json");
  std::fputs(episode.dump(1).c_str(), f);
  std::fclose(f);
  std::printf("%s\n", json{{"out", out.string()}, {"frames", frames.size()}, {"success", info.success},
                           {"moves", info.moves}}.dump().c_str());
}

// A reference policy on the throws `eval ball --seed N` uses, with its
// score between blind-best (0) and the oracle (1) on the same throws.
json RunBaseline(scenarios::BallAvoidanceParams params, const std::string& policy_name, int episodes,
                 std::uint64_t seed, const std::string& config, int threads) {
  scenarios::BallCameraParams camera;
  if (episodes < 1) throw std::invalid_argument("episodes: must be >= 1 (got " + std::to_string(episodes) + ")");
  if (!config.empty()) {
    // Scenario overrides as in `train ball --config`: {"scenario": {"ball": {...}}} (or the groups alone).
    json j = ReadConfigArgument(config);
    if (j.contains("camera_policy")) {  // the `camera` policy's settings
      engine::UpdateFromJson(j["camera_policy"], camera, "camera_policy");
      engine::ValidateAs(camera, "camera_policy");
      j.erase("camera_policy");
      if (j.empty()) j = json{{"scenario", json::object()}};
    }
    if (!j.contains("scenario")) j = json{{"scenario", j}};
    engine::BallConfig c = engine::BallDefaults("snn");
    c.scenario = params;
    for (const auto& item : j["scenario"].items()) {
      // Named, not bound: clang 14 cannot capture structured bindings in a lambda.
      const std::string& group = item.key();
      const json& fields = item.value();
      bool found = false;
      VisitGroups(c.scenario, [&](const char* name, auto& sub) {
        if (group != name) return;
        found = true;
        engine::UpdateFromJson(fields, sub, std::string("scenario.") + name);
      });
      if (!found) throw std::invalid_argument("scenario." + group + ": unknown group");
    }
    params = c.scenario;
  }
  scenarios::Validate(params);
  json j = engine::EvaluateBallPolicy(policy_name, params, seed, episodes, threads, camera);
  j["scenario"] = "ball";
  return j;
}

json RunPerceive(const scenarios::WindowCrossingParams& params, int placements, std::uint64_t seed) {
  if (placements < 1)
    throw std::invalid_argument("placements: must be >= 1 (got " + std::to_string(placements) + ")");
  scenarios::WindowCrossing env(params);
  int seen = 0, correct = 0;
  for (int i = 0; i < placements; ++i) {
    const scenarios::WindowObservation obs = env.Reset(engine::SeedFor(seed, kPerceiveStream, static_cast<std::uint64_t>(i)));
    seen += obs.window_seen;
    correct += env.info().perception_correct;
  }
  const double n = placements;
  return {{"scenario", "window"}, {"placements", placements}, {"seed", seed},
          {"accuracy", correct / n}, {"detected_rate", seen / n}, {"errors", placements - correct},
          {"start_jitter_cells", params.episode.start_jitter_cells}};
}

}  // namespace

void AddPhysicsCommands(CLI::App& app) {
  {
    auto scenario = std::make_shared<std::string>("ball");
    auto seed = std::make_shared<std::uint64_t>(1);
    auto out = std::make_shared<std::string>();
    auto policy = std::make_shared<std::string>("oracle");
    auto scale = std::make_shared<int>(1);
    auto ball = std::make_shared<scenarios::BallAvoidanceParams>();
    auto window = std::make_shared<scenarios::WindowCrossingParams>();
    CLI::App* cmd = app.add_subcommand(
        "render", "Run one episode and write its camera frames and event frames (PNG) and episode.json "
                  "(trajectories of UAV and ball, contacts) to a directory");
    cmd->add_option("--scenario", *scenario, "ball or window")->capture_default_str();
    cmd->add_option("--seed", *seed, "Episode seed")->capture_default_str();
    cmd->add_option("--out", *out, "Output directory (created)")->required();
    cmd->add_option("--policy", *policy, "Ball task: hover, random, left, right, oracle or camera (window: greedy)")
        ->capture_default_str();
    cmd->add_option("--scale", *scale, "Enlarge the PNGs by this integer factor (1-16)")
        ->capture_default_str();
    AddGroupFlags(cmd, *ball);
    cmd->callback([=] {
      if (*scenario != "ball" && *scenario != "window")
        throw std::invalid_argument("scenario: must be ball or window (got \"" + *scenario + "\")");
      if (*scale < 1 || *scale > 16)
        throw std::invalid_argument("scale: must be in [1, 16] (got " + std::to_string(*scale) + ")");
      scenarios::MakeBallPolicy(*policy, *ball);  // validates the name
      const auto dir = PrepareOut(*out);
      if (*scenario == "ball") RenderBall(*ball, *policy, *seed, dir, *scale);
      else RenderWindow(*window, *seed, dir, *scale);
    });
  }
  {
    auto seed = std::make_shared<std::uint64_t>(1);
    auto episodes = std::make_shared<int>(100);
    auto policy = std::make_shared<std::string>("hover");
    auto params = std::make_shared<scenarios::BallAvoidanceParams>();
    CLI::App* base = app.add_subcommand("baseline", "Reference policies of a scenario");
    base->require_subcommand(1);
    auto config = std::make_shared<std::string>();
    auto threads = std::make_shared<int>(2);
    CLI::App* cmd = base->add_subcommand(
        "ball", "Run the ball task with a reference policy on the throws of `eval ball --seed N`; prints JSON "
                "(success_rate, mean_return, score, hit_rate_threatening, stay_rate_harmless, oracle_return, "
                "blind_best_return, ...)");
    cmd->add_option("--policy", *policy, "hover, random, left, right, oracle, camera (camera-only heuristic) or blind-best")
        ->capture_default_str();
    cmd->add_option("--config", *config,
                    "Scenario overrides as JSON or @FILE: {\"scenario\": {\"ball\": {...}, \"episode\": {...}}} "
                    "(docs/scenarios.md: paper-easy); {\"camera_policy\": {...}}: the camera policy's settings");
    cmd->add_option("--threads", *threads, "Worker threads (the result does not depend on it)")->capture_default_str();
    cmd->add_option("--episodes", *episodes, "Number of throws")->capture_default_str();
    cmd->add_option("--seed", *seed, "Run seed (episode i uses a seed derived from it)")->capture_default_str();
    AddGroupFlags(cmd, *params);
    cmd->callback([=] { std::printf("%s\n", RunBaseline(*params, *policy, *episodes, *seed, *config, *threads).dump().c_str()); });
  }
  {
    auto seed = std::make_shared<std::uint64_t>(1);
    auto placements = std::make_shared<int>(1000);
    auto params = std::make_shared<scenarios::WindowCrossingParams>();
    CLI::App* per = app.add_subcommand("perceive", "Measure a scenario's perception");
    per->require_subcommand(1);
    CLI::App* cmd = per->add_subcommand(
        "window", "Window perception over random placements; prints JSON with accuracy "
                  "(perceived grid state = geometric one) and detected_rate");
    cmd->add_option("--placements", *placements, "Number of random placements")->capture_default_str();
    cmd->add_option("--seed", *seed, "Run seed")->capture_default_str();
    AddGroupFlags(cmd, *params);
    cmd->callback([=] { std::printf("%s\n", RunPerceive(*params, *placements, *seed).dump().c_str()); });
  }
}

}  // namespace spikefly::cli
