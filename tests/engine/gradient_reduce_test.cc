#include "server/engine/gradient_reduce.h"

#include <algorithm>
#include <cstring>
#include <random>
#include <vector>

#include <gtest/gtest.h>

namespace spikefly::engine {
namespace {

// A small gradient shaped like the spiking ball agent's (sparse form), with
// random touched columns of block 0, touched in random order, and random
// values.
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
    EXPECT_TRUE(g.sparse());
    std::vector<int> cols;
    for (int c = 0; c < g.input.cols(); ++c)
      if (rng() % 3 == 0) cols.push_back(c);
    std::shuffle(cols.begin(), cols.end(), rng);
    for (const int c : cols)
      for (Eigen::Index r = 0; r < g.input.rows(); ++r) g.input.col(c)(r) = static_cast<snn::Scalar>(value(rng));
    for (std::size_t b = 1; b < g.blocks.size(); ++b)
      for (Eigen::Index i = 0; i < g.blocks[b].size(); ++i) g.blocks[b].data()[i] = static_cast<snn::Scalar>(value(rng));
    gs.push_back(std::move(g));
  }
  return gs;
}

// The same gradients in the dense form (block 0 a matrix, touched marks).
std::vector<AgentGradient> Densified(const std::vector<AgentGradient>& gs) {
  std::vector<AgentGradient> out;
  for (const AgentGradient& g : gs) {
    AgentGradient d;
    d.blocks = g.blocks;
    d.blocks[0] = g.input.ToDense();
    d.touched.assign(static_cast<std::size_t>(g.input.cols()), 0);
    for (const std::int32_t c : g.input.touched()) d.touched[static_cast<std::size_t>(c)] = 1;
    out.push_back(std::move(d));
  }
  return out;
}

bool SameMatrixBits(const snn::Weights& a, const snn::Weights& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         std::memcmp(a.data(), b.data(), sizeof(snn::Scalar) * static_cast<std::size_t>(a.size())) == 0;
}

// Equal bits and equal touched columns, whatever the forms.
bool SameBits(const AgentGradient& a, const AgentGradient& b) {
  const auto dense = [](const AgentGradient& g) { return g.sparse() ? g.input.ToDense() : g.blocks[0]; };
  const auto marks = [](const AgentGradient& g) {
    if (!g.sparse()) return g.touched;
    std::vector<std::uint8_t> t(static_cast<std::size_t>(g.input.cols()), 0);
    for (const std::int32_t c : g.input.touched()) t[static_cast<std::size_t>(c)] = 1;
    return t;
  };
  if (marks(a) != marks(b) || a.blocks.size() != b.blocks.size() || !SameMatrixBits(dense(a), dense(b))) return false;
  for (std::size_t k = 1; k < a.blocks.size(); ++k)
    if (!SameMatrixBits(a.blocks[k], b.blocks[k])) return false;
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

// The sparse form sums, encodes and reduces to the bits of the dense form
// (which stores block 0 whole), in any split over ranks; a dense sum of
// whole matrices (untouched columns adding exact zeros) agrees too.
TEST(GradientReduceTest, SparseAndDenseFormsGiveTheSameBits) {
  const int n = 9;
  const auto sparse = RandomGradients(n, 5);
  const auto dense = Densified(sparse);
  std::vector<const AgentGradient*> all_sparse, all_dense;
  for (int e = 0; e < n; ++e) {
    all_sparse.push_back(&sparse[static_cast<std::size_t>(e)]);
    all_dense.push_back(&dense[static_cast<std::size_t>(e)]);
    EXPECT_TRUE(SameBits(sparse[static_cast<std::size_t>(e)], dense[static_cast<std::size_t>(e)]));
    // The records are the same bytes but for the order of the columns.
    EXPECT_EQ(EncodedSize(sparse[static_cast<std::size_t>(e)]), EncodedSize(dense[static_cast<std::size_t>(e)]));
  }
  AgentGradient total_sparse = sparse[0], total_dense = dense[0];
  LocalReducer local;
  local.Reduce(all_sparse, total_sparse);
  local.Reduce(all_dense, total_dense);
  EXPECT_TRUE(SameBits(total_sparse, total_dense));
  EXPECT_NEAR(total_sparse.SquaredNorm(), total_dense.SquaredNorm(), 1e-5 * total_dense.SquaredNorm());
  snn::Weights whole = snn::Weights::Zero(dense[0].blocks[0].rows(), dense[0].blocks[0].cols());
  for (const AgentGradient& g : dense) whole += g.blocks[0];
  EXPECT_TRUE(SameMatrixBits(whole, total_sparse.input.ToDense()));
  // A dense record decodes into a sparse total and back.
  AgentGradient back = sparse[0];
  DecodeGradient(EncodeGradient(dense[3]), back);
  EXPECT_TRUE(SameBits(back, dense[3]));
  AgentGradient back_dense = dense[0];
  DecodeGradient(EncodeGradient(sparse[4]), back_dense);
  EXPECT_TRUE(SameBits(back_dense, sparse[4]));
  // Two simulated ranks reducing the sparse records into sparse totals.
  std::vector<std::string> shares(2);
  for (int r = 0; r < 2; ++r) {
    const Share s = SimulatedRanks(r, 2, nullptr).ShareOf(n);
    shares[static_cast<std::size_t>(r)] = ShareBytes(sparse, s.begin, s.end);
  }
  for (int r = 0; r < 2; ++r) {
    SimulatedRanks ranks(r, 2, &shares);
    const Share s = ranks.ShareOf(n);
    std::vector<const AgentGradient*> mine(all_sparse.begin() + s.begin, all_sparse.begin() + s.end);
    AgentGradient total = sparse[0];
    ranks.Reduce(mine, total);
    EXPECT_TRUE(SameBits(total, total_dense)) << "rank " << r;
  }
  // Mixing the forms in one sum is a programming error.
  EXPECT_THROW(total_sparse.Add(dense[0]), std::logic_error);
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
