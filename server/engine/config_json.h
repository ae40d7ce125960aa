// One mapping between every parameter struct and JSON, derived from the
// struct's VisitFields list: the CLI, the REST API, stored runs and tests
// all see the same names and defaults.
#ifndef SPIKEFLY_SERVER_ENGINE_CONFIG_JSON_H_
#define SPIKEFLY_SERVER_ENGINE_CONFIG_JSON_H_

#include <stdexcept>
#include <string>
#include <type_traits>

#include <nlohmann/json.hpp>

namespace spikefly::engine {

// Every field of p as a JSON object {name: value}.
template <class Params>
nlohmann::json ToJson(const Params& p) {
  nlohmann::json j = nlohmann::json::object();
  VisitFields(p, [&](const char* name, const auto& field, const char*) { j[name] = field; });
  return j;
}

// Every field's one-line description, {name: comment}.
template <class Params>
nlohmann::json Describe(const Params& p) {
  nlohmann::json j = nlohmann::json::object();
  VisitFields(p, [&](const char* name, const auto&, const char* comment) { j[name] = comment; });
  return j;
}

// Sets the fields named in `j` (a JSON object); the others keep their value.
// Unknown names and values of the wrong type throw std::invalid_argument
// "<prefix>.<name>: ...".
template <class Params>
void UpdateFromJson(const nlohmann::json& j, Params& p, const std::string& prefix) {
  if (j.is_null()) return;
  if (!j.is_object()) throw std::invalid_argument(prefix + ": must be a JSON object");
  for (const auto& [key, value] : j.items()) {
    bool found = false;
    std::string known;
    VisitFields(p, [&](const char* name, auto& field, const char*) {
      known += known.empty() ? name : std::string(", ") + name;
      if (key != name) return;
      found = true;
      using T = std::remove_reference_t<decltype(field)>;
      const std::string where = prefix + "." + key;
      if constexpr (std::is_same_v<T, bool>) {
        if (!value.is_boolean()) throw std::invalid_argument(where + ": must be true or false (got " + value.dump() + ")");
        field = value.template get<bool>();
      } else if constexpr (std::is_integral_v<T>) {
        if (!value.is_number_integer())
          throw std::invalid_argument(where + ": must be an integer (got " + value.dump() + ")");
        field = value.template get<T>();
      } else {
        if (!value.is_number()) throw std::invalid_argument(where + ": must be a number (got " + value.dump() + ")");
        field = value.template get<T>();
      }
    });
    if (!found) throw std::invalid_argument(prefix + "." + key + ": unknown field (known: " + known + ")");
  }
}

// Validate(p), with the field name in the message prefixed by `prefix.`.
template <class Params>
void ValidateAs(const Params& p, const std::string& prefix) {
  try {
    Validate(p);
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(prefix + "." + e.what());
  }
}

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_CONFIG_JSON_H_
