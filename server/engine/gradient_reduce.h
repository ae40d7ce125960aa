// How a batch's per-episode gradients become one update. The learner only
// sees this interface: the local backend sums in episode order; a
// distributed backend (MPI: each rank reduces its own episodes, then an
// allreduce in rank order) drops in without touching the learner.
#ifndef SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_
#define SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_

#include <span>

#include "server/engine/ball_agents.h"

namespace spikefly::engine {

class GradientReducer {
 public:
  virtual ~GradientReducer() = default;
  // total = parts[0] + parts[1] + ... in this order (total cleared first),
  // so the result does not depend on which thread computed which part.
  virtual void Reduce(std::span<const AgentGradient* const> parts, AgentGradient& total) = 0;
};

// One process: a fixed-order sum.
class LocalReducer final : public GradientReducer {
 public:
  void Reduce(std::span<const AgentGradient* const> parts, AgentGradient& total) override {
    total.Clear();
    for (const AgentGradient* g : parts) total.Add(*g);
  }
};

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_GRADIENT_REDUCE_H_
