#include "scenarios/gridworld.h"

#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

namespace spikefly::scenarios {
namespace {

Gridworld Make(int dr, int dc) {
  GridworldParams p;
  p.dest_row = dr;
  p.dest_col = dc;
  return Gridworld(ResolveDestination(p, 0));
}

TEST(GridworldTest, MovesOffTheMapAreNotAllowed) {
  const Gridworld g = Make(2, 2);
  EXPECT_EQ(g.Allowed(g.State(0, 0)), (std::array<std::uint8_t, 4>{0, 1, 0, 1}));
  EXPECT_EQ(g.Allowed(g.State(4, 4)), (std::array<std::uint8_t, 4>{1, 0, 1, 0}));
  EXPECT_EQ(g.Allowed(g.State(1, 3)), (std::array<std::uint8_t, 4>{1, 1, 1, 1}));
}

TEST(GridworldTest, RewardOnlyOnEnteringTheDestination) {
  Gridworld g = Make(0, 1);
  g.Reset(g.State(1, 1));
  GridStep r = g.Step(static_cast<int>(Move::kLeft));
  EXPECT_FALSE(r.terminated);
  EXPECT_EQ(r.reward, 0.0);
  r = g.Step(static_cast<int>(Move::kUp));
  EXPECT_EQ(r.observation.state, g.State(0, 0));
  r = g.Step(static_cast<int>(Move::kRight));
  EXPECT_TRUE(r.terminated);
  EXPECT_EQ(r.reward, 1.0);
  EXPECT_THROW(g.Step(0), std::invalid_argument);  // the episode has ended
}

TEST(GridworldTest, InvalidActionsAreRejectedWithAClearError) {
  Gridworld g = Make(2, 2);
  g.Reset(g.State(0, 0));
  try {
    g.Step(static_cast<int>(Move::kUp));
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_EQ(std::string(e.what()).rfind("action: ", 0), 0u) << e.what();
    EXPECT_NE(std::string(e.what()).find("leaves the map"), std::string::npos);
  }
  EXPECT_THROW(g.Step(7), std::invalid_argument);
  EXPECT_THROW(g.Step(-1), std::invalid_argument);
  // The rejected moves changed nothing.
  EXPECT_EQ(g.Step(static_cast<int>(Move::kDown)).observation.state, g.State(1, 0));
  EXPECT_THROW(g.Reset(g.destination()), std::invalid_argument);
}

TEST(GridworldTest, TruncatedAfterMaxSteps) {
  GridworldParams p;
  p.dest_row = 4;
  p.dest_col = 4;
  p.max_steps = 3;
  Gridworld g(ResolveDestination(p, 0));
  g.Reset(0);
  g.Step(static_cast<int>(Move::kRight));
  g.Step(static_cast<int>(Move::kLeft));
  EXPECT_TRUE(g.Step(static_cast<int>(Move::kRight)).truncated);
}

TEST(GridworldTest, DestinationFromTheSeedAndStartAtTheFarthestCorner) {
  GridworldParams p;
  const GridworldParams a = ResolveDestination(p, 5), b = ResolveDestination(p, 5);
  EXPECT_EQ(a.dest_row, b.dest_row);
  EXPECT_EQ(a.dest_col, b.dest_col);
  int distinct = 0;
  for (std::uint64_t seed = 0; seed < 20; ++seed) {
    const GridworldParams r = ResolveDestination(p, seed);
    distinct += r.dest_row != a.dest_row || r.dest_col != a.dest_col;
    const Gridworld g(r);
    EXPECT_GE(g.Distance(g.State(r.start_row, r.start_col)), 4);
  }
  EXPECT_GT(distinct, 10);
  p.dest_row = 7;
  EXPECT_THROW(ResolveDestination(p, 0), std::invalid_argument);
}

}  // namespace
}  // namespace spikefly::scenarios
