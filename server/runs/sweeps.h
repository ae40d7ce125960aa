// The sweeps of a data directory: POST /api/v1/sweeps creates one (every
// point validated first, so an error creates nothing), its runs are queued
// as the active-run limit allows (the rest wait here and start as earlier
// runs end), and each sweep is kept as <data>/sweeps/<id>/sweep.json (with
// sweep.csv once every run has ended). Sweeps that `spikefly sweep` wrote
// into the data directory are listed too.
#ifndef SPIKEFLY_SERVER_RUNS_SWEEPS_H_
#define SPIKEFLY_SERVER_RUNS_SWEEPS_H_

#include <condition_variable>
#include <filesystem>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <nlohmann/json.hpp>

#include "server/engine/sweep.h"
#include "server/runs/run_manager.h"

namespace spikefly::server {

class SweepService {
 public:
  // Loads the sweeps under manager.options().data_dir / "sweeps" and starts
  // the thread that queues their waiting runs.
  explicit SweepService(RunManager& manager);
  ~SweepService();
  SweepService(const SweepService&) = delete;
  SweepService& operator=(const SweepService&) = delete;

  // Validates and stores a sweep, queues what runs it can; returns
  // {id, scenario, seeds, grid, config, budget, runs, created_at, status,
  // points}. Throws RunError kInvalidSweep naming the field (nothing is
  // created then). Makes trainers: call it on the training threads (Submit).
  nlohmann::json Create(const nlohmann::json& request);
  // Every sweep: {id, scenario, created_at, runs, points, status}.
  nlohmann::json List() const;
  // One sweep with its table: [{run, seed, point, status, summary}];
  // RunError kSweepNotFound if unknown.
  nlohmann::json Get(const std::string& id) const;
  // Deletes the sweep's runs and its folder (training threads); kSweepNotFound if unknown.
  void Delete(const std::string& id);

 private:
  struct Sweep {
    nlohmann::json record;                 // as in sweep.json
    engine::SweepSpec spec;
    std::vector<engine::SweepPoint> points;
    std::vector<std::string> runs;         // created so far, in point order
    bool csv_written = false;
  };

  void Load();
  void TopUpLoop();
  // Queues waiting points while the limit allows; mu_ held.
  void TopUp(Sweep& s);
  void Persist(const Sweep& s) const;
  nlohmann::json Status(const Sweep& s, nlohmann::json* table) const;
  std::filesystem::path Dir(const std::string& id) const { return dir_ / id; }

  RunManager& manager_;
  std::filesystem::path dir_;
  mutable std::mutex mu_;
  std::map<std::string, Sweep> sweeps_;
  std::condition_variable cv_;
  bool stopping_ = false;
  std::thread thread_;
};

}  // namespace spikefly::server

#endif  // SPIKEFLY_SERVER_RUNS_SWEEPS_H_
