// Training schedules shared by the trainers: one definition of an anneal.
#ifndef SPIKEFLY_SERVER_ENGINE_SCHEDULE_H_
#define SPIKEFLY_SERVER_ENGINE_SCHEDULE_H_

#include <algorithm>
#include <cmath>

namespace spikefly::engine {

// A geometric anneal from `start` to `end` over `span` units (sweeps,
// episodes): after `done` units, start * (end / start)^min(1, done / span),
// so it reaches `end` at done = span and stays there. span <= 0 or
// start <= 0 means no anneal: `end` throughout.
inline double GeometricAnneal(double start, double end, double done, double span) {
  if (!(start > 0.0) || !(end > 0.0) || !(span > 0.0)) return end;
  const double progress = std::clamp(done / span, 0.0, 1.0);
  return start * std::pow(end / start, progress);
}

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_SCHEDULE_H_
