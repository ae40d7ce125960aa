// A sweep: one scenario trained over a Cartesian grid of parameter values
// times a list of seeds. This is the core the CLI (`spikefly sweep`) and the
// server (POST /api/v1/sweeps) share: parsing and validating a request,
// expanding it into run points in a fixed order, and the sweep's on-disk
// record (sweep.json, sweep.csv) as text. No HTTP, no file I/O: callers
// write the text with their own (atomic) writer.
//
// On disk a sweep lives in a data directory as
//   sweeps/<sweep id>/sweep.json  {id, scenario, seeds, grid, config, budget, runs, created_at}
//   sweeps/<sweep id>/sweep.csv   one row per finished run: the varied fields, seed, run, summary
// and its runs are ordinary run folders <data>/<run id>/ whose run.json names the sweep.
#ifndef SPIKEFLY_SERVER_ENGINE_SWEEP_H_
#define SPIKEFLY_SERVER_ENGINE_SWEEP_H_

#include <cstdint>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace spikefly::engine {

// One varied field: a dotted path into the scenario's config
// ("snn.alpha", "training.lambda", "scenario.ball.speed_mps") and its values.
struct SweepAxis {
  std::string field;
  std::vector<nlohmann::json> values;
};

// What a sweep asks for.
struct SweepSpec {
  std::string scenario;                              // "ball", "gridworld", "window"
  std::vector<std::uint64_t> seeds;                  // every grid point runs once per seed
  std::vector<SweepAxis> grid;                       // ordered: the first axis varies slowest
  nlohmann::json config = nlohmann::json::object();  // base overrides of every run
  nlohmann::json budget = nlohmann::json::object();  // budget of every run, e.g. {"episodes": 400}
};

// One run of a sweep.
struct SweepPoint {
  int index = 0;                                     // position in ExpandSweep's order
  std::uint64_t seed = 0;
  nlohmann::json config = nlohmann::json::object();  // base overrides + the varied values
  nlohmann::json varied = nlohmann::json::object();  // {"snn.alpha": 0.02, ...} (dotted keys)
};

// Largest number of runs one sweep may expand to.
inline constexpr std::size_t kMaxSweepRuns = 10000;

// Parses a request {"scenario", "seeds": [..], "grid": {"snn.alpha": [..], ...}
// (or [{"field": "snn.alpha", "values": [..]}, ...] to fix the axis order;
// an object's axes come in key order), "config", "budget"}. Checks the shape
// only; ExpandSweep validates the values. Bad input throws ConfigError
// (server/engine/config_error.h) naming the field, e.g. "grid.snn.alpha".
SweepSpec SweepSpecFromJson(const nlohmann::json& request);
// The request form of a spec (grid as the ordered array form).
nlohmann::json ToJson(const SweepSpec& spec);

// Every run of the sweep: the grid's Cartesian product (first axis slowest)
// times the seeds (innermost), in that deterministic order. Every point's
// config and the budget are validated by building the scenario's config,
// so a bad value throws ("grid.snn.alpha: ..." / "config...." / "budget....")
// before anything is created.
std::vector<SweepPoint> ExpandSweep(const SweepSpec& spec);

// Seeds from the CLI's text: "1-8", "1,2,5" or a mix ("1-3,7"); throws
// std::invalid_argument "seeds: ..." on anything else.
std::vector<std::uint64_t> ParseSeeds(const std::string& text);
// One --set FIELD=V1,V2,... as an axis; values parse as JSON (numbers,
// true/false, "quoted") or else stand as strings ("ann").
SweepAxis ParseSetFlag(const std::string& text);

// The contents of sweep.json.
nlohmann::json SweepRecordJson(const std::string& id, const SweepSpec& spec, const std::vector<std::string>& run_ids,
                               const std::string& created_at);
// The spec back from a sweep.json (its request fields).
SweepSpec SweepSpecFromRecord(const nlohmann::json& record);

// The contents of sweep.csv: a header (the varied fields in grid order,
// seed, run, then the summary's scalar fields in key order of the first
// summary) and one row per point whose summary is not null, in point order.
// `run_ids` and `summaries` are indexed like `points`.
std::string SweepCsv(const SweepSpec& spec, const std::vector<SweepPoint>& points,
                     const std::vector<std::string>& run_ids, const std::vector<nlohmann::json>& summaries);

}  // namespace spikefly::engine

#endif  // SPIKEFLY_SERVER_ENGINE_SWEEP_H_
