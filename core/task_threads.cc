#include "core/task_threads.h"

#include "core/error.h"

namespace dnd {

TaskThreads::TaskThreads(int count) {
  if (count < 1) throw InputError("TaskThreads: count must be >= 1, got " + std::to_string(count));
  for (int i = 0; i < count; ++i) threads_.emplace_back([this] { Loop(); });
}

TaskThreads::~TaskThreads() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    stopping_ = true;
  }
  wake_.notify_all();
  for (auto& t : threads_) t.join();
}

void TaskThreads::Push(std::function<void()> task) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    queue_.push_back(std::move(task));
  }
  wake_.notify_one();
}

void TaskThreads::Loop() {
  for (;;) {
    std::function<void()> task;
    {
      std::unique_lock<std::mutex> lock(mutex_);
      wake_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;
      task = std::move(queue_.front());
      queue_.pop_front();
    }
    task();  // a packaged_task: an exception lands in its future
  }
}

}  // namespace dnd
