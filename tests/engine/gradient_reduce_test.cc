#include "server/engine/gradient_reduce.h"

#include <algorithm>
#include <barrier>
#include <mutex>
#include <thread>
#include <cmath>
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

// Ranks simulated by threads of one process: the transport hands over
// bytes between them as MPI's all-to-all and allgather do (each call is a
// rendezvous of every rank).
class ThreadHub {
 public:
  explicit ThreadHub(int size)
      : size_(size), barrier_(size), to_each_(static_cast<std::size_t>(size)), send_(static_cast<std::size_t>(size)),
        mine_(static_cast<std::size_t>(size)), all_(static_cast<std::size_t>(size)) {}
  int size() const { return size_; }

  std::vector<std::size_t> ExchangeSizes(int me, std::span<const std::size_t> to_each) {
    EXPECT_EQ(to_each[static_cast<std::size_t>(me)], 0u);
    to_each_[static_cast<std::size_t>(me)].assign(to_each.begin(), to_each.end());
    barrier_.arrive_and_wait();
    std::vector<std::size_t> from;
    for (int r = 0; r < size_; ++r) from.push_back(to_each_[static_cast<std::size_t>(r)][static_cast<std::size_t>(me)]);
    barrier_.arrive_and_wait();
    return from;
  }
  void Exchange(int me, const char* send, char* recv, std::span<const std::size_t> from_each) {
    send_[static_cast<std::size_t>(me)] = send;
    barrier_.arrive_and_wait();
    for (int r = 0; r < size_; ++r) {
      // Rank r's bytes for me sit after its bytes for the ranks before me.
      const std::vector<std::size_t>& sizes = to_each_[static_cast<std::size_t>(r)];
      std::size_t offset = 0;
      for (int d = 0; d < me; ++d) offset += sizes[static_cast<std::size_t>(d)];
      EXPECT_EQ(sizes[static_cast<std::size_t>(me)], from_each[static_cast<std::size_t>(r)]);
      std::memcpy(recv, send_[static_cast<std::size_t>(r)] + offset, sizes[static_cast<std::size_t>(me)]);
      recv += sizes[static_cast<std::size_t>(me)];
    }
    barrier_.arrive_and_wait();
  }
  std::vector<std::size_t> GatherSizes(int me, std::size_t mine) {
    mine_[static_cast<std::size_t>(me)] = mine;
    barrier_.arrive_and_wait();
    std::vector<std::size_t> sizes = mine_;
    barrier_.arrive_and_wait();
    return sizes;
  }
  void GatherInPlace(int me, char* all, std::span<const std::size_t> sizes) {
    all_[static_cast<std::size_t>(me)] = all;
    barrier_.arrive_and_wait();
    std::size_t at = 0;
    for (int r = 0; r < size_; ++r) {
      if (r != me) std::memcpy(all + at, all_[static_cast<std::size_t>(r)] + at, sizes[static_cast<std::size_t>(r)]);
      at += sizes[static_cast<std::size_t>(r)];
    }
    barrier_.arrive_and_wait();
  }

 private:
  int size_;
  std::barrier<> barrier_;
  std::vector<std::vector<std::size_t>> to_each_;
  std::vector<const char*> send_;
  std::vector<std::size_t> mine_;
  std::vector<char*> all_;
};

class ThreadRanks final : public RankReducer {
 public:
  ThreadRanks(int rank, ThreadHub* hub, ReduceProtocol protocol = ReduceProtocol::kGather)
      : RankReducer(protocol), rank_(rank), hub_(hub) {}
  int size() const override { return hub_->size(); }
  int rank() const override { return rank_; }
  std::vector<std::string> AllGather(std::vector<std::string> local) override { return local; }

 protected:
  std::vector<std::size_t> ExchangeSizes(std::span<const std::size_t> to_each) override {
    return hub_->ExchangeSizes(rank_, to_each);
  }
  void Exchange(const char* send, std::span<const std::size_t>, char* recv,
                std::span<const std::size_t> from_each) override {
    hub_->Exchange(rank_, send, recv, from_each);
  }
  std::vector<std::size_t> GatherSizes(std::size_t mine) override { return hub_->GatherSizes(rank_, mine); }
  void GatherInPlace(char* all, std::span<const std::size_t> sizes) override { hub_->GatherInPlace(rank_, all, sizes); }

 private:
  int rank_;
  ThreadHub* hub_;
};

// Reduces `all` split over `size` thread ranks, `rounds` times each (the
// later rounds reuse the buffers and totals); fn(rank, round, total) checks.
template <class Check>
void ReduceOverThreadRanks(const std::vector<const AgentGradient*>& all, const AgentGradient& shape, int size,
                           int rounds, ReduceProtocol protocol, Check&& check) {
  ThreadHub hub(size);
  std::vector<std::thread> threads;
  std::vector<AgentGradient> totals(static_cast<std::size_t>(size), shape);
  for (int r = 0; r < size; ++r) {
    threads.emplace_back([&, r] {
      ThreadRanks ranks(r, &hub, protocol);
      const Share s = ranks.ShareOf(static_cast<int>(all.size()));
      const std::vector<const AgentGradient*> mine(all.begin() + s.begin, all.begin() + s.end);
      AgentGradient& total = totals[static_cast<std::size_t>(r)];
      for (int round = 1; round <= rounds; ++round) {
        ranks.Reduce(mine, total);
        EXPECT_EQ(ranks.stats().reduces, round);
        check(r, round, total);
      }
    });
  }
  for (std::thread& t : threads) t.join();
}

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
  for (const ReduceProtocol protocol : {ReduceProtocol::kGather, ReduceProtocol::kOwner}) {
    for (int size : {1, 2, 3, 5, 11}) {
      std::mutex mu;
      // Twice: the second reduce reuses the buffers and the total of the first.
      ReduceOverThreadRanks(all, gs[0], size, 2, protocol, [&](int rank, int round, const AgentGradient& total) {
        const bool same = SameBits(total, expected);
        std::lock_guard lock(mu);
        EXPECT_TRUE(same) << size << " ranks, rank " << rank << ", round " << round << ", protocol "
                          << static_cast<int>(protocol);
      });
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
  // Two and three thread ranks reducing the sparse gradients, and the dense ones, into totals of their form.
  std::mutex mu;
  for (const ReduceProtocol protocol : {ReduceProtocol::kGather, ReduceProtocol::kOwner}) {
    for (int size : {2, 3}) {
      ReduceOverThreadRanks(all_sparse, sparse[0], size, 1, protocol, [&](int rank, int, const AgentGradient& total) {
        const bool same = SameBits(total, total_dense);
        std::lock_guard lock(mu);
        EXPECT_TRUE(same) << size << " ranks, sparse, rank " << rank << ", protocol " << static_cast<int>(protocol);
      });
      ReduceOverThreadRanks(all_dense, dense[0], size, 1, protocol, [&](int rank, int, const AgentGradient& total) {
        const bool same = SameBits(total, total_dense) && !total.sparse();
        std::lock_guard lock(mu);
        EXPECT_TRUE(same) << size << " ranks, dense, rank " << rank << ", protocol " << static_cast<int>(protocol);
      });
    }
  }
  // Mixing the forms in one sum is a programming error.
  EXPECT_THROW(total_sparse.Add(dense[0]), std::logic_error);
}

TEST(GradientReduceTest, SharesAreContiguousAndCoverTheBatch) {
  for (int size : {1, 2, 3, 7}) {
    int next = 0;
    for (int r = 0; r < size; ++r) {
      ThreadHub hub(size);
      const Share s = ThreadRanks(r, &hub).ShareOf(16);
      EXPECT_EQ(s.begin, next);
      EXPECT_LE(s.size() - 16 / size, 1);
      next = s.end;
    }
    EXPECT_EQ(next, 16);
  }
}

TEST(GradientReduceTest, CostAssignmentsCoverBalanceAndAreTheSameOnEveryRank) {
  const auto assign = [](int size, const std::vector<double>& costs) {
    ThreadHub hub(size);
    std::vector<std::vector<int>> out;
    for (int r = 0; r < size; ++r) out.push_back(ThreadRanks(r, &hub).AssignByCost(costs));
    return out;
  };
  const auto loads = [](int size, const std::vector<double>& costs, const std::vector<int>& rank_of) {
    std::vector<double> l(static_cast<std::size_t>(size), 0.0);
    for (std::size_t e = 0; e < costs.size(); ++e) l[static_cast<std::size_t>(rank_of[e])] += costs[e];
    return l;
  };
  // Sixteen throws of 2.4-3.7 s: contiguous shares end up to one throw
  // apart; the assignment as close as their tenths allow (45.9 in all).
  const std::vector<double> costs = {3.7, 2.4, 2.9, 2.5, 3.1, 2.5, 2.4, 3.3, 2.5, 3.6, 2.6, 2.8, 3.0, 2.4, 3.5, 2.7};
  const std::vector<int> two = assign(2, costs)[0];
  EXPECT_EQ(two[0], 0) << "episode 0 (the raster's) stays on rank 0";
  const std::vector<double> l = loads(2, costs, two);
  EXPECT_LT(std::abs(l[0] - l[1]), 0.11) << l[0] << " vs " << l[1];
  const std::vector<double> skewed = {1, 9, 1, 1, 1, 1, 1, 1, 1, 1};
  const std::vector<int> sk = assign(2, skewed)[0];
  EXPECT_EQ(sk[1], 1) << "the long episode alone against the nine short ones";
  for (int e = 2; e < 10; ++e) EXPECT_EQ(sk[static_cast<std::size_t>(e)], 0);
  for (int size : {1, 2, 3, 4, 7, 12}) {
    for (const auto& c : {costs, skewed, std::vector<double>(16, 1.0), std::vector<double>(3, 0.0)}) {
      const std::vector<std::vector<int>> a = assign(size, c);
      ASSERT_EQ(a[0].size(), c.size());
      for (int r = 1; r < size; ++r) EXPECT_EQ(a[static_cast<std::size_t>(r)], a[0]) << size << " ranks, rank " << r;
      // Every unit on one rank, each rank's list in index order, together all of them.
      ThreadHub hub(size);
      std::size_t total = 0;
      for (int r = 0; r < size; ++r) {
        const std::vector<int> mine = ThreadRanks(r, &hub).MineOf(a[0]);
        EXPECT_TRUE(std::is_sorted(mine.begin(), mine.end()));
        for (const int e : mine) EXPECT_EQ(a[0][static_cast<std::size_t>(e)], r);
        total += mine.size();
      }
      EXPECT_EQ(total, c.size());
      // Equal costs: counts differing by at most one.
      if (c == std::vector<double>(16, 1.0)) {
        std::vector<int> count(static_cast<std::size_t>(size), 0);
        for (const int r : a[0]) ++count[static_cast<std::size_t>(r)];
        EXPECT_LE(*std::max_element(count.begin(), count.end()) - *std::min_element(count.begin(), count.end()), 1);
      }
    }
  }
  EXPECT_THROW(assign(2, {1.0, -1.0}), std::invalid_argument);
  // ShareOf's ranks as a list.
  for (int size : {1, 2, 3, 7}) {
    ThreadHub hub(size);
    const std::vector<int> rank_of = ThreadRanks(0, &hub).RanksOfShares(16);
    for (int r = 0; r < size; ++r) {
      const Share s = ThreadRanks(r, &hub).ShareOf(16);
      for (int e = s.begin; e < s.end; ++e) EXPECT_EQ(rank_of[static_cast<std::size_t>(e)], r);
    }
  }
}

// Episodes assigned to ranks out of order (any rank_of) reduce to the one
// process's bits with either protocol.
TEST(GradientReduceTest, AnyAssignmentOverRanksGivesTheOneProcessBits) {
  const int n = 12;
  auto gs = RandomGradients(n, 11);
  gs[4].Clear();  // an episode that touched no column: a record without index or columns
  std::vector<const AgentGradient*> all;
  for (const AgentGradient& g : gs) all.push_back(&g);
  AgentGradient expected = gs[0];
  LocalReducer().Reduce(all, expected);
  std::mt19937 rng(5);
  std::mutex mu;
  for (const ReduceProtocol protocol : {ReduceProtocol::kGather, ReduceProtocol::kOwner}) {
    for (int size : {2, 3, 5}) {
      std::vector<int> rank_of(static_cast<std::size_t>(n));
      for (int& r : rank_of) r = std::uniform_int_distribution<int>(0, size - 1)(rng);
      rank_of[0] = size - 1;  // rank 0 may have none of the first
      ThreadHub hub(size);
      std::vector<std::thread> threads;
      for (int r = 0; r < size; ++r) {
        threads.emplace_back([&, r] {
          ThreadRanks ranks(r, &hub, protocol);
          std::vector<const AgentGradient*> mine;
          for (const int e : ranks.MineOf(rank_of)) mine.push_back(all[static_cast<std::size_t>(e)]);
          AgentGradient total = gs[0];
          for (int round = 0; round < 2; ++round) {
            ranks.Reduce(mine, rank_of, total);
            const bool same = SameBits(total, expected);
            std::lock_guard lock(mu);
            EXPECT_TRUE(same) << size << " ranks, rank " << r << ", protocol " << static_cast<int>(protocol);
          }
        });
      }
      for (std::thread& t : threads) t.join();
    }
  }
}

}  // namespace
}  // namespace spikefly::engine
