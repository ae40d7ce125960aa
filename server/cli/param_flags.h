// Command-line flags generated from a parameter struct's field list, so that
// every field is settable under one spelling: field `tau0_ms` is flag
// `--tau0-ms`, with the field's default and comment in --help.
#ifndef SPIKEFLY_SERVER_CLI_PARAM_FLAGS_H_
#define SPIKEFLY_SERVER_CLI_PARAM_FLAGS_H_

#include <algorithm>
#include <string>

#include <CLI/CLI.hpp>

namespace spikefly::cli {

inline std::string FlagName(std::string field) {
  std::replace(field.begin(), field.end(), '_', '-');
  return "--" + field;
}

// Adds one flag per field of params (any struct with a VisitFields overload).
// `skip` lists fields a command sets itself.
template <class Params>
void AddParamFlags(CLI::App* cmd, Params& params, const std::string& group,
                   std::initializer_list<std::string> skip = {}) {
  VisitFields(params, [&](const char* name, auto& field, const char* comment) {
    if (std::find(skip.begin(), skip.end(), name) != skip.end()) return;
    cmd->add_option(FlagName(name), field, comment)->capture_default_str()->group(group);
  });
}

}  // namespace spikefly::cli

#endif  // SPIKEFLY_SERVER_CLI_PARAM_FLAGS_H_
