#include "server/engine/episode_record.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace spikefly::engine {
namespace {

// Millimetres are enough for a 2D view and keep the JSON short.
nlohmann::json Point(const Eigen::Vector3d& p) {
  auto mm = [](double v) { return std::round(v * 1000.0) / 1000.0; };
  return {mm(p.x()), mm(p.y()), mm(p.z())};
}

nlohmann::json SignedEvents(std::span<const physics::PixelEvent> events, int max_events) {
  nlohmann::json out = nlohmann::json::array();
  const std::size_t n = std::min<std::size_t>(events.size(), static_cast<std::size_t>(std::max(0, max_events)));
  for (std::size_t i = 0; i < n; ++i) out.push_back(events[i].polarity > 0 ? events[i].pixel + 1 : -(events[i].pixel + 1));
  return out;
}

}  // namespace

nlohmann::json RecordBallEpisode(const BallAgent& agent, const scenarios::BallAvoidanceParams& params,
                                 const BallInputParams& input, std::uint64_t seed, const EpisodeRecordParams& record,
                                 const scenarios::BallCameraParams& camera) {
  scenarios::BallAvoidance env(params);
  auto worker = agent.MakeWorker(1);
  BallInputEncoder encoder(input, params, camera);
  scenarios::BallObservation obs = env.Reset(seed);
  encoder.Reset();
  const double y0 = env.start_W().y();
  double y_now = env.info().uav.p_W.y() - y0, v_now = env.info().uav.v_W.y();
  encoder.PushFrame(obs.events, obs.frame_time_ms, y_now, v_now);
  std::vector<physics::PixelEvent> window_events(obs.events.begin(), obs.events.end());
  std::span<const physics::PixelEvent> events = obs.events;
  bool frame_ready = obs.frame_ready;
  int action = static_cast<int>(scenarios::BallAction::kHover);
  worker->Select(0);
  worker->Open(encoder.Encode(y_now, v_now));

  nlohmann::json t_ms = nlohmann::json::array(), uav = nlohmann::json::array(), ball = nlohmann::json::array();
  nlohmann::json decisions = nlohmann::json::array();
  std::vector<nlohmann::json> rasters;  // per decision (null when not kept)
  double next_sample = 0.0;
  auto sample = [&](double now) {
    t_ms.push_back(now);
    uav.push_back(Point(env.world().uav().p_W));
    ball.push_back(Point(env.world().has_ball() ? env.world().ball().p_W : env.world().uav().p_W));
    next_sample = now + record.sample_ms;
  };
  sample(obs.time_ms);
  scenarios::BallStep step;
  std::span<const std::int32_t> inputs = encoder.Encode(y_now, v_now);
  for (;;) {
    const double now = step.observation.time_ms;
    if (frame_ready && worker->decides_on_newest_frame()) inputs = encoder.Encode(y_now, v_now);
    if (worker->Tick(frame_ready, inputs)) {
      const int ms = worker->window_ms();
      const BallDecision& d = worker->Finish(false);
      if (d.greedy >= 0) action = d.greedy;
      decisions.push_back({{"t_ms", now}, {"action", action}, {"decision_ms", ms},
                           {"events", SignedEvents(window_events, record.max_events)}});
      rasters.push_back(agent.kind() == "snn" ? worker->Raster() : nlohmann::json());
      worker->Select(0);
      inputs = encoder.Encode(y_now, v_now);
      worker->Open(inputs);  // the next window opens on the newest frame
      window_events.assign(events.begin(), events.end());
    }
    step = env.Step(action);
    events = step.observation.events;
    frame_ready = step.observation.frame_ready;
    y_now = step.info.uav.p_W.y() - y0;
    v_now = step.info.uav.v_W.y();
    if (frame_ready) encoder.PushFrame(events, step.observation.frame_time_ms, y_now, v_now);
    if (step.observation.time_ms + 1e-9 >= next_sample) sample(step.observation.time_ms);
    if (step.terminated || step.truncated) break;
  }
  if (t_ms.back().get<double>() < step.observation.time_ms) sample(step.observation.time_ms);
  // Rasters of at most max_rasters decisions, evenly spread, first and last included.
  const std::size_t n = rasters.size();
  const std::size_t keep = std::min<std::size_t>(n, static_cast<std::size_t>(std::max(0, record.max_rasters)));
  std::vector<bool> kept(n, false);
  for (std::size_t k = 0; k < keep; ++k) kept[keep == 1 ? 0 : k * (n - 1) / (keep - 1)] = true;
  for (std::size_t i = 0; i < n; ++i) {
    if (!kept[i] || rasters[i].is_null()) continue;
    nlohmann::json& r = rasters[i];
    r.erase("event_pixels");  // the decision's events say it, with polarity
    decisions[i]["raster"] = std::move(r);
  }
  const auto& cam = params.camera;
  return {{"seed", seed},
          {"agent", agent.kind()},
          {"success", step.info.success},
          {"hit", step.info.hit},
          {"return", step.info.episode_return},
          {"duration_ms", step.observation.time_ms},
          {"sample_ms", record.sample_ms},
          {"t_ms", std::move(t_ms)},
          {"uav", std::move(uav)},
          {"ball", std::move(ball)},
          {"frame", {{"width", cam.width_px}, {"height", cam.height_px}}},
          {"actions", {"left", "right", "hover", "home"}},
          {"decisions", std::move(decisions)}};
}

}  // namespace spikefly::engine
