// `spikefly serve` as a child process on a data folder, for the tests that
// kill it (SIGKILL, SIGTERM) and restart it.
#ifndef SPIKEFLY_TESTS_SERVER_SERVE_PROCESS_H_
#define SPIKEFLY_TESTS_SERVER_SERVE_PROCESS_H_

#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace spikefly::testing {
using Clock = std::chrono::steady_clock;

// A spikefly serve child process; its stdout is read until it prints the
// address it listens on.
class ServeProcess {
 public:
  // `prefix` runs before the binary (e.g. {"/usr/bin/prlimit", "--nofile=64:64"}).
  ServeProcess(const std::filesystem::path& data, std::vector<std::string> extra = {},
               std::vector<std::string> prefix = {}) {
    std::vector<std::string> args = prefix;
    args.insert(args.end(), {std::string(SPIKEFLY_BIN), "serve", "--port", "0", "--data", data.string()});
    args.insert(args.end(), extra.begin(), extra.end());
    std::vector<char*> argv;
    for (auto& a : args) argv.push_back(a.data());
    argv.push_back(nullptr);
    int out[2];
    if (pipe(out) != 0) throw std::runtime_error("pipe");
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_adddup2(&fa, out[1], STDOUT_FILENO);
    posix_spawn_file_actions_addclose(&fa, out[0]);
    if (posix_spawn(&pid_, args[0].c_str(), &fa, nullptr, argv.data(), environ) != 0)
      throw std::runtime_error("cannot start " + args[0]);
    posix_spawn_file_actions_destroy(&fa);
    close(out[1]);
    out_ = fdopen(out[0], "r");
    char line[512];
    const std::regex listening(R"(listening on http://[0-9.]+:([0-9]+))");
    while (std::fgets(line, sizeof line, out_) != nullptr) {
      std::cmatch m;
      if (std::regex_search(line, m, listening)) {
        port_ = static_cast<unsigned short>(std::stoi(m[1].str()));
        banner_ = line;
        break;
      }
    }
    if (port_ == 0) throw std::runtime_error("spikefly serve did not print its address");
  }
  ~ServeProcess() {
    if (pid_ > 0) Kill(SIGKILL);
    if (out_ != nullptr) std::fclose(out_);
  }
  unsigned short port() const { return port_; }
  pid_t pid() const { return pid_; }
  // The line it printed when it started listening.
  const std::string& banner() const { return banner_; }

  // Sends `sig` and waits; returns the exit status (or 128 + signal).
  int Kill(int sig, double timeout_s = 15.0) {
    ::kill(pid_, sig);
    const auto deadline = Clock::now() + std::chrono::duration<double>(timeout_s);
    int status = 0;
    while (waitpid(pid_, &status, WNOHANG) == 0) {
      if (Clock::now() > deadline) {
        ::kill(pid_, SIGKILL);
        waitpid(pid_, &status, 0);
        pid_ = -1;
        return -1;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  }

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
  unsigned short port_ = 0;
  std::string banner_;
};

// Runs `args` to its end (at most timeout_s); returns {exit code or -1,
// what it wrote on stderr}.
inline std::pair<int, std::string> RunToExit(std::vector<std::string> args, double timeout_s) {
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  int err[2];
  if (pipe(err) != 0) throw std::runtime_error("pipe");
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_adddup2(&fa, err[1], STDERR_FILENO);
  posix_spawn_file_actions_addclose(&fa, err[0]);
  pid_t pid = -1;
  if (posix_spawn(&pid, args[0].c_str(), &fa, nullptr, argv.data(), environ) != 0) throw std::runtime_error("spawn");
  posix_spawn_file_actions_destroy(&fa);
  close(err[1]);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  int status = 0;
  while (waitpid(pid, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      ::kill(pid, SIGKILL);
      waitpid(pid, &status, 0);
      close(err[0]);
      return {-1, ""};
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  std::string text;
  char buf[4096];
  ssize_t n;
  while ((n = read(err[0], buf, sizeof buf)) > 0) text.append(buf, static_cast<std::size_t>(n));
  close(err[0]);
  return {WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status), text};
}

}  // namespace spikefly::testing

#endif  // SPIKEFLY_TESTS_SERVER_SERVE_PROCESS_H_
