// The environment contract shared by every scenario (EnvPool style):
//   Observation Reset(std::uint64_t seed);
//   StepResult<Observation, Info> Step(Action action);
// An environment owns one episode at a time; thread pools and batching live
// outside it.
#ifndef SPIKEFLY_SCENARIOS_STEP_RESULT_H_
#define SPIKEFLY_SCENARIOS_STEP_RESULT_H_

namespace spikefly::scenarios {

// What one Step returns. `terminated`: the episode reached a terminal state
// of the task (its value is 0); `truncated`: it was cut short (time limit,
// diverged simulation) and the last state is not terminal.
template <class Observation, class Info>
struct StepResult {
  Observation observation;
  double reward = 0.0;
  bool terminated = false;
  bool truncated = false;
  Info info;
};

}  // namespace spikefly::scenarios

#endif  // SPIKEFLY_SCENARIOS_STEP_RESULT_H_
