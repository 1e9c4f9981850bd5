#pragma once
// Shared test helpers: where the project and ../shared are, temp dirs, running dnd.
#include <filesystem>
#include <string>

namespace dnd::test {

std::filesystem::path SourceDir();
// ../shared/data beside the project; empty path when absent (tests then GTEST_SKIP).
std::filesystem::path SharedDataDir();
std::filesystem::path DndBinary();
// A fresh empty directory under the system temp dir, unique per call.
std::filesystem::path MakeTempDir(const std::string& prefix);
// Runs a shell command; returns its exit code; captures stdout+stderr into *output.
int RunCommand(const std::string& command, std::string* output = nullptr);

}  // namespace dnd::test

#define DND_REQUIRE_SHARED_DATA(dir)                                              \
  do {                                                                            \
    if ((dir).empty()) GTEST_SKIP() << "../shared/data is absent; skipping test"; \
  } while (0)
