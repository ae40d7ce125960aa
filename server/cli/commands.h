// Subcommands of the spikefly binary. Each Add*Commands registers its
// subcommands on the root app; their callbacks run the command and may throw
// std::invalid_argument for bad user input (main turns it into exit code 2).
#ifndef SPIKEFLY_SERVER_CLI_COMMANDS_H_
#define SPIKEFLY_SERVER_CLI_COMMANDS_H_

#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

namespace spikefly::cli {

// `spikefly neuron first-spike|trace|kernel`: look at the neuron model.
void AddNeuronCommands(CLI::App& app);
// `spikefly render|baseline ball|perceive window`: the Bullet scenarios.
void AddPhysicsCommands(CLI::App& app);

// `spikefly train <scenario>` and `spikefly eval <scenario>`.
void AddTrainCommands(CLI::App& app);
// `spikefly train|eval ball`, under the parents AddTrainCommands made.
void AddBallCommands(CLI::App& app);
// `spikefly train|eval window`, under the same parents.
void AddWindowCommands(CLI::App& app);

// `spikefly sweep`: a grid of parameter values x seeds, over MPI ranks or a local pool.
void AddSweepCommand(CLI::App& app);

// `spikefly serve`: the HTTP/WebSocket training server.
void AddServeCommand(CLI::App& app);

}  // namespace spikefly::cli

#endif  // SPIKEFLY_SERVER_CLI_COMMANDS_H_
