// Command-line flags generated from a parameter struct's field list, so that
// every field is settable under one spelling: field `tau0_ms` is flag
// `--tau0-ms`, with the field's default and comment in --help.
#ifndef SPIKEFLY_SERVER_CLI_PARAM_FLAGS_H_
#define SPIKEFLY_SERVER_CLI_PARAM_FLAGS_H_

#include <algorithm>
#include <string>

#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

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

// The fields of params whose flag was given on the command line, as JSON
// {name: value}: overrides to apply on top of a preset.
template <class Params>
nlohmann::json GivenFlags(const CLI::App* cmd, const Params& params) {
  nlohmann::json j = nlohmann::json::object();
  VisitFields(params, [&](const char* name, const auto& field, const char*) {
    const CLI::Option* opt = cmd->get_option_no_throw(FlagName(name));
    if (opt != nullptr && opt->count() > 0) j[name] = field;
  });
  return j;
}

}  // namespace spikefly::cli

#endif  // SPIKEFLY_SERVER_CLI_PARAM_FLAGS_H_
