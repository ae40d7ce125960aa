// Episode records for the dashboard's replay: one greedy ball-avoidance
// episode played again with the current weights, kept as a compact JSON
// document (UAV and ball trajectories, every decision with the events that
// opened its window, and the spike rasters of a bounded number of them).
// The engine only makes the record; the run's storage keeps the files.
#ifndef SPIKEFLY_SERVER_ENGINE_EPISODE_RECORD_H_
#define SPIKEFLY_SERVER_ENGINE_EPISODE_RECORD_H_

#include <cstdint>

#include <nlohmann/json.hpp>

#include "scenarios/ball_avoidance.h"
#include "server/engine/ball_agents.h"

namespace spikefly::engine {

// How much of an episode a record keeps (bounds its size).
struct EpisodeRecordParams {
  double sample_ms = 20.0;  // trajectory sample period
  int max_rasters = 12;     // decisions whose spike raster is kept (spread over the episode; ~11 KB each)
  int max_events = 1500;    // events kept per decision's frame (the first ones, in pixel order)
};

// Plays one episode of `agent` without exploration (its greedy action; the
// action holds when no actor spikes) in a fresh environment with `params`
// from `seed`, and records it:
//   {"seed", "agent", "success", "hit", "return", "duration_ms",
//    "sample_ms", "t_ms": [..], "uav": [[x,y,z]..], "ball": [[x,y,z]..] (m, world frame),
//    "frame": {"width", "height"}, "actions": ["left", "right", "hover", "home"],
//    "decisions": [{"t_ms", "action", "decision_ms", "events": [pixel + 1 (ON) or -(pixel + 1) (OFF)],
//                   "raster": {...} (a spiking agent's, for at most max_rasters decisions)}]}
// Deterministic in (agent weights, params, seed).
// `input` is what the agent perceives (the trainer's BallInputParams);
// `camera` the tracker's settings when `input` has a tracker code.
nlohmann::json RecordBallEpisode(const BallAgent& agent, const scenarios::BallAvoidanceParams& params,
                                 const BallInputParams& input, std::uint64_t seed, const EpisodeRecordParams& record = {},
                                 const scenarios::BallCameraParams& camera = {});

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_EPISODE_RECORD_H_
