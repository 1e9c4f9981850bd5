#pragma once
// Shared test helpers: where the project and ../shared are, temp dirs, running dnd,
// a cached synthetic venue made by dnd, headless Chromium. Only the C++ and POSIX
// libraries: every stage's test binary links this file.
#include <cstddef>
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
// The last `max_chars` of a command's output, for failure messages.
std::string Tail(const std::string& text, size_t max_chars = 3000);

// A synthetic venue made by the dnd binary: `dnd synth <synth_args> --out D/dataset`,
// then `dnd map <map_args> --input D/dataset/mapping --out D/map`. Made once and
// cached under the temp dir in "dnd_<name>_<uid>/<binary size>_<binary mtime>" (a
// rebuilt binary makes a new one), so that test processes and reruns share it; a
// file lock makes parallel processes wait for the one making it. `name` must stand
// for the arguments. A skip or failure is a result: see DND_REQUIRE_WORLD.
struct DndWorld {
  std::filesystem::path dataset, map;
  std::string skip;  // non-empty: the binary is not built, or a stage is not implemented (exit 3)
  std::string fail;  // non-empty: a stage failed (with the tail of its output)
};
DndWorld CachedDndWorld(const std::string& name, const std::string& synth_args, const std::string& map_args);

// Whether /usr/bin/chromium is installed (the browser checks skip without it).
bool ChromiumAvailable();
// Renders `html_path` in headless Chromium and returns the DOM it built; "" with a
// reason in *why when Chromium is absent or fails.
std::string ChromiumDom(const std::filesystem::path& html_path, std::string* why);

}  // namespace dnd::test

// Skips while a stage of `world` (a DndWorld) is not built or not implemented; fails
// when one failed.
#define DND_REQUIRE_WORLD(world)                                  \
  do {                                                            \
    if (!(world).skip.empty()) GTEST_SKIP() << (world).skip;      \
    ASSERT_TRUE((world).fail.empty()) << (world).fail;            \
  } while (0)

#define DND_REQUIRE_SHARED_DATA(dir)                                              \
  do {                                                                            \
    if ((dir).empty()) GTEST_SKIP() << "../shared/data is absent; skipping test"; \
  } while (0)
