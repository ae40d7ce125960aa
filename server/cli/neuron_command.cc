// `spikefly neuron ...`: the neuron model on its own (paper Figs. 1-3).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/cli/commands.h"
#include "server/cli/param_flags.h"
#include "snn/lif.h"
#include "snn/network.h"

namespace spikefly::cli {
namespace {

// First spike time (grid, ms) of one spike-driven neuron fed by one driven
// input with weight w; -1 when it stays silent for the window.
double FirstSpikeOfPair(const snn::LifModel& model, double w) {
  snn::Network net;
  net.layers.push_back(snn::Weights::Constant(1, 1, w));
  snn::NetworkState s = snn::MakeNetworkState(model, net);
  s.input.driven[0] = 1;
  snn::ResetWindow(s);
  snn::RunWindow(model, net, s);
  return snn::FirstSpikeGridMs(model, s.layers[0], 0);
}

void RunFirstSpike(const snn::LifParams& params, const std::vector<double>& weights) {
  const snn::LifModel model(params);
  for (const double w : weights) {
    if (!std::isfinite(w)) throw std::invalid_argument("weights: every weight must be finite");
    const double t = FirstSpikeOfPair(model, w);
    nlohmann::json line{{"weight", w}, {"first_spike_ms", nullptr}};
    if (t >= 0.0) line["first_spike_ms"] = t;
    std::printf("%s\n", line.dump().c_str());
  }
}

// Membrane potential over time: of a driven input neuron (DC part with its
// resets, Fig. 2a) or of a spike-driven neuron fed by it, shown without the
// reset (Fig. 2b).
void RunTrace(const snn::LifParams& params, const std::string& kind, double weight, double ms) {
  const int steps = static_cast<int>(ms / params.dt_ms) + 1;
  snn::LifParams traced = params;  // the spike record must hold the whole trace
  traced.window_ms = std::max(params.window_ms, ms + params.dt_ms);
  const snn::LifModel model(traced);
  snn::InputState in = snn::MakeInputState(model, 1);
  in.driven[0] = 1;
  snn::ResetInputs(in);
  std::printf("t_ms,v\n");
  for (int n = 0; n < steps; ++n) {
    snn::StepInputs(model, in, n);
    double v = in.v[0];
    if (kind == "output") {
      v = 0.0;
      for (const snn::Spike& sp : in.spikes)
        if (sp.step < n) v += weight * model.Kernel((n - sp.step) * params.dt_ms);
    }
    std::printf("%g,%.6f\n", n * params.dt_ms, v);
  }
}

void RunKernel(const std::vector<double>& taus, double ms, double dt_ms) {
  std::vector<snn::LifModel> models;
  std::printf("t_ms");
  for (const double tau : taus) {
    snn::LifParams p;
    p.tau0_ms = tau;
    p.dt_ms = dt_ms;
    models.emplace_back(p);
    std::printf(",tau0_%g", tau);
  }
  std::printf("\n");
  for (int n = 0; n * dt_ms <= ms; ++n) {
    std::printf("%g", n * dt_ms);
    for (const auto& m : models) std::printf(",%.6f", m.Kernel(n * dt_ms));
    std::printf("\n");
  }
}

}  // namespace

void AddNeuronCommands(CLI::App& app) {
  CLI::App* neuron = app.add_subcommand("neuron", "Look at the improved LIF neuron model");
  neuron->require_subcommand(1);

  {
    auto params = std::make_shared<snn::LifParams>();
    auto weights = std::make_shared<std::vector<double>>();
    CLI::App* cmd = neuron->add_subcommand(
        "first-spike",
        "First spike time of a spike-driven neuron fed by one driven input, per weight "
        "(one JSON object per line; first_spike_ms is null when silent in the window)");
    cmd->add_option("--weights", *weights, "Comma-separated synaptic weights")
        ->required()
        ->delimiter(',');
    AddParamFlags(cmd, *params, "Neuron parameters");
    cmd->callback([params, weights] { RunFirstSpike(*params, *weights); });
  }
  {
    auto params = std::make_shared<snn::LifParams>();
    auto kind = std::make_shared<std::string>("input");
    auto weight = std::make_shared<double>(0.5);
    auto ms = std::make_shared<double>(300.0);
    CLI::App* cmd = neuron->add_subcommand(
        "trace", "Membrane potential over time as CSV t_ms,v (paper Fig. 2)");
    cmd->add_option("--kind", *kind, "input: a DC-driven input neuron; output: a spike-driven "
                                     "neuron fed by it, without reset")
        ->check(CLI::IsMember({"input", "output"}))
        ->capture_default_str();
    cmd->add_option("--weight", *weight, "Weight from the input to the output neuron")
        ->capture_default_str();
    cmd->add_option("--ms", *ms, "Duration to trace")->check(CLI::Range(0.0, 1e6))->capture_default_str();
    AddParamFlags(cmd, *params, "Neuron parameters");
    cmd->callback([=] { RunTrace(*params, *kind, *weight, *ms); });
  }
  {
    auto taus = std::make_shared<std::vector<double>>(std::vector<double>{150, 250, 350});
    auto ms = std::make_shared<double>(1000.0);
    auto dt = std::make_shared<double>(1.0);
    CLI::App* cmd = neuron->add_subcommand(
        "kernel", "Kernel shapes K(s) for several tau0 as CSV (paper Fig. 1)");
    cmd->add_option("--tau0-ms", *taus, "Comma-separated membrane constants")
        ->delimiter(',')
        ->capture_default_str();
    cmd->add_option("--ms", *ms, "Duration")->check(CLI::Range(0.0, 1e6))->capture_default_str();
    cmd->add_option("--dt-ms", *dt, "Sampling step")->check(CLI::PositiveNumber)->capture_default_str();
    cmd->callback([=] { RunKernel(*taus, *ms, *dt); });
  }
}

}  // namespace spikefly::cli
