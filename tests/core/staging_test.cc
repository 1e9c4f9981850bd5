// Replacing an output folder (core/fs.h) under kills (issue 23, defect 6): the output
// is always one complete version, and what a killed writer left is recovered or removed.
#include <gtest/gtest.h>

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <thread>

#include <string>

#include "core/fs.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

// No process has this id (above Linux's largest pid_max, 2^22).
const std::string kDeadPid = "99999999";

size_t Entries(const fs::path& dir) {
  return static_cast<size_t>(std::distance(fs::directory_iterator(dir), fs::directory_iterator()));
}

TEST(Staging, ReplacingAnOutputLeavesNoOldOrStagingFolder) {
  const auto dir = test::MakeTempDir("staging_replace");
  const fs::path out = dir / "map";
  for (const char* version : {"v1", "v2", "v3"}) {
    StagingDir staging(out);
    WriteTextFile(staging.path() / "x.txt", version);
    staging.Commit();
  }
  EXPECT_EQ(ReadTextFile(out / "x.txt"), "v3");
  EXPECT_EQ(Entries(dir), 1u) << "only the output remains";
  EXPECT_EQ(Entries(out), 1u) << "no file of an older version is mixed in";
}

TEST(Staging, KillBetweenTheRenamesIsRecoveredByTheNextWriter) {
  const auto dir = test::MakeTempDir("staging_kill");
  const fs::path out = dir / "map";
  // A writer killed after moving the old output aside: no output, only the old one,
  // and its half-written staging folder.
  WriteTextFile(dir / ("map.old." + kDeadPid) / "x.txt", "old");
  WriteTextFile(dir / (".map.staging." + kDeadPid) / "x.txt", "half");
  RecoverStagingLeftovers(out);
  ASSERT_TRUE(fs::exists(out));
  EXPECT_EQ(ReadTextFile(out / "x.txt"), "old");
  EXPECT_EQ(Entries(dir), 1u);

  // The same through the next writer: it recovers at start, then replaces.
  fs::rename(out, dir / ("map.old." + kDeadPid));
  {
    StagingDir staging(out);
    EXPECT_EQ(ReadTextFile(out / "x.txt"), "old") << "recovered before the new version is written";
    WriteTextFile(staging.path() / "x.txt", "new");
    staging.Commit();
  }
  EXPECT_EQ(ReadTextFile(out / "x.txt"), "new");
  EXPECT_EQ(Entries(dir), 1u);
}

TEST(Staging, LeftoversOfRunningWritersAndOtherNamesAreKept) {
  const auto dir = test::MakeTempDir("staging_keep");
  const fs::path out = dir / "map";
  WriteTextFile(out / "x.txt", "current");
  // An .old next to an existing output, of a dead writer: removed.
  WriteTextFile(dir / ("map.old." + kDeadPid) / "x.txt", "older");
  // A running writer's staging folder (this process: alive) and another output's.
  const std::string mine = ".map.staging." + std::to_string(::getppid());
  WriteTextFile(dir / mine / "x.txt", "in progress");
  WriteTextFile(dir / (".mapx.staging." + kDeadPid) / "x.txt", "not ours");
  WriteTextFile(dir / "map.old.notapid" / "x.txt", "not ours");
  RecoverStagingLeftovers(out);
  EXPECT_EQ(ReadTextFile(out / "x.txt"), "current");
  EXPECT_FALSE(fs::exists(dir / ("map.old." + kDeadPid)));
  EXPECT_TRUE(fs::exists(dir / mine));
  EXPECT_TRUE(fs::exists(dir / (".mapx.staging." + kDeadPid)));
  EXPECT_TRUE(fs::exists(dir / "map.old.notapid"));
}

// A writer that replaces the output in a loop, killed at 20 moments: the output is
// always there and one whole version; the next writer cleans up what was left.
TEST(Staging, KilledWritersNeverLeaveAMissingOrMixedOutput) {
  const auto dir = test::MakeTempDir("staging_kills");
  const fs::path out = dir / "map";
  {
    StagingDir first(out);
    for (int f = 0; f < 20; ++f) WriteTextFile(first.path() / (std::to_string(f) + ".txt"), "0");
    first.Commit();
  }
  for (int round = 0; round < 20; ++round) {
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      for (int version = 1;; ++version) {
        StagingDir staging(out);
        for (int f = 0; f < 20; ++f) WriteTextFile(staging.path() / (std::to_string(f) + ".txt"), std::to_string(version));
        staging.Commit();
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(3 + 2 * round));
    ::kill(child, SIGKILL);
    int status = 0;
    ::waitpid(child, &status, 0);
    RecoverStagingLeftovers(out);
    ASSERT_TRUE(fs::is_directory(out)) << "round " << round;
    const std::string version = ReadTextFile(out / "0.txt");
    for (int f = 1; f < 20; ++f) EXPECT_EQ(ReadTextFile(out / (std::to_string(f) + ".txt")), version);
    EXPECT_EQ(Entries(dir), 1u) << "round " << round;
  }
}

}  // namespace
}  // namespace dnd
