#include "tests/test_util.h"

#include <array>
#include <atomic>
#include <cstdio>
#include <random>
#include <sys/wait.h>
#include <unistd.h>

namespace dnd::test {

std::filesystem::path SourceDir() { return DND_SOURCE_DIR; }

std::filesystem::path SharedDataDir() {
  const auto dir = SourceDir().parent_path() / "shared" / "data";
  return std::filesystem::is_directory(dir) ? dir : std::filesystem::path();
}

std::filesystem::path DndBinary() { return DND_BINARY; }

std::filesystem::path MakeTempDir(const std::string& prefix) {
  static std::atomic<int> counter{0};
  const auto dir = std::filesystem::temp_directory_path() /
                   ("dnd_test_" + prefix + "_" + std::to_string(::getpid()) + "_" +
                    std::to_string(counter++));
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  return dir;
}

int RunCommand(const std::string& command, std::string* output) {
  const std::string full = command + " 2>&1";
  FILE* pipe = ::popen(full.c_str(), "r");
  if (!pipe) return -1;
  std::array<char, 4096> buffer;
  std::string text;
  size_t n;
  while ((n = fread(buffer.data(), 1, buffer.size(), pipe)) > 0) text.append(buffer.data(), n);
  const int status = ::pclose(pipe);
  if (output) *output = text;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

}  // namespace dnd::test
