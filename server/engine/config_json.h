// One mapping between every parameter struct and JSON, derived from the
// struct's VisitFields list: the CLI, the REST API, stored runs and tests
// all see the same names and defaults.
#ifndef SPIKEFLY_SERVER_ENGINE_CONFIG_JSON_H_
#define SPIKEFLY_SERVER_ENGINE_CONFIG_JSON_H_

#include <cmath>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <type_traits>

#include <nlohmann/json.hpp>

#include "physics/param_checks.h"
#include "server/engine/config_error.h"
#include "snn/param_checks.h"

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

// Runs fn(); a field error it throws comes out as a ConfigError whose field
// is "<prefix>.<field>" (an untyped std::invalid_argument: field <prefix>).
template <class Fn>
void WithinField(const std::string& prefix, Fn&& fn) {
  try {
    fn();
  } catch (const ConfigError& e) {
    throw e.Within(prefix);
  } catch (const snn::check::FieldError& e) {
    throw ConfigError(prefix + "." + e.field(), e.why());
  } catch (const physics::check::FieldError& e) {
    throw ConfigError(prefix + "." + e.field(), e.why());
  } catch (const std::invalid_argument& e) {
    throw ConfigError(prefix, e.what());
  }
}

// The number in `value` as T, or a ConfigError naming `where` if it is not
// representable (a double beyond float, an integer beyond T).
template <class T>
T NumberAs(const nlohmann::json& value, const std::string& where) {
  if constexpr (std::is_integral_v<T>) {
    const bool fits = value.is_number_unsigned()
                          ? value.template get<std::uint64_t>() <= static_cast<std::uint64_t>(std::numeric_limits<T>::max())
                          : value.template get<std::int64_t>() >= static_cast<std::int64_t>(std::numeric_limits<T>::min()) &&
                                (std::is_unsigned_v<T> || value.template get<std::int64_t>() <=
                                                              static_cast<std::int64_t>(std::numeric_limits<T>::max()));
    if (!fits) throw ConfigError(where, "integer out of range (got " + value.dump() + ")");
    return value.template get<T>();
  } else {
    const double d = value.template get<double>();
    if (!std::isfinite(d) || std::abs(d) > static_cast<double>(std::numeric_limits<T>::max()))
      throw ConfigError(where, "number out of range (got " + value.dump() + ")");
    return static_cast<T>(d);
  }
}

// Sets the fields named in `j` (a JSON object); the others keep their value.
// Unknown names and values of the wrong type throw ConfigError with the
// field "<prefix>.<name>".
template <class Params>
void UpdateFromJson(const nlohmann::json& j, Params& p, const std::string& prefix) {
  if (j.is_null()) return;
  if (!j.is_object()) throw ConfigError(prefix, "must be a JSON object");
  for (const auto& item : j.items()) {
    // Named, not bound: clang 14 cannot capture structured bindings in a lambda.
    const std::string& key = item.key();
    const auto& value = item.value();
    bool found = false;
    std::string known;
    VisitFields(p, [&](const char* name, auto& field, const char*) {
      known += known.empty() ? name : std::string(", ") + name;
      if (key != name) return;
      found = true;
      using T = std::remove_reference_t<decltype(field)>;
      const std::string where = prefix + "." + key;
      if constexpr (std::is_same_v<T, bool>) {
        if (!value.is_boolean()) throw ConfigError(where, "must be true or false (got " + value.dump() + ")");
        field = value.template get<bool>();
      } else if constexpr (std::is_same_v<T, std::string>) {
        if (!value.is_string()) throw ConfigError(where, "must be a string (got " + value.dump() + ")");
        field = value.template get<std::string>();
      } else if constexpr (std::is_integral_v<T>) {
        if (!value.is_number_integer()) throw ConfigError(where, "must be an integer (got " + value.dump() + ")");
        field = NumberAs<T>(value, where);
      } else {
        if (!value.is_number()) throw ConfigError(where, "must be a number (got " + value.dump() + ")");
        field = NumberAs<T>(value, where);
      }
    });
    if (!found) throw ConfigError(prefix + "." + key, "unknown field (known: " + known + ")");
  }
}

// Validate(p), its error a ConfigError with the field "<prefix>.<field>".
template <class Params>
void ValidateAs(const Params& p, const std::string& prefix) {
  WithinField(prefix, [&] { Validate(p); });
}

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_CONFIG_JSON_H_
