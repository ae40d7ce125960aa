#include "server/engine/sweep.h"

#include "server/engine/config_error.h"

#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

namespace spikefly::engine {
namespace {

using nlohmann::json;

// The message of the std::invalid_argument that fn throws ("" if none).
template <class Fn>
std::string ErrorOf(Fn&& fn) {
  try {
    fn();
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "";
}

json Request() {
  return {{"scenario", "ball"},
          {"seeds", {3, 1}},
          {"grid", {{"snn.alpha", {0.02, 0.05}}, {"training.lambda", {0.8, 0.9, 1.0}}}},
          {"config", {{"training", {{"threads", 1}}}}},
          {"budget", {{"episodes", 32}}}};
}

TEST(SweepTest, ExpandsTheGridTimesTheSeedsInAFixedOrder) {
  const SweepSpec spec = SweepSpecFromJson(Request());
  ASSERT_EQ(spec.grid.size(), 2u);
  EXPECT_EQ(spec.grid[0].field, "snn.alpha");  // object form: key order
  const std::vector<SweepPoint> points = ExpandSweep(spec);
  ASSERT_EQ(points.size(), 2u * 3u * 2u);
  // First axis slowest, seeds innermost in the order given.
  EXPECT_EQ(points[0].seed, 3u);
  EXPECT_EQ(points[1].seed, 1u);
  EXPECT_EQ(points[0].varied, (json{{"snn.alpha", 0.02}, {"training.lambda", 0.8}}));
  EXPECT_EQ(points[2].varied, (json{{"snn.alpha", 0.02}, {"training.lambda", 0.9}}));
  EXPECT_EQ(points[6].varied, (json{{"snn.alpha", 0.05}, {"training.lambda", 0.8}}));
  EXPECT_EQ(points[11].varied, (json{{"snn.alpha", 0.05}, {"training.lambda", 1.0}}));
  // The base overrides stay, the varied values are merged into their sections.
  EXPECT_EQ(points[11].config["training"]["threads"], 1);
  EXPECT_EQ(points[11].config["training"]["lambda"], 1.0);
  EXPECT_EQ(points[11].config["snn"]["alpha"], 0.05);
  for (std::size_t i = 0; i < points.size(); ++i) EXPECT_EQ(points[i].index, static_cast<int>(i));
  // Deterministic: the same request, the same points.
  const std::vector<SweepPoint> again = ExpandSweep(SweepSpecFromJson(Request()));
  for (std::size_t i = 0; i < points.size(); ++i) EXPECT_EQ(again[i].config, points[i].config);
}

TEST(SweepTest, TheArrayFormKeepsTheAxisOrderAndRoundTrips) {
  json r = Request();
  r["grid"] = json::array({{{"field", "training.lambda"}, {"values", {0.8, 0.9}}},
                           {{"field", "agent"}, {"values", {"snn", "ann"}}}});
  const SweepSpec spec = SweepSpecFromJson(r);
  EXPECT_EQ(spec.grid[0].field, "training.lambda");
  const auto points = ExpandSweep(spec);
  ASSERT_EQ(points.size(), 8u);
  EXPECT_EQ(points[2].config["agent"], "ann");
  const SweepSpec back = SweepSpecFromRecord(SweepRecordJson("s1", spec, {"a", "b"}, "2026-01-01T00:00:00Z"));
  EXPECT_EQ(ToJson(back), ToJson(spec));
}

TEST(SweepTest, BadInputNamesTheField) {
  auto with = [](const char* key, json value) {
    json r = Request();
    r[key] = std::move(value);
    return r;
  };
  EXPECT_NE(ErrorOf([&] { ExpandSweep(SweepSpecFromJson(with("grid", {{"snn.alpha", {0.02, -1.0}}}))); })
                .find("grid.snn.alpha: value -1.0"),
            std::string::npos);
  EXPECT_EQ(ErrorOf([&] { ExpandSweep(SweepSpecFromJson(with("grid", {{"snn.alpah", {0.1}}}))); })
                .rfind("grid.snn.alpah: value 0.1: snn.alpah: unknown field", 0),
            0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("grid", {{"snn.alpha", json::array()}})); }).rfind("grid.snn.alpha:", 0),
            0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("grid", {{"seed", {1, 2}}})); }).rfind("grid.seed:", 0), 0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("seeds", {1, -2})); }).rfind("seeds[1]:", 0), 0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("seeds", {1, 1})); }).rfind("seeds[1]:", 0), 0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("scenario", "maze")); }).rfind("scenario:", 0), 0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("budget", {{"iterations", 5}})); }).rfind("budget.iterations:", 0), 0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("budget", {{"episodes", -5}})); }).rfind("budget.episodes:", 0), 0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("budget", {{"episodes", 0}})); }).rfind("budget.episodes:", 0), 0u);
  EXPECT_EQ(ErrorOf([&] { ExpandSweep(SweepSpecFromJson(with("config", {{"training", {{"threads", 0}}}}))); })
                .rfind("config.training.threads:", 0),
            0u);
  EXPECT_EQ(ErrorOf([&] { SweepSpecFromJson(with("seedz", {1})); }).rfind("seedz: unknown field", 0), 0u);
}

TEST(SweepTest, ErrorsAreConfigErrorsWithTheField) {
  json r = Request();
  r["grid"] = {{"snn.alpha", {0.02, -1.0}}};
  try {
    ExpandSweep(SweepSpecFromJson(r));
    FAIL() << "a negative alpha was accepted";
  } catch (const ConfigError& e) {
    EXPECT_EQ(e.field(), "grid.snn.alpha");
  }
}

TEST(SweepTest, ParsesTheCliForms) {
  EXPECT_EQ(ParseSeeds("1-3,7"), (std::vector<std::uint64_t>{1, 2, 3, 7}));
  EXPECT_EQ(ParseSeeds("5"), (std::vector<std::uint64_t>{5}));
  EXPECT_EQ(ErrorOf([] { ParseSeeds("3-1"); }).rfind("seeds:", 0), 0u);
  EXPECT_EQ(ErrorOf([] { ParseSeeds("a"); }).rfind("seeds:", 0), 0u);
  const SweepAxis a = ParseSetFlag("snn.alpha=0.02,0.05");
  EXPECT_EQ(a.field, "snn.alpha");
  EXPECT_EQ(a.values, (std::vector<json>{0.02, 0.05}));
  EXPECT_EQ(ParseSetFlag("agent=snn,ann").values, (std::vector<json>{"snn", "ann"}));
  EXPECT_EQ(ParseSetFlag("training.keep_best=0,1").values, (std::vector<json>{0, 1}));
  EXPECT_EQ(ErrorOf([] { ParseSetFlag("snn.alpha"); }).rfind("set:", 0), 0u);
  EXPECT_EQ(ErrorOf([] { ParseSetFlag("Snn.Alpha=1"); }).rfind("set:", 0), 0u);
}

TEST(SweepTest, CsvHasTheVariedFieldsSeedRunAndSummary) {
  json r = Request();
  r["grid"] = {{"snn.alpha", {0.02, 0.05}}};
  r["seeds"] = {1};
  const SweepSpec spec = SweepSpecFromJson(r);
  const auto points = ExpandSweep(spec);
  const std::string csv =
      SweepCsv(spec, points, {"r1", "r2"}, {json{{"success_rate", 0.5}, {"agent", "snn"}, {"seed", 1}}, json()});
  EXPECT_EQ(csv, "snn.alpha,seed,run,agent,success_rate\n0.02,1,r1,snn,0.5\n");
}

}  // namespace
}  // namespace spikefly::engine
