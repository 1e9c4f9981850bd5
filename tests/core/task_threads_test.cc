#include "core/task_threads.h"

#include <atomic>
#include <set>
#include <stdexcept>
#include <string>

#include <gtest/gtest.h>

#include "core/error.h"

namespace dnd {
namespace {

TEST(TaskThreads, ResultsComeBackAndOnlyTheOwnThreadsRunTasks) {
  TaskThreads threads(2);
  EXPECT_EQ(threads.size(), 2);
  std::vector<std::future<int>> results;
  std::vector<std::future<std::thread::id>> ids;
  for (int i = 0; i < 50; ++i) {
    results.push_back(threads.Run([i] { return i * i; }));
    ids.push_back(threads.Run([] { return std::this_thread::get_id(); }));
  }
  std::set<std::thread::id> seen;
  for (int i = 0; i < 50; ++i) {
    EXPECT_EQ(results[i].get(), i * i);
    seen.insert(ids[i].get());
  }
  // The point of the class: work lands on the same few threads, never a new one.
  EXPECT_LE(seen.size(), 2u);
  EXPECT_EQ(seen.count(std::this_thread::get_id()), 0u);
}

TEST(TaskThreads, ExceptionReachesTheFutureAndTheThreadGoesOn) {
  TaskThreads threads(1);
  std::future<int> failing = threads.Run([]() -> int { throw std::runtime_error("bad frame"); });
  std::future<std::string> next = threads.Run([] { return std::string("still here"); });
  EXPECT_THROW(
      {
        try {
          failing.get();
        } catch (const std::runtime_error& e) {
          EXPECT_STREQ(e.what(), "bad frame");
          throw;
        }
      },
      std::runtime_error);
  EXPECT_EQ(next.get(), "still here");
}

TEST(TaskThreads, DestructorRunsWhatIsStillQueued) {
  std::atomic<int> ran{0};
  {
    TaskThreads threads(1);
    for (int i = 0; i < 20; ++i)
      threads.Run([&ran] {
        std::this_thread::sleep_for(std::chrono::milliseconds(1));
        ++ran;
      });
  }
  EXPECT_EQ(ran.load(), 20);
}

TEST(TaskThreads, NeedsAtLeastOneThread) { EXPECT_THROW(TaskThreads(0), InputError); }

}  // namespace
}  // namespace dnd
