// spikefly: a training server for spiking actor-critic agents that decide by
// the timing of their first spikes. One binary, one subcommand per job.
#include <cstdio>
#include <exception>
#include <stdexcept>

#include <CLI/CLI.hpp>

#include "server/cli/commands.h"
#include "server/cli/run_driver.h"

int main(int argc, char** argv) {
  CLI::App app{"spikefly: train spiking actor-critic agents (temporal coding) for UAV decisions"};
  app.require_subcommand(1);
  app.set_help_all_flag("--help-all", "Show the help of every subcommand");
  spikefly::cli::AddNeuronCommands(app);
  spikefly::cli::AddTrainCommands(app);
  spikefly::cli::AddBallCommands(app);
  spikefly::cli::AddWindowCommands(app);
  spikefly::cli::AddPhysicsCommands(app);
  spikefly::cli::AddSweepCommand(app);
  spikefly::cli::AddServeCommand(app);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const std::invalid_argument& e) {
    std::fprintf(stderr, "spikefly: error: %s\n", e.what());
    spikefly::cli::Ranks::Get().AbortIfDistributed(2);  // the other ranks would wait for this one forever
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "spikefly: failed: %s\n", e.what());
    spikefly::cli::Ranks::Get().AbortIfDistributed(1);
    return 1;
  }
  return 0;
}
