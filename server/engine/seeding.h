// Per-unit random streams: every episode or iteration draws from its own
// generator, seeded from the run seed and its index, never from a shared or
// global one, so results do not depend on scheduling or thread count.
#ifndef SPIKEFLY_SERVER_ENGINE_SEEDING_H_
#define SPIKEFLY_SERVER_ENGINE_SEEDING_H_

#include <cstdint>

namespace spikefly::engine {

// SplitMix64 finaliser: a well-mixed 64-bit value from any 64-bit input.
constexpr std::uint64_t Mix64(std::uint64_t x) {
  x += 0x9e3779b97f4a7c15ULL;
  x = (x ^ (x >> 30)) * 0xbf58476d1ce4e5b9ULL;
  x = (x ^ (x >> 27)) * 0x94d049bb133111ebULL;
  return x ^ (x >> 31);
}

// Seed of unit `index` of stream `stream` (e.g. training vs evaluation) of a run.
constexpr std::uint64_t SeedFor(std::uint64_t run_seed, std::uint64_t stream, std::uint64_t index) {
  return Mix64(Mix64(Mix64(run_seed) ^ stream) ^ index);
}

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_SEEDING_H_
