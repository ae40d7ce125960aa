// The scenario registry as the dashboard's form reads it: key fields and
// choices name real fields, every field has its one-line description, and a
// budget of nothing is refused naming the field.
#include <algorithm>
#include <functional>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "server/engine/trainer.h"

namespace spikefly::engine {
namespace {

void Leaves(const nlohmann::json& j, const std::string& prefix, const std::function<void(const std::string&, const nlohmann::json&)>& f) {
  for (const auto& [k, v] : j.items()) {
    const std::string path = prefix.empty() ? k : prefix + "." + k;
    if (v.is_object()) Leaves(v, path, f); else f(path, v);
  }
}

const nlohmann::json* At(const nlohmann::json& j, const std::string& path) {
  const nlohmann::json* p = &j;
  std::size_t start = 0;
  for (;;) {
    const std::size_t dot = path.find('.', start);
    const std::string key = path.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (!p->is_object() || !p->contains(key)) return nullptr;
    p = &(*p)[key];
    if (dot == std::string::npos) return p;
    start = dot + 1;
  }
}

TEST(RegistryTest, FormMetadataNamesRealFields) {
  for (const ScenarioInfo& s : Scenarios()) {
    SCOPED_TRACE(s.name);
    EXPECT_FALSE(s.key_fields.empty());
    for (const std::string& k : s.key_fields) {
      const nlohmann::json* v = At(s.default_config, k);
      ASSERT_NE(v, nullptr) << k;
      EXPECT_FALSE(v->is_object()) << k;
    }
    for (const auto& [path, values] : s.choices.items()) {
      const nlohmann::json* v = At(s.default_config, path);
      ASSERT_NE(v, nullptr) << path;
      EXPECT_NE(std::find(values.begin(), values.end(), *v), values.end()) << path << " default " << *v;
    }
    int leaves = 0;
    Leaves(s.default_config, "", [&](const std::string& path, const nlohmann::json&) {
      ++leaves;
      ASSERT_TRUE(s.field_help.contains(path)) << path;
      EXPECT_FALSE(s.field_help[path].get<std::string>().empty()) << path;
    });
    EXPECT_EQ(leaves, static_cast<int>(s.field_help.size()));
  }
}

TEST(RegistryTest, EmptyBudgetIsRefusedNamingTheField) {
  auto message = [](const std::string& scenario, const nlohmann::json& budget) {
    try {
      MakeTrainer(scenario, 1, nlohmann::json::object(), budget);
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_EQ(message("gridworld", {{"iterations", 0}}).rfind("budget.iterations: ", 0), 0u);
  EXPECT_EQ(message("ball", {{"episodes", 0}}).rfind("budget.episodes: ", 0), 0u);
  EXPECT_EQ(message("gridworld", {{"iterations", 1}}), "accepted");
}

}  // namespace
}  // namespace spikefly::engine
