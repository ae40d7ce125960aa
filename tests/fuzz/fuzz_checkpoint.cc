// Fuzz target: the checkpoint loader. The first byte picks what reads the
// rest: the run store's checkpoint.bin framing (magic, unit count, length,
// hash), or a gridworld, ball or window trainer's LoadCheckpoint. A bad
// checkpoint must be refused with an exception (the run becomes failed with
// a message), never crash or hang.
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <stdexcept>
#include <string>

#include <nlohmann/json.hpp>

#include "server/engine/trainer.h"
#include "server/runs/run_store.h"

namespace {

const std::filesystem::path& Dir() {
  static const std::filesystem::path dir = [] {
    auto d = std::filesystem::temp_directory_path() / ("spikefly-fuzz-ckpt-" + std::to_string(::getpid()));
    std::filesystem::create_directories(d / "run");
    return d;
  }();
  return dir;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace spikefly;
  if (size < 1) return 0;
  const std::string bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  const int mode = data[0] % 4;
  if (mode == 0) {
    static server::RunStore store(Dir(), server::RunStore::Lock::kNone);
    server::WriteFileAtomic(Dir() / "run" / "checkpoint.bin", bytes);
    try {
      const auto c = store.ReadCheckpoint("run");
      if (!c) std::abort();
    } catch (const std::runtime_error&) {
    }
    return 0;
  }
  static const char* kScenarios[] = {"gridworld", "ball", "window"};
  const nlohmann::json config = mode == 2 ? nlohmann::json{{"training", {{"threads", 1}}}} : nlohmann::json::object();
  auto trainer = engine::MakeTrainer(kScenarios[mode - 1], 1, config, nlohmann::json::object());
  try {
    trainer->LoadCheckpoint(bytes);
  } catch (const std::exception&) {
    return 0;
  }
  // Accepted: the state must checkpoint again.
  (void)trainer->SaveCheckpoint();
  return 0;
}
