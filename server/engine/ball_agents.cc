#include "server/engine/ball_agents.h"

#include <algorithm>
#include <cmath>
#include <span>
#include <sstream>
#include <stdexcept>
#include <utility>

#include "scenarios/ball_avoidance.h"
#include "server/engine/config_json.h"
#include "server/engine/weights_json.h"
#include "snn/param_checks.h"

namespace spikefly::engine {
namespace {

using snn::Scalar;
using snn::Weights;

using snn::check::NonNegative;
using snn::check::Reject;

Tensor ToTensor(const std::string& name, const Weights& m) {
  Tensor t{name, {m.rows(), m.cols()}, {}};
  t.data.reserve(static_cast<std::size_t>(m.size()));
  for (Eigen::Index r = 0; r < m.rows(); ++r)
    for (Eigen::Index c = 0; c < m.cols(); ++c) t.data.push_back(static_cast<float>(m(r, c)));
  return t;
}

Weights FromTensor(const WeightsExport& w, const std::string& name, Eigen::Index rows, Eigen::Index cols) {
  const Tensor& t = FindTensor(w, name);
  if (t.shape.size() != 2 || t.shape[0] != rows || t.shape[1] != cols) {
    std::ostringstream msg;
    msg << "tensors." << name << ".shape: expected [" << rows << ", " << cols << "]";
    throw std::invalid_argument(msg.str());
  }
  Weights m(rows, cols);
  for (Eigen::Index r = 0; r < rows; ++r)
    for (Eigen::Index c = 0; c < cols; ++c) m(r, c) = t.data[static_cast<std::size_t>(r * cols + c)];
  if (!m.allFinite()) throw std::invalid_argument("tensors." + name + ".data: every weight must be finite");
  return m;
}

// ---------------------------------------------------------------- spiking

// The actor outputs' actions (the first n of the scenario's), then the critic.
nlohmann::json OutputNames(int n_actions) {
  nlohmann::json names = nlohmann::json::array();
  for (int a = 0; a < n_actions; ++a) names.push_back(scenarios::BallActionName(static_cast<scenarios::BallAction>(a)));
  names.push_back("critic");
  return names;
}

class SpikingAgent;

// The imitation step of a learning window (BallAgentWorker::Imitate):
// snn::HiddenActorCritic::AccumulateImitation (the cross-entropy step on
// softmax(-t / T) through the exact first-spike-time gradient, the critic's
// TD term, the silent label's push and the recruit pushes).
void SpikingImitate(const snn::HiddenActorCritic& ac, snn::HiddenWindow& w, const snn::HiddenDecision& d, int label,
                    double weight, double temperature_ms, double critic_delta, snn::SparseColumns& g0, Weights& g1) {
  ac.AccumulateImitation(w, d, label, weight, temperature_ms, critic_delta, g0, g1);
}

class SpikingWorker final : public BallAgentWorker {
 public:
  SpikingWorker(const snn::HiddenActorCritic& ac, int slots)
      : ac_(ac), slots_(static_cast<std::size_t>(slots)), dec_(slots_.size()), out_(slots_.size()),
        greedy_(ac.MakeDecisionWindow()) {
    for (auto& s : slots_) s = ac.MakeWindow();
    for (auto& d : dec_) d = ac.MakeDecision();
    for (auto& d : out_) d.policy.assign(static_cast<std::size_t>(ac.params().n_actions), 0.0);
    window_ = &slots_.front();
  }
  int slots() const override { return static_cast<int>(slots_.size()); }
  void Select(int slot) override { cur_ = static_cast<std::size_t>(slot); }
  void SetLearning(bool learning) override { learning_ = learning; }
  // Greedy windows (not learning) are solved for the actor head alone, in
  // one window shared by the slots: nothing of them is kept for an update.
  void Open(std::span<const std::int32_t> inputs) override {
    window_ = learning_ ? &slots_[cur_] : &greedy_;
    ac_.Begin(*window_, inputs);
    ticks_ = 0;
  }
  // The window's inputs are fixed when it opens, so the first tick solves it
  // to the decision; the ticks then count the simulated milliseconds to it.
  bool Tick(bool, std::span<const std::int32_t>) override {
    snn::HiddenWindow& w = *window_;
    if (ticks_++ == 0) ac_.Decide(w);
    return ticks_ > w.net.step;
  }
  const BallDecision& Finish(bool learning) override {
    snn::HiddenWindow& w = *window_;
    if (learning) ac_.Finish(w);
    ac_.Readout(w, dec_[cur_]);
    BallDecision& d = out_[cur_];
    d.greedy = dec_[cur_].action;
    d.value = dec_[cur_].value;
    d.policy = dec_[cur_].policy;
    d.hidden_active = dec_[cur_].hidden_fired;
    return d;
  }
  void Learn(int slot, int action, double delta, AgentGradient& g) override {
    const auto k = static_cast<std::size_t>(slot);
    ac_.AccumulateUpdate(slots_[k], dec_[k], action, delta, g.input, g.blocks[1]);
  }
  void Imitate(int slot, int label, double weight, double temperature_ms, double critic_delta,
               AgentGradient& g) override {
    const auto k = static_cast<std::size_t>(slot);
    SpikingImitate(ac_, slots_[k], dec_[k], label, weight, temperature_ms, critic_delta, g.input, g.blocks[1]);
  }
  int window_ms() const override { return ticks_; }
  bool decides_on_newest_frame() const override { return false; }
  nlohmann::json Raster() const override {
    ac_.CompleteWindow(*window_);  // a greedy window holds its decision only
    const snn::NetworkState& s = window_->net;
    const int h = ac_.params().n_hidden;
    nlohmann::json spikes = nlohmann::json::array();
    for (const snn::Spike& sp : s.input.spikes) spikes.push_back({0, sp.neuron, sp.time_ms});
    for (const snn::Spike& sp : s.layers[0].spikes) spikes.push_back({1, sp.neuron, sp.time_ms});
    for (const snn::Spike& sp : s.layers[1].spikes) spikes.push_back({2, sp.neuron, sp.time_ms});
    nlohmann::json pixels = window_->pixels;
    return {{"layers", {"input", "hidden", "output"}},
            {"layer_sizes", {ac_.n_inputs(), 2 * h, ac_.params().n_actions + 1}},
            {"hidden_heads", {{"actor", {0, h}}, {"critic", {h, 2 * h}}}},
            {"outputs", OutputNames(ac_.params().n_actions)},
            {"window_ms", ac_.model().params().window_ms},
            {"event_pixels", pixels},
            {"spikes", spikes}};
  }

 private:
  const snn::HiddenActorCritic& ac_;
  std::vector<snn::HiddenWindow> slots_;
  std::vector<snn::HiddenDecision> dec_;
  std::vector<BallDecision> out_;
  snn::HiddenWindow greedy_;              // the decision window of greedy decisions
  snn::HiddenWindow* window_ = nullptr;   // the open window: a slot's or greedy_
  bool learning_ = true;
  std::size_t cur_ = 0;
  int ticks_ = 0;  // ticks of the current window
};

class SpikingAgent final : public BallAgent {
 public:
  SpikingAgent(const snn::LifParams& lif, const snn::HiddenActorCriticParams& p, int n_pixels)
      : ac_(lif, p, n_pixels) {}
  std::string kind() const override { return "snn"; }
  void InitWeights(std::mt19937_64& rng) override { ac_.InitWeights(rng); }
  std::unique_ptr<BallAgentWorker> MakeWorker(int slots) const override {
    return std::make_unique<SpikingWorker>(ac_, slots);
  }
  AgentGradient MakeGradient() const override { return MakeSparseGradient(ac_.network().layers); }
  // Only the touched input columns can be nonzero: the others are left alone.
  void Apply(const AgentGradient& g, double scale) override { ac_.ApplyUpdate(g.input, g.blocks[1], scale); }
  double max_grad_norm() const override { return ac_.params().max_grad_norm; }
  void SetTemperature(double t) override { ac_.SetTemperature(t); }
  std::vector<Tensor> Tensors() const override {
    return {ToTensor("layer0.weight", ac_.network().layers[0]), ToTensor("layer1.weight", ac_.network().layers[1])};
  }
  void LoadTensors(const WeightsExport& w) override {
    const auto& l = ac_.network().layers;
    ac_.SetWeights({FromTensor(w, "layer0.weight", l[0].rows(), l[0].cols()),
                    FromTensor(w, "layer1.weight", l[1].rows(), l[1].cols())});
  }
  nlohmann::json Describe() const override {
    const auto& l = ac_.network().layers;
    const auto& p = ac_.params();
    return {{"layers",
             {{{"name", "layer0.weight"},
               {"shape", {l[0].rows(), l[0].cols()}},
               {"inputs", "one DC-driven neuron per pixel (row * width + col), then the bias neuron"},
               {"outputs", "hidden: rows [0, n_hidden) actor head, [n_hidden, 2 n_hidden) critic head"}},
              {{"name", "layer1.weight"},
               {"shape", {l[1].rows(), l[1].cols()}},
               {"inputs", "hidden neurons"},
               {"outputs", "left, right, hover[, home] (read actor hidden only), critic (reads critic hidden only)"}}}},
            {"decoding",
             {{"action", "the first actor neuron to spike; decision time = its grid time"},
              {"policy", "softmax of -t_a / policy_temperature_ms over the actors that fired"},
              {"value", "value_min + (value_max - value_min) * min(1, exp(-(t - value_one_ms)/tau_v_ms))"},
              {"policy_temperature_ms", ac_.temperature_ms()},
              {"value_min", p.value_min},
              {"value_max", p.value_max},
              {"value_one_ms", p.value_one_ms}}}};
  }

 private:
  snn::HiddenActorCritic ac_;
};

// ---------------------------------------------------------------- conventional

class MlpAgent;

// Parameter blocks: W1 (2H x n_pix), b1 (2H x 1), W2 (4 x 2H), b2 (4 x 1).
// Rows [0, H) of W1 are the actor's hidden units, [H, 2H) the critic's;
// W2's actor rows read only the actor's units, its critic row the critic's.
class MlpWorker final : public BallAgentWorker {
 public:
  MlpWorker(const MlpAgent& agent, int slots);
  int slots() const override { return static_cast<int>(slots_.size()); }
  void Select(int slot) override { cur_ = static_cast<std::size_t>(slot); }
  void SetLearning(bool learning) override { learning_ = learning; }
  void Open(std::span<const std::int32_t>) override { ms_ = 0; }
  bool Tick(bool frame_ready, std::span<const std::int32_t> inputs) override;
  const BallDecision& Finish(bool) override { return slots_[cur_].d; }
  void Learn(int slot, int action, double delta, AgentGradient& g) override {
    LearnWith(slot, action, delta, agent_params_beta(), agent_params_entropy(), delta, g);
  }
  void Imitate(int slot, int label, double weight, double, double critic_delta, AgentGradient& g) override {
    LearnWith(slot, label, weight, 1.0, 0.0, critic_delta, g);
  }
  int window_ms() const override { return ms_; }
  bool decides_on_newest_frame() const override { return true; }
  nlohmann::json Raster() const override;

 private:
  double agent_params_beta() const;
  double agent_params_entropy() const;
  // Output gradients rate * (actor_delta (1[b = action] - pi_b) + entropy_bonus dH/dz_b)
  // for the actor, alpha * critic_delta for the critic, back through tanh.
  void LearnWith(int slot, int action, double actor_delta, double rate, double entropy_bonus, double critic_delta,
                 AgentGradient& g);
  struct Slot {
    std::vector<std::int32_t> active;
    Eigen::VectorXf h;  // (2H) hidden activations
    BallDecision d;
  };
  const MlpAgent& agent_;
  std::vector<Slot> slots_;
  Eigen::VectorXf x_, z_, g_h_;
  bool learning_ = true;
  std::size_t cur_ = 0;
  int ms_ = 0;
};

class MlpAgent final : public BallAgent {
 public:
  MlpAgent(const MlpParams& p, int n_pixels) : p_(p), n_pixels_(n_pixels) {
    Validate(p);
    if (n_pixels < 1) Reject("n_pixels", n_pixels, "must be >= 1");
    const int h2 = 2 * p.n_hidden;
    blocks_ = {Weights::Zero(h2, n_pixels), Weights::Zero(h2, 1), Weights::Zero(4, h2), Weights::Zero(4, 1)};
  }
  std::string kind() const override { return "ann"; }
  void InitWeights(std::mt19937_64& rng) override {
    std::normal_distribution<double> in(0.0, p_.init_in_std), out(0.0, p_.init_out_std);
    for (Eigen::Index r = 0; r < blocks_[0].rows(); ++r)
      for (Eigen::Index c = 0; c < blocks_[0].cols(); ++c) blocks_[0](r, c) = static_cast<Scalar>(in(rng));
    for (Eigen::Index r = 0; r < blocks_[2].rows(); ++r)
      for (Eigen::Index c = 0; c < blocks_[2].cols(); ++c) blocks_[2](r, c) = static_cast<Scalar>(out(rng));
    Constrain();
  }
  std::unique_ptr<BallAgentWorker> MakeWorker(int slots) const override {
    return std::make_unique<MlpWorker>(*this, slots);
  }
  AgentGradient MakeGradient() const override { return MakeSparseGradient(blocks_); }
  void Apply(const AgentGradient& g, double scale) override {
    const auto s = static_cast<Scalar>(scale);
    // Block 0: only the touched input columns can be nonzero.
    for (int k = 0; k < g.input.n_touched(); ++k)
      blocks_[0].col(g.input.touched()[static_cast<std::size_t>(k)]) += s * g.input.stored(k);
    for (std::size_t b = 1; b < blocks_.size(); ++b) blocks_[b] += s * g.blocks[b];
    Constrain();
  }
  double max_grad_norm() const override { return p_.max_grad_norm; }
  std::vector<Tensor> Tensors() const override {
    return {ToTensor("hidden.weight", blocks_[0]), ToTensor("hidden.bias", blocks_[1]),
            ToTensor("output.weight", blocks_[2]), ToTensor("output.bias", blocks_[3])};
  }
  void LoadTensors(const WeightsExport& w) override {
    const char* names[4] = {"hidden.weight", "hidden.bias", "output.weight", "output.bias"};
    std::vector<Weights> next;
    for (int b = 0; b < 4; ++b) next.push_back(FromTensor(w, names[b], blocks_[b].rows(), blocks_[b].cols()));
    blocks_ = std::move(next);
    Constrain();
  }
  nlohmann::json Describe() const override {
    return {{"layers",
             {{{"name", "hidden.weight"}, {"shape", {blocks_[0].rows(), blocks_[0].cols()}},
               {"inputs", "1 for a pixel with an event in the newest frame, else 0"},
               {"outputs", "tanh units: rows [0, n_hidden) actor, [n_hidden, 2 n_hidden) critic"}},
              {{"name", "output.weight"}, {"shape", {blocks_[2].rows(), blocks_[2].cols()}},
               {"outputs", "logits left, right, hover (actor units only), value (critic units only)"}}}},
            {"decoding", {{"policy", "softmax of the logits"}, {"value", "linear output"},
                          {"decision", "one forward pass per camera frame"}}}};
  }
  const MlpParams& params() const { return p_; }
  const std::vector<Weights>& blocks() const { return blocks_; }
  int n_pixels() const { return n_pixels_; }

 private:
  void Constrain() {
    const int h = p_.n_hidden;
    blocks_[2].topRightCorner(3, h).setZero();
    blocks_[2].bottomLeftCorner(1, h).setZero();
  }
  MlpParams p_;
  int n_pixels_;
  std::vector<Weights> blocks_;
};

MlpWorker::MlpWorker(const MlpAgent& agent, int slots) : agent_(agent), slots_(static_cast<std::size_t>(slots)) {
  const int h2 = 2 * agent.params().n_hidden;
  for (Slot& s : slots_) {
    s.active.reserve(static_cast<std::size_t>(agent.n_pixels()));
    s.h = Eigen::VectorXf::Zero(h2);
    s.d.policy.assign(3, 1.0 / 3.0);
  }
  x_ = Eigen::VectorXf::Zero(agent.n_pixels());
  z_ = Eigen::VectorXf::Zero(h2);
  g_h_ = Eigen::VectorXf::Zero(h2);
}

bool MlpWorker::Tick(bool frame_ready, std::span<const std::int32_t> inputs) {
  ++ms_;
  if (!frame_ready) return false;
  const auto& w = agent_.blocks();
  const int h = agent_.params().n_hidden;
  Slot& s = slots_[cur_];
  s.active.clear();
  s.active.assign(inputs.begin(), inputs.end());
  // Greedy (not learning): the actor's units only, computed as in the full
  // pass (same expressions on the same rows), so the same action.
  const int rows = learning_ ? 2 * h : h;
  if (agent_.params().sparse_input) {
    z_.head(rows) = w[1].col(0).head(rows);
    for (const std::int32_t j : s.active) z_.head(rows) += w[0].col(j).head(rows);
  } else {
    for (const std::int32_t j : s.active) x_[j] = 1.0f;
    z_.head(rows).noalias() = w[0].topRows(rows) * x_;
    z_.head(rows) += w[1].col(0).head(rows);
    for (const std::int32_t j : s.active) x_[j] = 0.0f;
  }
  s.h.head(h) = z_.head(h).array().tanh().matrix();
  if (learning_) s.h.tail(h) = z_.tail(h).array().tanh().matrix();
  float logits[3];
  for (int a = 0; a < 3; ++a) logits[a] = w[2].row(a).head(h).dot(s.h.head(h)) + w[3](a, 0);
  s.d.value = learning_ ? static_cast<double>(w[2].row(3).tail(h).dot(s.h.tail(h)) + w[3](3, 0)) : 0.0;
  const float m = std::max({logits[0], logits[1], logits[2]});
  double total = 0.0;
  for (int a = 0; a < 3; ++a)
    total += (s.d.policy[static_cast<std::size_t>(a)] = static_cast<double>(std::exp(logits[a] - m)));
  for (double& p : s.d.policy) p /= total;
  s.d.greedy = static_cast<int>(std::max_element(s.d.policy.begin(), s.d.policy.end()) - s.d.policy.begin());
  s.d.hidden_active = static_cast<int>((s.h.head(rows).array().abs() > 0.5f).count());
  return true;
}

double MlpWorker::agent_params_beta() const { return agent_.params().beta; }
double MlpWorker::agent_params_entropy() const { return agent_.params().entropy_bonus; }

void MlpWorker::LearnWith(int slot, int action, double actor_delta, double rate, double entropy_bonus,
                          double critic_delta, AgentGradient& g) {
  const Slot& s = slots_[static_cast<std::size_t>(slot)];
  const MlpParams& p = agent_.params();
  const auto& w = agent_.blocks();
  const int h = p.n_hidden;
  // Output gradients of alpha delta V + beta (delta log pi(a) + entropy_bonus H).
  double entropy = 0.0;
  for (const double pb : s.d.policy)
    if (pb > 0.0) entropy -= pb * std::log(pb);
  float g_out[4];
  for (int b = 0; b < 3; ++b) {
    const double pb = s.d.policy[static_cast<std::size_t>(b)];
    double gb = actor_delta * ((b == action ? 1.0 : 0.0) - pb);
    if (pb > 0.0) gb += entropy_bonus * (-pb * (std::log(pb) + entropy));
    g_out[b] = static_cast<float>(rate * gb);
  }
  g_out[3] = static_cast<float>(p.alpha * critic_delta);
  g_h_.setZero();
  for (int b = 0; b < 3; ++b) {
    g.blocks[2].row(b).head(h) += g_out[b] * s.h.head(h).transpose();
    g_h_.head(h) += g_out[b] * w[2].row(b).head(h).transpose();
    g.blocks[3](b, 0) += g_out[b];
  }
  g.blocks[2].row(3).tail(h) += g_out[3] * s.h.tail(h).transpose();
  g_h_.tail(h) += g_out[3] * w[2].row(3).tail(h).transpose();
  g.blocks[3](3, 0) += g_out[3];
  // Through tanh; the input is 0/1, so only event columns get a gradient.
  g_h_.array() *= 1.0f - s.h.array().square();
  g.blocks[1].col(0) += g_h_;
  for (const std::int32_t j : s.active) g.input.col(j) += g_h_;
}

nlohmann::json MlpWorker::Raster() const {
  const Slot& s = slots_[cur_];
  std::vector<float> h(s.h.data(), s.h.data() + s.h.size());
  return {{"layers", {"input", "hidden"}}, {"event_pixels", s.active}, {"hidden_activation", h},
          {"policy", s.d.policy}, {"value", s.d.value}};
}

}  // namespace

void Validate(const MlpParams& p) {
  if (p.n_hidden < 1 || p.n_hidden > 100000) Reject("n_hidden", p.n_hidden, "must be in [1, 100000]");
  NonNegative("alpha", p.alpha);
  NonNegative("beta", p.beta);
  NonNegative("init_in_std", p.init_in_std);
  NonNegative("init_out_std", p.init_out_std);
  NonNegative("entropy_bonus", p.entropy_bonus);
  if (p.sparse_input != 0 && p.sparse_input != 1) Reject("sparse_input", p.sparse_input, "must be 0 or 1");
  NonNegative("max_grad_norm", p.max_grad_norm);
}

void Validate(const BallInputParams& p) {
  if (p.frames < 1 || p.frames > 16) Reject("frames", p.frames, "must be in [1, 16]");
  if (p.polarity != 0 && p.polarity != 1) Reject("polarity", p.polarity, "must be 0 or 1");
  if (p.pool_px < 1 || p.pool_px > 64) Reject("pool_px", p.pool_px, "must be in [1, 64]");
  if (p.odometry_bins < 0 || p.odometry_bins > 1000) Reject("odometry_bins", p.odometry_bins, "must be in [0, 1000]");
  snn::check::Positive("odometry_range_m", p.odometry_range_m);
  NonNegative("odometry_speed_mps", p.odometry_speed_mps);
  if (p.clock_bins < 0 || p.clock_bins > 1000) Reject("clock_bins", p.clock_bins, "must be in [0, 1000]");
  if (p.clock_bin_frames < 1 || p.clock_bin_frames > 1000)
    Reject("clock_bin_frames", p.clock_bin_frames, "must be in [1, 1000]");
  if (p.pixels != 0 && p.pixels != 1) Reject("pixels", p.pixels, "must be 0 or 1");
  const std::pair<const char*, int> bins[] = {
      {"stats_x_bins", p.stats_x_bins},          {"stats_y_bins", p.stats_y_bins},
      {"stats_extent_bins", p.stats_extent_bins}, {"stats_count_bins", p.stats_count_bins},
      {"stats_shift_x_bins", p.stats_shift_x_bins}, {"stats_shift_y_bins", p.stats_shift_y_bins},
      {"stats_growth_bins", p.stats_growth_bins}};
  // Each bin count in [0, 1000]; whether any group is on.
  const auto any_bins = [](std::span<const std::pair<const char*, int>> group) {
    bool on = false;
    for (const auto& [name, n] : group) {
      if (n < 0 || n > 1000) Reject(name, n, "must be in [0, 1000]");
      on = on || n > 0;
    }
    return on;
  };
  const bool stats = any_bins(bins);
  if (!std::isfinite(p.stats_extent_max_px) || p.stats_extent_max_px <= 1.0)
    Reject("stats_extent_max_px", p.stats_extent_max_px, "must be a finite number > 1");
  if (!std::isfinite(p.stats_count_max) || p.stats_count_max <= 1.0)
    Reject("stats_count_max", p.stats_count_max, "must be a finite number > 1");
  snn::check::Positive("stats_shift_range_px", p.stats_shift_range_px);
  snn::check::Positive("stats_shift_y_range_px", p.stats_shift_y_range_px);
  snn::check::Positive("stats_growth_range_px", p.stats_growth_range_px);
  if (p.stats_lag_frames < 1 || p.stats_lag_frames > 64)
    Reject("stats_lag_frames", p.stats_lag_frames, "must be in [1, 64]");
  if (p.stats_spread < 0 || p.stats_spread > 100) Reject("stats_spread", p.stats_spread, "must be in [0, 100]");
  if (p.stats_copies < 1 || p.stats_copies > 100) Reject("stats_copies", p.stats_copies, "must be in [1, 100]");
  if (p.track_state != 0 && p.track_state != 1) Reject("track_state", p.track_state, "must be 0 or 1");
  const std::pair<const char*, int> track_bins[] = {{"track_miss_bins", p.track_miss_bins},
                                                    {"track_miss_z_bins", p.track_miss_z_bins},
                                                    {"track_tta_bins", p.track_tta_bins},
                                                    {"track_frames_bins", p.track_frames_bins},
                                                    {"track_vy_bins", p.track_vy_bins}};
  const bool track = any_bins(track_bins) || p.track_state == 1;
  snn::check::Positive("track_miss_range_m", p.track_miss_range_m);
  snn::check::Positive("track_miss_z_range_m", p.track_miss_z_range_m);
  snn::check::Positive("track_tta_max_ms", p.track_tta_max_ms);
  snn::check::Positive("track_vy_range_mps", p.track_vy_range_mps);
  if (p.track_frames_max < 1 || p.track_frames_max > 1000)
    Reject("track_frames_max", p.track_frames_max, "must be in [1, 1000]");
  if (p.track_spread < 0 || p.track_spread > 100) Reject("track_spread", p.track_spread, "must be in [0, 100]");
  if (p.track_copies < 1 || p.track_copies > 100) Reject("track_copies", p.track_copies, "must be in [1, 100]");
  if (p.pixels == 0 && !stats && !track && p.odometry_bins == 0 && p.clock_bins == 0)
    Reject("pixels", p.pixels, "0 leaves no input: set stats_*_bins, track_*, odometry_bins or clock_bins");
}

namespace {

// The bin of v among `bins` equal bins over [lo, hi] (outer bins open).
int LinearBin(double v, double lo, double hi, int bins) {
  return std::clamp(static_cast<int>(std::floor((v - lo) / (hi - lo) * bins)), 0, bins - 1);
}

// The bin of v >= 1 among `bins` log-spaced bins over [1, hi] (outer bins open).
int LogBin(double v, double hi, int bins) {
  return LinearBin(std::log(std::max(v, 1.0)), 0.0, std::log(hi), bins);
}

}  // namespace

BallInputEncoder::BallInputEncoder(const BallInputParams& p, int width_px, int height_px)
    : p_(p), width_(width_px), height_(height_px), n_pixels_(width_px * height_px) {
  Validate(p);
  if (width_px < 1 || height_px < 1) Reject("n_pixels", n_pixels_, "the camera must have at least one pixel");
  cells_x_ = (width_px + p.pool_px - 1) / p.pool_px;
  n_cells_ = cells_x_ * ((height_px + p.pool_px - 1) / p.pool_px);
  odometry_first_ = p.pixels ? n_cells_ * p.frames * (p.polarity ? 2 : 1) : 0;
  clock_first_ = odometry_first_ + (p.odometry_bins > 0 ? p.odometry_bins + 2 : 0);
  stats_first_ = clock_first_ + p.clock_bins;
  int next = stats_first_;
  // Each group's first input, its bins of `copies` neurons each after the last group.
  auto place = [&](int& first, int bins, int copies) {
    first = next;
    next += bins * copies;
  };
  place(stats_x_first_, p.stats_x_bins, p.stats_copies);
  place(stats_y_first_, p.stats_y_bins, p.stats_copies);
  place(stats_extent_first_, p.stats_extent_bins, p.stats_copies);
  place(stats_count_first_, p.stats_count_bins, p.stats_copies);
  place(stats_shift_x_first_, p.stats_shift_x_bins, p.stats_copies);
  place(stats_shift_y_first_, p.stats_shift_y_bins, p.stats_copies);
  place(stats_growth_first_, p.stats_growth_bins, p.stats_copies);
  stats_on_ = next > stats_first_;
  track_first_ = next;
  place(track_state_first_, p.track_state ? 4 : 0, p.track_copies);
  place(track_miss_first_, p.track_miss_bins, p.track_copies);
  place(track_miss_z_first_, p.track_miss_z_bins, p.track_copies);
  place(track_tta_first_, p.track_tta_bins, p.track_copies);
  place(track_frames_first_, p.track_frames_bins, p.track_copies);
  place(track_vy_first_, p.track_vy_bins, p.track_copies);
  n_inputs_ = next;
  track_on_ = n_inputs_ > track_first_;
  stats_.assign(static_cast<std::size_t>(p.stats_lag_frames + 1), FrameStats{});
  history_.resize(static_cast<std::size_t>(p.frames));
  for (auto& h : history_) h.reserve(static_cast<std::size_t>(n_pixels_));
  active_.reserve(static_cast<std::size_t>(n_inputs_));
  seen_.assign(static_cast<std::size_t>(n_inputs_), 0);
}

BallInputEncoder::BallInputEncoder(const BallInputParams& p, const scenarios::BallAvoidanceParams& scenario,
                                   const scenarios::BallCameraParams& camera)
    : BallInputEncoder(p, scenario.camera.width_px, scenario.camera.height_px) {
  if (track_on_) {
    tracker_ = std::make_unique<scenarios::BallTracker>(scenario, camera);
    track_altitude_m_ = scenario.episode.altitude_m;
  }
}

void BallInputEncoder::Reset() {
  track_ = TrackFeatures{};
  if (tracker_) tracker_->Reset();
  for (auto& h : history_) h.clear();
  newest_ = 0;
  stored_ = 0;
  frames_seen_ = 0;
  for (FrameStats& f : stats_) f = FrameStats{};
  stats_newest_ = 0;
  stats_stored_ = 0;
}

void BallInputEncoder::PushFrame(std::span<const physics::PixelEvent> events, double frame_time_ms, double y_m,
                                 double v_mps) {
  if (track_on_) {
    if (!tracker_) throw std::logic_error("BallInputEncoder: input.track_* needs the encoder made with the scenario");
    scenarios::BallTracker& t = *tracker_;
    t.AddFrame(events, frame_time_ms, y_m, v_mps);
    track_ = TrackFeatures{};
    if (t.estimate().valid) {
      // Ballistic (no drag, as fitted) from the newest frame's capture to the UAV's plane x = 0.
      const double now_s = frame_time_ms * 1e-3;
      const Eigen::Vector3d pos = t.PositionAt(now_s), vel = t.VelocityAt(now_s);
      track_.frames = t.estimate().frames;
      if (vel.x() < -1e-6 && pos.x() > 0.0) {
        const double dt = -pos.x() / vel.x();
        track_.phase = TrackPhase::kApproaching;
        track_.cross_y_m = pos.y() + vel.y() * dt;
        track_.miss_z_m = pos.z() + vel.z() * dt - 0.5 * t.gravity_mps2() * dt * dt - track_altitude_m_;
        track_.tta_ms = dt * 1e3;
        track_.vy_mps = vel.y();
      } else {
        track_.phase = TrackPhase::kPast;
      }
    } else if (t.released()) {
      track_.phase = TrackPhase::kReleased;
    } else if (t.seen()) {
      track_.phase = TrackPhase::kInHand;
    }
  }
  PushEvents(events);
}

void BallInputEncoder::PushFrame(std::span<const physics::PixelEvent> events) {
  if (track_on_) throw std::logic_error("BallInputEncoder: input.track_* needs the frame's time and odometry");
  PushEvents(events);
}

void BallInputEncoder::PushEvents(std::span<const physics::PixelEvent> events) {
  newest_ = (newest_ + 1) % p_.frames;
  auto& h = history_[static_cast<std::size_t>(newest_)];
  h.assign(events.begin(), events.end());
  stored_ = std::min(stored_ + 1, p_.frames);
  ++frames_seen_;
  // The retina stage: this frame's statistics (pixel centres at +0.5).
  const int ring = static_cast<int>(stats_.size());
  stats_newest_ = (stats_newest_ + 1) % ring;
  stats_stored_ = std::min(stats_stored_ + 1, ring);
  FrameStats& f = stats_[static_cast<std::size_t>(stats_newest_)];
  f = FrameStats{};
  if (events.empty()) return;
  int c_min = width_, c_max = -1, r_min = height_, r_max = -1;
  double sx = 0.0, sy = 0.0;
  for (const physics::PixelEvent& e : events) {
    const int col = e.pixel % width_, row = e.pixel / width_;
    sx += col;
    sy += row;
    c_min = std::min(c_min, col);
    c_max = std::max(c_max, col);
    r_min = std::min(r_min, row);
    r_max = std::max(r_max, row);
  }
  f.count = static_cast<int>(events.size());
  f.x_px = sx / f.count + 0.5;
  f.y_px = sy / f.count + 0.5;
  f.extent_px = std::max(c_max - c_min + 1, r_max - r_min + 1);
}

void BallInputEncoder::DriveBins(int first, int bins, int bin, int spread, int copies) {
  const int lo = std::max(bin - spread, 0), hi = std::min(bin + spread, bins - 1);
  for (int b = lo; b <= hi; ++b)
    for (int c = 0; c < copies; ++c) active_.push_back(first + b * copies + c);
}

std::span<const std::int32_t> BallInputEncoder::Encode(double y_m, double v_mps) {
  active_.clear();
  const int copies = p_.polarity ? 2 : 1;
  for (int age = 0; age < (p_.pixels ? stored_ : 0); ++age) {
    const auto& h = history_[static_cast<std::size_t>((newest_ - age + p_.frames) % p_.frames)];
    for (const physics::PixelEvent& e : h) {
      const int copy = age * copies + (p_.polarity && e.polarity < 0 ? 1 : 0);
      const int cell = p_.pool_px == 1 ? e.pixel
                                       : (e.pixel / width_) / p_.pool_px * cells_x_ + (e.pixel % width_) / p_.pool_px;
      const std::int32_t i = copy * n_cells_ + cell;
      if (seen_[static_cast<std::size_t>(i)]) continue;  // a pooled cell drives its neuron once
      seen_[static_cast<std::size_t>(i)] = 1;
      active_.push_back(i);
    }
  }
  for (const std::int32_t i : active_) seen_[static_cast<std::size_t>(i)] = 0;
  if (p_.odometry_bins > 0) {
    const double u = (y_m + p_.odometry_range_m) / (2.0 * p_.odometry_range_m);
    const int bin = std::clamp(static_cast<int>(std::floor(u * p_.odometry_bins)), 0, p_.odometry_bins - 1);
    active_.push_back(odometry_first_ + bin);
    if (v_mps > p_.odometry_speed_mps) active_.push_back(odometry_first_ + p_.odometry_bins);
    if (v_mps < -p_.odometry_speed_mps) active_.push_back(odometry_first_ + p_.odometry_bins + 1);
  }
  if (p_.clock_bins > 0) {
    const int bin = std::min(std::max(frames_seen_ - 1, 0) / p_.clock_bin_frames, p_.clock_bins - 1);
    active_.push_back(clock_first_ + bin);
  }
  if (stats_on_ && stats_stored_ > 0) {
    const FrameStats& f = stats_[static_cast<std::size_t>(stats_newest_)];
    if (f.count > 0) {
      if (p_.stats_x_bins > 0)
        DriveBins(stats_x_first_, p_.stats_x_bins, LinearBin(f.x_px, 0.0, width_, p_.stats_x_bins));
      if (p_.stats_y_bins > 0)
        DriveBins(stats_y_first_, p_.stats_y_bins, LinearBin(f.y_px, 0.0, height_, p_.stats_y_bins));
      if (p_.stats_extent_bins > 0)
        DriveBins(stats_extent_first_, p_.stats_extent_bins,
                  LogBin(f.extent_px, p_.stats_extent_max_px, p_.stats_extent_bins));
      if (p_.stats_count_bins > 0)
        DriveBins(stats_count_first_, p_.stats_count_bins, LogBin(f.count, p_.stats_count_max, p_.stats_count_bins));
      const int ring = static_cast<int>(stats_.size());
      const FrameStats& old = stats_[static_cast<std::size_t>((stats_newest_ + 1) % ring)];  // lag frames before
      if (stats_stored_ == ring && old.count > 0) {
        const double r = p_.stats_shift_range_px, ry = p_.stats_shift_y_range_px, g = p_.stats_growth_range_px;
        if (p_.stats_shift_x_bins > 0)
          DriveBins(stats_shift_x_first_, p_.stats_shift_x_bins, LinearBin(f.x_px - old.x_px, -r, r, p_.stats_shift_x_bins));
        if (p_.stats_shift_y_bins > 0)
          DriveBins(stats_shift_y_first_, p_.stats_shift_y_bins, LinearBin(f.y_px - old.y_px, -ry, ry, p_.stats_shift_y_bins));
        if (p_.stats_growth_bins > 0)
          DriveBins(stats_growth_first_, p_.stats_growth_bins,
                    LinearBin(f.extent_px - old.extent_px, -g, g, p_.stats_growth_bins));
      }
    }
  }
  if (track_on_ && track_.phase != TrackPhase::kNone) {
    const int track_copies = p_.track_copies, spread = p_.track_spread;
    if (p_.track_state)
      for (int k = 0; k < track_copies; ++k) active_.push_back(track_state_first_ + static_cast<int>(track_.phase) * track_copies + k);
    if (track_.phase == TrackPhase::kApproaching) {
      // The miss relative to where the UAV is now (positive: the ball passes on its left).
      if (p_.track_miss_bins > 0) {
        const double r = p_.track_miss_range_m;
        DriveBins(track_miss_first_, p_.track_miss_bins, LinearBin(track_.cross_y_m - y_m, -r, r, p_.track_miss_bins),
                  spread, track_copies);
      }
      if (p_.track_miss_z_bins > 0) {
        const double r = p_.track_miss_z_range_m;
        DriveBins(track_miss_z_first_, p_.track_miss_z_bins, LinearBin(track_.miss_z_m, -r, r, p_.track_miss_z_bins),
                  spread, track_copies);
      }
      if (p_.track_tta_bins > 0)
        DriveBins(track_tta_first_, p_.track_tta_bins,
                  LinearBin(track_.tta_ms, 0.0, p_.track_tta_max_ms, p_.track_tta_bins), spread, track_copies);
      if (p_.track_frames_bins > 0)
        DriveBins(track_frames_first_, p_.track_frames_bins,
                  LinearBin(track_.frames, 0.0, p_.track_frames_max, p_.track_frames_bins), spread, track_copies);
      if (p_.track_vy_bins > 0) {
        const double r = p_.track_vy_range_mps;
        DriveBins(track_vy_first_, p_.track_vy_bins, LinearBin(track_.vy_mps, -r, r, p_.track_vy_bins), spread,
                  track_copies);
      }
    }
  }
  return active_;
}

AgentGradient MakeSparseGradient(const std::vector<Weights>& blocks, int reserve) {
  AgentGradient g;
  const Weights& b0 = blocks.front();
  g.input = snn::SparseColumns(static_cast<int>(b0.rows()), static_cast<int>(b0.cols()), reserve);
  g.blocks.emplace_back();
  for (std::size_t b = 1; b < blocks.size(); ++b) g.blocks.push_back(Weights::Zero(blocks[b].rows(), blocks[b].cols()));
  return g;
}

void AgentGradient::Clear() {
  if (sparse()) {
    input.Clear();
  } else {
    for (std::size_t c = 0; c < touched.size(); ++c) {
      if (!touched[c]) continue;
      blocks[0].col(static_cast<Eigen::Index>(c)).setZero();
      touched[c] = 0;
    }
  }
  for (std::size_t b = 1; b < blocks.size(); ++b) blocks[b].setZero();
}

void AgentGradient::Add(const AgentGradient& other) {
  if (sparse() != other.sparse()) throw std::logic_error("AgentGradient::Add: a sparse and a dense gradient");
  if (sparse()) {
    input.Add(other.input);
  } else {
    for (std::size_t c = 0; c < touched.size(); ++c) {
      if (!other.touched[c]) continue;
      blocks[0].col(static_cast<Eigen::Index>(c)) += other.blocks[0].col(static_cast<Eigen::Index>(c));
      touched[c] = 1;
    }
  }
  for (std::size_t b = 1; b < blocks.size(); ++b) blocks[b] += other.blocks[b];
}

double AgentGradient::SquaredNorm() const {
  double s = 0.0;
  if (sparse()) {
    s = input.SquaredNorm();
  } else {
    for (std::size_t c = 0; c < touched.size(); ++c)
      if (touched[c]) s += static_cast<double>(blocks[0].col(static_cast<Eigen::Index>(c)).squaredNorm());
  }
  for (std::size_t b = 1; b < blocks.size(); ++b) s += static_cast<double>(blocks[b].squaredNorm());
  return s;
}

std::unique_ptr<BallAgent> MakeSpikingBallAgent(const snn::LifParams& lif, const snn::HiddenActorCriticParams& p,
                                                int n_pixels) {
  return std::make_unique<SpikingAgent>(lif, p, n_pixels);
}

std::unique_ptr<BallAgent> MakeMlpBallAgent(const MlpParams& p, int n_pixels) {
  return std::make_unique<MlpAgent>(p, n_pixels);
}

}  // namespace spikefly::engine
