#include "core/progress.h"

#include <cstdio>
#include <cstdlib>
#include <unistd.h>

namespace dnd {

ProgressBar::ProgressBar(std::string label, std::size_t total)
    : label_(std::move(label)), total_(total), start_(std::chrono::steady_clock::now()), last_draw_(start_) {
  const char* env = std::getenv("DND_PROGRESS");
  if (env) enabled_ = std::string(env) == "1";
  else enabled_ = ::isatty(STDERR_FILENO) != 0;
}

ProgressBar::~ProgressBar() { Finish(); }

void ProgressBar::Tick(std::size_t n) {
  done_ += n;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lock(mutex_);
  if (now - last_draw_ < std::chrono::milliseconds(100) && done_ < total_) return;
  last_draw_ = now;
  Draw(false);
}

void ProgressBar::Finish() {
  std::lock_guard<std::mutex> lock(mutex_);
  if (finished_) return;
  finished_ = true;
  if (enabled_) Draw(true);
}

void ProgressBar::Draw(bool final_draw) {
  const std::size_t done = std::min<std::size_t>(done_, total_);
  const double fraction = total_ ? static_cast<double>(done) / total_ : 1.0;
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  const double eta = fraction > 0 ? elapsed / fraction - elapsed : 0.0;
  constexpr int kWidth = 30;
  const int filled = static_cast<int>(fraction * kWidth);
  std::string bar(filled, '#');
  bar.resize(kWidth, '.');
  std::fprintf(stderr, "\r%s [%s] %zu/%zu %5.1fs eta %5.1fs", label_.c_str(), bar.c_str(), done, total_, elapsed,
               final_draw ? 0.0 : eta);
  if (final_draw) std::fprintf(stderr, "\n");
  std::fflush(stderr);
}

}  // namespace dnd
