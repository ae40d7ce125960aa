// The 5x5 gridworld of the paper's §4.1: four moves, moves off the map are
// not allowed, reward 1 on entering the destination, which ends the episode.
#ifndef SPIKEFLY_SCENARIOS_GRIDWORLD_H_
#define SPIKEFLY_SCENARIOS_GRIDWORLD_H_

#include <array>
#include <cstdint>
#include <type_traits>

namespace spikefly::scenarios {

struct GridworldParams {
  int rows = 5;              // map height
  int cols = 5;              // map width
  int dest_row = -1;         // destination row; -1 = drawn from the run seed
  int dest_col = -1;         // destination column; -1 = drawn from the run seed
  int start_row = -1;        // start row for the latency metric; -1 = farthest corner
  int start_col = -1;        // start column for the latency metric; -1 = farthest corner
  double goal_reward = 1.0;  // reward on entering the destination
  int max_steps = 100;       // an episode is truncated after this many moves
};

template <class Params, class Visitor>
  requires std::is_same_v<std::remove_const_t<Params>, GridworldParams>
void VisitFields(Params& p, Visitor&& v) {
  v("rows", p.rows, "map height");
  v("cols", p.cols, "map width");
  v("dest_row", p.dest_row, "destination row; -1 = drawn from the run seed");
  v("dest_col", p.dest_col, "destination column; -1 = drawn from the run seed");
  v("start_row", p.start_row, "start row of the latency metric; -1 = farthest corner");
  v("start_col", p.start_col, "start column of the latency metric; -1 = farthest corner");
  v("goal_reward", p.goal_reward, "reward on entering the destination");
  v("max_steps", p.max_steps, "an episode is truncated after this many moves");
}

// Throws std::invalid_argument "<field>: ..." (a destination or start off the map...).
void Validate(const GridworldParams& p);

// Moves, in the order of the actor's output neurons.
enum class Move : int { kUp = 0, kDown = 1, kLeft = 2, kRight = 3 };
inline constexpr int kNumMoves = 4;
// Unit direction of each move in (column, row-up) coordinates, for arrows.
inline constexpr std::array<std::array<int, 2>, kNumMoves> kMoveDirection{{{0, 1}, {0, -1}, {-1, 0}, {1, 0}}};

struct GridObservation {
  int state = 0;                                 // row * cols + col
  std::array<std::uint8_t, kNumMoves> allowed{};  // moves that stay on the map
};

struct GridStep {
  GridObservation observation;
  double reward = 0.0;
  bool terminated = false;  // entered the destination
  bool truncated = false;   // max_steps moves without reaching it
};

// The environment: Reset(start) -> observation, Step(move) -> result.
// Deterministic; the destination is fixed at construction.
class Gridworld {
 public:
  // dest_row/dest_col must be resolved (>= 0): see ResolveDestination.
  explicit Gridworld(const GridworldParams& p);

  const GridworldParams& params() const { return params_; }
  int n_states() const { return params_.rows * params_.cols; }
  int destination() const { return dest_; }
  int Row(int state) const { return state / params_.cols; }
  int Col(int state) const { return state % params_.cols; }
  int State(int row, int col) const { return row * params_.cols + col; }
  // Manhattan distance to the destination.
  int Distance(int state) const;
  std::array<std::uint8_t, kNumMoves> Allowed(int state) const;
  // Where `move` leads from `state` (the move must be allowed).
  int Next(int state, int move) const;

  // Places the agent on `state` (not the destination).
  GridObservation Reset(int state);
  // Applies a move; throws std::invalid_argument naming "action" for a
  // move that is not one of the four or leaves the map, or after the end.
  GridStep Step(int move);

 private:
  GridworldParams params_;
  int dest_ = 0;
  int state_ = 0;
  int steps_ = 0;
  bool done_ = true;
};

// A copy of p whose destination (and start) are resolved: a random
// destination from `seed` where -1, the start defaulting to the corner
// farthest from the destination.
GridworldParams ResolveDestination(const GridworldParams& p, std::uint64_t seed);

}  // namespace spikefly::scenarios

#endif  // SPIKEFLY_SCENARIOS_GRIDWORLD_H_
