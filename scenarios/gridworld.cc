#include "scenarios/gridworld.h"

#include <cmath>
#include <cstdlib>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>

#include "physics/param_checks.h"

namespace spikefly::scenarios {
namespace {

using physics::check::Reject;

void RequireCell(const char* field, int value, int size) {
  if (value < -1 || value >= size) {
    std::ostringstream why;
    why << "must be -1 or in [0, " << size - 1 << "]";
    Reject(field, value, why.str());
  }
}

}  // namespace

void Validate(const GridworldParams& p) {
  if (p.rows < 2 || p.rows > 64) Reject("rows", p.rows, "must be in [2, 64]");
  if (p.cols < 2 || p.cols > 64) Reject("cols", p.cols, "must be in [2, 64]");
  RequireCell("dest_row", p.dest_row, p.rows);
  RequireCell("dest_col", p.dest_col, p.cols);
  RequireCell("start_row", p.start_row, p.rows);
  RequireCell("start_col", p.start_col, p.cols);
  if ((p.dest_row < 0) != (p.dest_col < 0)) Reject("dest_col", p.dest_col, "set both dest_row and dest_col, or neither");
  if ((p.start_row < 0) != (p.start_col < 0)) Reject("start_col", p.start_col, "set both start_row and start_col, or neither");
  if (p.start_row >= 0 && p.start_row == p.dest_row && p.start_col == p.dest_col)
    Reject("start_row", p.start_row, "the start must not be the destination");
  if (!std::isfinite(p.goal_reward)) Reject("goal_reward", p.goal_reward, "must be finite");
  if (p.max_steps < 1) Reject("max_steps", p.max_steps, "must be >= 1");
}

GridworldParams ResolveDestination(const GridworldParams& p, std::uint64_t seed) {
  Validate(p);
  GridworldParams r = p;
  if (r.dest_row < 0) {
    std::mt19937_64 rng(seed ^ 0x6772696477726c64ULL);  // "gridwrld"
    std::uniform_int_distribution<int> cell(0, r.rows * r.cols - 1);
    const int d = cell(rng);
    r.dest_row = d / r.cols;
    r.dest_col = d % r.cols;
  }
  if (r.start_row < 0) {
    r.start_row = r.dest_row < r.rows / 2.0 ? r.rows - 1 : 0;
    r.start_col = r.dest_col < r.cols / 2.0 ? r.cols - 1 : 0;
  }
  Validate(r);
  return r;
}

Gridworld::Gridworld(const GridworldParams& p) : params_(p) {
  Validate(p);
  if (p.dest_row < 0) Reject("dest_row", p.dest_row, "must be resolved before use");
  dest_ = State(p.dest_row, p.dest_col);
}

int Gridworld::Distance(int state) const {
  return std::abs(Row(state) - params_.dest_row) + std::abs(Col(state) - params_.dest_col);
}

std::array<std::uint8_t, kNumMoves> Gridworld::Allowed(int state) const {
  const int r = Row(state), c = Col(state);
  return {static_cast<std::uint8_t>(r > 0), static_cast<std::uint8_t>(r + 1 < params_.rows),
          static_cast<std::uint8_t>(c > 0), static_cast<std::uint8_t>(c + 1 < params_.cols)};
}

int Gridworld::Next(int state, int move) const {
  switch (static_cast<Move>(move)) {
    case Move::kUp: return state - params_.cols;
    case Move::kDown: return state + params_.cols;
    case Move::kLeft: return state - 1;
    case Move::kRight: return state + 1;
  }
  return state;
}

GridObservation Gridworld::Reset(int state) {
  if (state < 0 || state >= n_states()) Reject("state", state, "is not on the map");
  if (state == dest_) Reject("state", state, "an episode cannot start at the destination");
  state_ = state;
  steps_ = 0;
  done_ = false;
  return {state_, Allowed(state_)};
}

GridStep Gridworld::Step(int move) {
  if (done_) throw std::invalid_argument("action: the episode has ended; call Reset first");
  if (move < 0 || move >= kNumMoves) Reject("action", move, "must be 0 (up), 1 (down), 2 (left) or 3 (right)");
  if (!Allowed(state_)[static_cast<std::size_t>(move)]) {
    std::ostringstream why;
    why << "leaves the map from row " << Row(state_) << ", column " << Col(state_);
    Reject("action", move, why.str());
  }
  state_ = Next(state_, move);
  ++steps_;
  GridStep r;
  r.observation = {state_, Allowed(state_)};
  r.terminated = state_ == dest_;
  r.reward = r.terminated ? params_.goal_reward : 0.0;
  r.truncated = !r.terminated && steps_ >= params_.max_steps;
  done_ = r.terminated || r.truncated;
  return r;
}

}  // namespace spikefly::scenarios
