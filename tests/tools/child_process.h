#pragma once
// A child process for the tests that run real servers (dnd serve, haproxy): started in
// its own process group with stdout and stderr to files, and stopped with its whole
// group and reaped when the object goes, so that a failing assertion leaves nothing
// running.
#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace dnd::test {

class ChildProcess {
 public:
  // Runs argv[0] (a path, not looked up in PATH) with `argv`; throws std::runtime_error
  // when it cannot be started.
  ChildProcess(const std::vector<std::string>& argv, const std::filesystem::path& out, const std::filesystem::path& err)
      : out_(out), err_(err) {
    if (argv.empty()) throw std::runtime_error("ChildProcess: empty command");
    // Everything the child needs is built before fork: between fork and exec only
    // async-signal-safe calls are allowed in a threaded process.
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    const std::string out_path = out.string(), err_path = err.string();
    pid_ = ::fork();
    if (pid_ < 0) throw std::runtime_error("ChildProcess: fork failed for " + argv[0]);
    if (pid_ == 0) {
      ::setpgid(0, 0);
      const int o = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      const int e = ::open(err_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (o < 0 || e < 0) ::_exit(126);
      ::dup2(o, 1);
      ::dup2(e, 2);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    ::setpgid(pid_, pid_);  // also here: the child may not have run yet
  }
  ~ChildProcess() { Stop(); }
  ChildProcess(const ChildProcess&) = delete;
  ChildProcess& operator=(const ChildProcess&) = delete;

  pid_t pid() const { return pid_; }
  // Sends `sig` to the process (not its group).
  void Signal(int sig) {
    if (!reaped_) ::kill(pid_, sig);
  }
  // Whether it has not exited yet (reaps it when it has).
  bool Running() {
    if (reaped_) return false;
    int status = 0;
    if (::waitpid(pid_, &status, WNOHANG) == pid_) {
      reaped_ = true;
      status_ = status;
    }
    return !reaped_;
  }
  // SIGTERM to the group, SIGKILL after `grace_s`, then reaped.
  void Stop(double grace_s = 5) {
    if (reaped_) return;
    ::kill(-pid_, SIGTERM);
    const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(grace_s);
    while (Running() && std::chrono::steady_clock::now() < end)
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    if (Running()) {
      ::kill(-pid_, SIGKILL);
      ::waitpid(pid_, &status_, 0);
      reaped_ = true;
    }
  }
  std::string Stdout() const { return Read(out_); }
  std::string Stderr() const { return Read(err_); }

 private:
  static std::string Read(const std::filesystem::path& path) {
    std::ifstream in(path);
    std::stringstream s;
    s << in.rdbuf();
    return s.str();
  }
  pid_t pid_ = -1;
  bool reaped_ = false;
  int status_ = 0;
  std::filesystem::path out_, err_;
};

}  // namespace dnd::test
