#pragma once
// A fixed set of persistent threads that each run one queued task at a time.
//
// Persistent rather than a thread per task: every new thread that enters libtorch
// builds its own OpenMP team and starts in a cold malloc arena, so work that runs a
// network pays for both on every fresh thread. Measured on the query service
// (640x480, 2 cores, idle): completion answered on whichever HTTP connection thread
// took the request ran 43-53 ms against 31-36 ms on one reused thread.
#include <condition_variable>
#include <deque>
#include <functional>
#include <future>
#include <memory>
#include <mutex>
#include <thread>
#include <type_traits>
#include <utility>
#include <vector>

namespace dnd {

class TaskThreads {
 public:
  explicit TaskThreads(int count);
  // Runs every task still queued, then joins.
  ~TaskThreads();
  TaskThreads(const TaskThreads&) = delete;
  TaskThreads& operator=(const TaskThreads&) = delete;

  // Queues `work`; its result (or exception) arrives through the future.
  template <typename Work>
  std::future<std::invoke_result_t<Work>> Run(Work work) {
    using Result = std::invoke_result_t<Work>;
    // Shared: std::function needs a copyable callable, packaged_task is move-only.
    auto task = std::make_shared<std::packaged_task<Result()>>(std::move(work));
    std::future<Result> done = task->get_future();
    Push([task] { (*task)(); });
    return done;
  }

  int size() const { return static_cast<int>(threads_.size()); }

 private:
  void Push(std::function<void()> task);
  void Loop();

  std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<std::function<void()>> queue_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace dnd
