#include "tests/test_util.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <atomic>
#include <cstdio>
#include <random>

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

std::string Tail(const std::string& text, size_t max_chars) {
  return text.size() > max_chars ? text.substr(text.size() - max_chars) : text;
}

DndWorld CachedDndWorld(const std::string& name, const std::string& synth_args, const std::string& map_args) {
  namespace fs = std::filesystem;
  DndWorld w;
  const fs::path dnd = DndBinary();
  if (!fs::exists(dnd)) {
    w.skip = "the dnd binary is not built (" + dnd.string() + ")";
    return w;
  }
  const auto stamp = fs::last_write_time(dnd).time_since_epoch().count();
  const fs::path cache = fs::temp_directory_path() / ("dnd_" + name + "_" + std::to_string(::getuid())) /
                         (std::to_string(fs::file_size(dnd)) + "_" + std::to_string(stamp));
  fs::create_directories(cache);
  // One process makes it; parallel test processes wait for it.
  const int lock = ::open((cache / "lock").c_str(), O_CREAT | O_RDWR, 0644);
  if (lock >= 0) ::flock(lock, LOCK_EX);
  w.dataset = cache / "dataset";
  w.map = cache / "map";
  std::string out;
  if (!fs::exists(w.dataset / "query_gt")) {
    const int code = RunCommand(dnd.string() + " synth " + synth_args + " --out " + w.dataset.string(), &out);
    if (code == 3) w.skip = "dnd synth is not implemented yet";
    else if (code != 0) w.fail = "dnd synth failed:\n" + Tail(out);
  }
  if (w.skip.empty() && w.fail.empty() && !fs::exists(w.map / "manifest.json")) {
    const int code = RunCommand(dnd.string() + " map " + map_args + " --input " + (w.dataset / "mapping").string() +
                                    " --out " + w.map.string(),
                                &out);
    if (code == 3) w.skip = "dnd map is not implemented yet";
    else if (code != 0) w.fail = "dnd map failed:\n" + Tail(out);
  }
  if (lock >= 0) ::close(lock);
  return w;
}

bool ChromiumAvailable() { return std::filesystem::exists("/usr/bin/chromium"); }

std::string ChromiumDom(const std::filesystem::path& html_path, std::string* why) {
  if (!ChromiumAvailable()) {
    *why = "/usr/bin/chromium is absent (apt-get install chromium); skipping the browser check";
    return "";
  }
  const auto profile = MakeTempDir("chromium_profile");
  const std::string cmd =
      "timeout 120 /usr/bin/chromium --headless --no-sandbox --disable-gpu --disable-quic --no-first-run "
      "--disable-background-networking --disable-component-update --disable-sync --user-data-dir=" +
      profile.string() + " --dump-dom 'file://" + std::filesystem::absolute(html_path).string() + "' 2>/dev/null";
  std::string dom;
  const int code = RunCommand(cmd, &dom);
  std::filesystem::remove_all(profile);
  if (code != 0) *why = "chromium exited with " + std::to_string(code);
  return dom;
}

}  // namespace dnd::test
