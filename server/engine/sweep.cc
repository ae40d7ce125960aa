#include "server/engine/sweep.h"

#include <algorithm>
#include <cctype>
#include <set>
#include <sstream>
#include <stdexcept>

#include "server/engine/ball_trainer.h"
#include "server/engine/config_error.h"
#include "server/engine/gridworld_trainer.h"
#include "server/engine/trainer.h"
#include "server/engine/window_trainer.h"

namespace spikefly::engine {
namespace {

using nlohmann::json;

[[noreturn]] void Fail(const std::string& field, const std::string& why) { throw ConfigError(field, why); }

const ScenarioInfo& FindScenario(const std::string& name) {
  static const std::vector<ScenarioInfo> scenarios = Scenarios();
  std::string known;
  for (const ScenarioInfo& s : scenarios) {
    if (s.name == name) return s;
    known += known.empty() ? s.name : ", " + s.name;
  }
  Fail("scenario", "unknown scenario \"" + name + "\" (known: " + known + ")");
}

// A dotted path of lower-case identifiers, not "seed" (seeds have their own list).
void CheckFieldPath(const std::string& path, const std::string& where) {
  if (path.empty()) Fail(where, "the field path is empty");
  std::stringstream in(path);
  std::string part;
  int parts = 0;
  while (std::getline(in, part, '.')) {
    ++parts;
    if (part.empty()) Fail(where, "empty segment in the field path \"" + path + "\"");
    for (char c : part)
      if (!(std::islower(static_cast<unsigned char>(c)) || std::isdigit(static_cast<unsigned char>(c)) || c == '_'))
        Fail(where, "field paths are dotted lower-case names (got \"" + path + "\")");
  }
  if (path.back() == '.') Fail(where, "empty segment in the field path \"" + path + "\"");
  if (path == "seed") Fail(where, "vary the seed with \"seeds\", not the grid");
  (void)parts;
}

// config[a][b]...[z] = value for the path "a.b...z"; every level an object.
void SetPath(json& config, const std::string& path, const json& value, const std::string& where) {
  json* node = &config;
  std::stringstream in(path);
  std::string part;
  std::vector<std::string> parts;
  while (std::getline(in, part, '.')) parts.push_back(part);
  for (std::size_t i = 0; i + 1 < parts.size(); ++i) {
    json& next = (*node)[parts[i]];
    if (next.is_null()) next = json::object();
    if (!next.is_object()) Fail(where, "\"" + parts[i] + "\" in the base config is not an object");
    node = &next;
  }
  (*node)[parts.back()] = value;
}

void ValidateConfig(const std::string& scenario, const json& config) {
  if (scenario == "ball") BallConfigFromJson(config);
  else if (scenario == "gridworld") GridworldConfigFromJson(config);
  else if (scenario == "window") WindowConfigFromJson(config);
  else FindScenario(scenario);
}

// Every budget field must be one of the scenario's, a positive integer (a
// budget of 0 would train nothing).
void ValidateBudget(const ScenarioInfo& s, const json& budget) {
  if (!budget.is_object()) Fail("budget", "must be a JSON object");
  std::string known;
  for (const auto& [key, value] : s.default_budget.items()) known += known.empty() ? key : ", " + key;
  for (const auto& [key, value] : budget.items()) {
    if (!s.default_budget.contains(key)) Fail("budget." + key, "unknown field (known: " + known + ")");
    if (!value.is_number_integer() || value.get<std::int64_t>() <= 0)
      Fail("budget." + key, "must be a positive integer (got " + value.dump() + ")");
  }
}

std::uint64_t ParseUint(const std::string& text) {
  if (text.empty() || !std::all_of(text.begin(), text.end(), [](char c) { return std::isdigit(static_cast<unsigned char>(c)); }))
    throw std::invalid_argument(text);
  return std::stoull(text);
}

std::string CsvCell(const json& v) {
  if (v.is_string()) {
    const std::string s = v.get<std::string>();
    if (s.find_first_of(",\"\n") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
    return q + "\"";
  }
  if (v.is_null()) return "";
  return v.dump();
}

}  // namespace

SweepSpec SweepSpecFromJson(const json& request) {
  if (!request.is_object()) Fail("sweep", "must be a JSON object");
  for (const auto& [key, value] : request.items())
    if (key != "scenario" && key != "seeds" && key != "grid" && key != "config" && key != "budget")
      Fail(key, "unknown field (known: scenario, seeds, grid, config, budget)");
  SweepSpec spec;
  if (!request.contains("scenario") || !request["scenario"].is_string()) Fail("scenario", "required, a string");
  spec.scenario = request["scenario"].get<std::string>();
  FindScenario(spec.scenario);

  if (!request.contains("seeds")) Fail("seeds", "required, a non-empty array of non-negative integers");
  const json& seeds = request["seeds"];
  if (!seeds.is_array() || seeds.empty()) Fail("seeds", "must be a non-empty array of non-negative integers");
  std::set<std::uint64_t> seen;
  for (std::size_t i = 0; i < seeds.size(); ++i) {
    const json& s = seeds[i];
    const std::string where = "seeds[" + std::to_string(i) + "]";
    if (!s.is_number_unsigned() && !(s.is_number_integer() && s.get<std::int64_t>() >= 0))
      Fail(where, "must be a non-negative integer (got " + s.dump() + ")");
    const auto seed = s.get<std::uint64_t>();
    if (!seen.insert(seed).second) Fail(where, "seed " + std::to_string(seed) + " is listed twice");
    spec.seeds.push_back(seed);
  }

  const json grid = request.value("grid", json::object());
  auto add_axis = [&](const std::string& field, const json& values, const std::string& where) {
    CheckFieldPath(field, where);
    for (const SweepAxis& a : spec.grid)
      if (a.field == field) Fail(where, "the field is varied twice");
    if (!values.is_array() || values.empty()) Fail(where, "must be a non-empty array of values");
    SweepAxis axis{field, {}};
    for (const json& v : values) {
      if (v.is_object() || v.is_array() || v.is_null()) Fail(where, "values must be numbers, booleans or strings (got " + v.dump() + ")");
      axis.values.push_back(v);
    }
    spec.grid.push_back(std::move(axis));
  };
  if (grid.is_object()) {
    for (const auto& [field, values] : grid.items()) add_axis(field, values, "grid." + field);
  } else if (grid.is_array()) {
    for (std::size_t i = 0; i < grid.size(); ++i) {
      const json& a = grid[i];
      const std::string where = "grid[" + std::to_string(i) + "]";
      if (!a.is_object() || !a.contains("field") || !a["field"].is_string() || !a.contains("values"))
        Fail(where, "must be {\"field\": \"dotted.path\", \"values\": [...]}");
      const std::string field = a["field"].get<std::string>();
      add_axis(field, a["values"], "grid." + field);
    }
  } else {
    Fail("grid", "must be an object {\"dotted.field\": [values]} or an array of {field, values}");
  }

  spec.config = request.value("config", json::object());
  if (!spec.config.is_object()) Fail("config", "must be a JSON object");
  spec.budget = request.value("budget", json::object());
  ValidateBudget(FindScenario(spec.scenario), spec.budget);
  return spec;
}

json ToJson(const SweepSpec& spec) {
  json grid = json::array();
  for (const SweepAxis& a : spec.grid) grid.push_back({{"field", a.field}, {"values", a.values}});
  return {{"scenario", spec.scenario}, {"seeds", spec.seeds}, {"grid", grid},
          {"config", spec.config},     {"budget", spec.budget}};
}

std::vector<SweepPoint> ExpandSweep(const SweepSpec& spec) {
  const ScenarioInfo& info = FindScenario(spec.scenario);
  ValidateBudget(info, spec.budget);
  if (spec.seeds.empty()) Fail("seeds", "must not be empty");
  std::size_t combos = 1;
  for (const SweepAxis& a : spec.grid) {
    if (a.values.empty()) Fail("grid." + a.field, "must have at least one value");
    combos *= a.values.size();
    if (combos * spec.seeds.size() > kMaxSweepRuns)
      Fail("grid", "more than " + std::to_string(kMaxSweepRuns) + " runs");
  }
  // The base config alone, then each value on top of it, so that an error
  // names the field that caused it.
  try {
    ValidateConfig(spec.scenario, spec.config);
  } catch (const ConfigError& e) {
    throw e.Within("config");
  } catch (const std::invalid_argument& e) {
    Fail("config", e.what());
  }
  for (const SweepAxis& a : spec.grid) {
    for (const json& v : a.values) {
      json c = spec.config;
      SetPath(c, a.field, v, "grid." + a.field);
      try {
        ValidateConfig(spec.scenario, c);
      } catch (const std::invalid_argument& e) {
        Fail("grid." + a.field, "value " + v.dump() + ": " + e.what());
      }
    }
  }

  std::vector<SweepPoint> points;
  points.reserve(combos * spec.seeds.size());
  std::vector<std::size_t> at(spec.grid.size(), 0);
  for (std::size_t combo = 0; combo < combos; ++combo) {
    json config = spec.config;
    json varied = json::object();
    for (std::size_t k = 0; k < spec.grid.size(); ++k) {
      const json& v = spec.grid[k].values[at[k]];
      SetPath(config, spec.grid[k].field, v, "grid." + spec.grid[k].field);
      varied[spec.grid[k].field] = v;
    }
    try {
      ValidateConfig(spec.scenario, config);
    } catch (const std::invalid_argument& e) {
      Fail("grid", "the combination " + varied.dump() + ": " + e.what());
    }
    for (std::uint64_t seed : spec.seeds)
      points.push_back({static_cast<int>(points.size()), seed, config, varied});
    // Odometer: the last axis turns fastest.
    for (std::size_t k = spec.grid.size(); k-- > 0;) {
      if (++at[k] < spec.grid[k].values.size()) break;
      at[k] = 0;
    }
  }
  return points;
}

std::vector<std::uint64_t> ParseSeeds(const std::string& text) {
  std::vector<std::uint64_t> seeds;
  std::set<std::uint64_t> seen;
  std::stringstream in(text);
  std::string part;
  auto bad = [&] { Fail("seeds", "expected A-B or a comma-separated list such as 1-3,7 (got \"" + text + "\")"); };
  while (std::getline(in, part, ',')) {
    std::uint64_t a = 0, b = 0;
    try {
      const auto dash = part.find('-');
      a = ParseUint(part.substr(0, dash));
      b = dash == std::string::npos ? a : ParseUint(part.substr(dash + 1));
    } catch (const std::exception&) {
      bad();
    }
    if (b < a || b - a >= kMaxSweepRuns) bad();
    for (std::uint64_t s = a; s <= b; ++s) {
      if (!seen.insert(s).second) Fail("seeds", "seed " + std::to_string(s) + " is listed twice");
      seeds.push_back(s);
    }
  }
  if (seeds.empty()) bad();
  return seeds;
}

SweepAxis ParseSetFlag(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0 || eq + 1 == text.size())
    Fail("set", "expected FIELD=V1,V2,... such as snn.alpha=0.02,0.05 (got \"" + text + "\")");
  SweepAxis axis{text.substr(0, eq), {}};
  CheckFieldPath(axis.field, "set");
  std::stringstream in(text.substr(eq + 1));
  std::string part;
  while (std::getline(in, part, ',')) {
    if (part.empty()) Fail("grid." + axis.field, "empty value in \"" + text + "\"");
    json v = json::parse(part, nullptr, false);
    if (v.is_discarded() || v.is_object() || v.is_array() || v.is_null()) v = part;
    axis.values.push_back(v);
  }
  return axis;
}

json SweepRecordJson(const std::string& id, const SweepSpec& spec, const std::vector<std::string>& run_ids,
                     const std::string& created_at) {
  json j = ToJson(spec);
  j["id"] = id;
  j["runs"] = run_ids;
  j["created_at"] = created_at;
  return j;
}

SweepSpec SweepSpecFromRecord(const json& record) {
  if (!record.is_object()) Fail("sweep.json", "must be a JSON object");
  json request = json::object();
  for (const char* key : {"scenario", "seeds", "grid", "config", "budget"})
    if (record.contains(key)) request[key] = record[key];
  return SweepSpecFromJson(request);
}

std::string SweepCsv(const SweepSpec& spec, const std::vector<SweepPoint>& points,
                     const std::vector<std::string>& run_ids, const std::vector<json>& summaries) {
  std::vector<std::string> columns;
  for (const json& s : summaries) {
    if (!s.is_object()) continue;
    for (const auto& [key, value] : s.items())
      if (!value.is_structured() && key != "seed") columns.push_back(key);
    break;
  }
  std::string csv;
  for (const SweepAxis& a : spec.grid) csv += CsvCell(a.field) + ",";
  csv += "seed,run";
  for (const std::string& c : columns) {
    csv += ',';  // (not "," + CsvCell(c): GCC 12's -Wrestrict false positive on operator+(const char*, string&&))
    csv += CsvCell(c);
  }
  csv += "\n";
  for (std::size_t i = 0; i < points.size() && i < summaries.size(); ++i) {
    if (!summaries[i].is_object()) continue;
    const SweepPoint& p = points[i];
    for (const SweepAxis& a : spec.grid) csv += CsvCell(p.varied[a.field]) + ",";
    csv += std::to_string(p.seed) + "," + CsvCell(i < run_ids.size() ? json(run_ids[i]) : json());
    for (const std::string& c : columns) {
      csv += ',';
      csv += CsvCell(summaries[i].value(c, json()));
    }
    csv += "\n";
  }
  return csv;
}

}  // namespace spikefly::engine
