#pragma once
// A terminal progress bar for long work. Thread-safe Tick(); draws to stderr at most
// ~10 times a second and only when stderr is a terminal, or when DND_PROGRESS=1.
#include <atomic>
#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>

namespace dnd {

class ProgressBar {
 public:
  ProgressBar(std::string label, std::size_t total);
  ~ProgressBar();  // finishes the line
  void Tick(std::size_t n = 1);
  void Finish();

 private:
  void Draw(bool final_draw);
  std::string label_;
  std::size_t total_;
  std::atomic<std::size_t> done_{0};
  std::mutex mutex_;
  std::chrono::steady_clock::time_point start_, last_draw_;
  bool enabled_ = false;
  bool finished_ = false;
};

}  // namespace dnd
