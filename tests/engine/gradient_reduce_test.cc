#include "server/engine/gradient_reduce.h"

#include <cstring>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace spikefly::engine {
namespace {

// A small gradient shaped like the spiking ball agent's, with random
// touched columns of block 0 and random values.
std::vector<AgentGradient> RandomGradients(int n, std::uint64_t seed) {
  snn::LifParams lif;
  snn::HiddenActorCriticParams p;
  p.n_hidden = 8;
  auto agent = MakeSpikingBallAgent(lif, p, 30);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> value(0.0, 1.0);
  std::vector<AgentGradient> gs;
  for (int e = 0; e < n; ++e) {
    AgentGradient g = agent->MakeGradient();
    for (std::size_t c = 0; c < g.touched.size(); ++c) {
      if (rng() % 3 != 0) continue;
      g.touched[c] = 1;
      for (Eigen::Index r = 0; r < g.blocks[0].rows(); ++r)
        g.blocks[0](r, static_cast<Eigen::Index>(c)) = static_cast<snn::Scalar>(value(rng));
    }
    for (std::size_t b = 1; b < g.blocks.size(); ++b)
      for (Eigen::Index i = 0; i < g.blocks[b].size(); ++i) g.blocks[b].data()[i] = static_cast<snn::Scalar>(value(rng));
    gs.push_back(std::move(g));
  }
  return gs;
}

bool SameBits(const AgentGradient& a, const AgentGradient& b) {
  if (a.touched != b.touched || a.blocks.size() != b.blocks.size()) return false;
  for (std::size_t k = 0; k < a.blocks.size(); ++k)
    if (std::memcmp(a.blocks[k].data(), b.blocks[k].data(), sizeof(snn::Scalar) * static_cast<std::size_t>(a.blocks[k].size())) != 0)
      return false;
  return true;
}

// The bytes one rank's share gathers: its records back to back.
std::string ShareBytes(const std::vector<AgentGradient>& gs, int begin, int end) {
  std::string out;
  for (int e = begin; e < end; ++e) out += EncodeGradient(gs[static_cast<std::size_t>(e)]);
  return out;
}

// Ranks simulated in one process: each "rank" reduces with the bytes of
// every rank's share, as MPI's allgather hands them over.
class SimulatedRanks final : public GatherReducer {
 public:
  SimulatedRanks(int rank, int size, const std::vector<std::string>* shares)
      : rank_(rank), size_(size), shares_(shares) {}
  int size() const override { return size_; }
  int rank() const override { return rank_; }
  std::vector<std::string> AllGather(std::vector<std::string> local) override { return local; }

 protected:
  std::vector<std::size_t> GatherSizes(std::size_t mine) override {
    EXPECT_EQ(mine, (*shares_)[static_cast<std::size_t>(rank_)].size());
    std::vector<std::size_t> sizes;
    for (const auto& s : *shares_) sizes.push_back(s.size());
    return sizes;
  }
  void GatherInPlace(char* all, std::span<const std::size_t> sizes) override {
    std::size_t at = 0;
    for (int r = 0; r < size_; ++r) {
      const std::string& s = (*shares_)[static_cast<std::size_t>(r)];
      EXPECT_EQ(sizes[static_cast<std::size_t>(r)], s.size());
      // This rank's own bytes must already be in place; the others arrive.
      if (r == rank_) {
        EXPECT_EQ(std::string(all + at, s.size()), s);
      } else {
        std::memcpy(all + at, s.data(), s.size());
      }
      at += s.size();
    }
  }

 private:
  int rank_, size_;
  const std::vector<std::string>* shares_;
};

TEST(GradientReduceTest, EncodingRoundTripsExactly) {
  const auto gs = RandomGradients(3, 7);
  AgentGradient back = gs[0];
  back.Clear();
  for (const AgentGradient& g : gs) {
    DecodeGradient(EncodeGradient(g), back);
    EXPECT_TRUE(SameBits(back, g));
  }
  EXPECT_THROW(DecodeGradient(EncodeGradient(gs[0]).substr(1), back), std::runtime_error);
}

TEST(GradientReduceTest, AnySplitOverRanksGivesTheOneProcessBits) {
  const int n = 11;
  const auto gs = RandomGradients(n, 3);
  std::vector<const AgentGradient*> all;
  for (const AgentGradient& g : gs) all.push_back(&g);
  AgentGradient expected = gs[0];
  LocalReducer local;
  local.Reduce(all, expected);
  // What an allreduce of per-rank partial sums gives differs in the last
  // bits: the order is what the reduce has to fix.
  AgentGradient first = gs[0], second = gs[0], partials = gs[0];
  local.Reduce(std::span(all).first(n / 2), first);
  local.Reduce(std::span(all).subspan(n / 2), second);
  const std::vector<const AgentGradient*> halves = {&first, &second};
  local.Reduce(halves, partials);
  EXPECT_FALSE(SameBits(partials, expected));
  for (int size : {1, 2, 3, 5, 11}) {
    std::vector<std::string> shares(static_cast<std::size_t>(size));
    for (int r = 0; r < size; ++r) {
      const Share s = SimulatedRanks(r, size, nullptr).ShareOf(n);
      shares[static_cast<std::size_t>(r)] = ShareBytes(gs, s.begin, s.end);
    }
    for (int r = 0; r < size; ++r) {
      SimulatedRanks ranks(r, size, &shares);
      const Share s = ranks.ShareOf(n);
      std::vector<const AgentGradient*> mine(all.begin() + s.begin, all.begin() + s.end);
      AgentGradient total = gs[0];
      // Twice: the second reduce reuses the buffer and the total of the first.
      for (int round = 1; round <= 2; ++round) {
        ranks.Reduce(mine, total);
        EXPECT_TRUE(SameBits(total, expected)) << size << " ranks, rank " << r << ", round " << round;
        EXPECT_EQ(ranks.stats().reduces, round);
      }
    }
  }
}

TEST(GradientReduceTest, SharesAreContiguousAndCoverTheBatch) {
  for (int size : {1, 2, 3, 7}) {
    int next = 0;
    for (int r = 0; r < size; ++r) {
      const Share s = SimulatedRanks(r, size, nullptr).ShareOf(16);
      EXPECT_EQ(s.begin, next);
      EXPECT_LE(s.size() - 16 / size, 1);
      next = s.end;
    }
    EXPECT_EQ(next, 16);
  }
}

}  // namespace
}  // namespace spikefly::engine
