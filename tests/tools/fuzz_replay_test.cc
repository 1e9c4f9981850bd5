// The fuzz corpora, replayed (issue 23): every file under fuzz/corpus/<target>/ goes
// through the target's entry function (fuzz/fuzz_entries.h), which must return or
// throw InputError; never crash, never throw anything else. Deterministic and quick:
// no fuzzing here (bench/fuzz.sh does that), only the stored inputs, and for each a
// few fixed mutations (truncations, a flipped byte) so the replay also covers near
// misses of the seeds.
#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <typeinfo>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/fs.h"
#include "fuzz/fuzz_entries.h"
#include "tests/test_util.h"

namespace dnd {
namespace {

// Runs `entry` on `bytes`; returns "" when it returned or threw InputError, else why.
std::string RunEntry(fuzz::Entry entry, const std::string& bytes) {
  try {
    entry(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
  } catch (const InputError&) {
  } catch (const std::exception& e) {
    return std::string("threw ") + typeid(e).name() + ": " + e.what();
  } catch (...) {
    return "threw a non-std exception";
  }
  return "";
}

TEST(FuzzReplay, EveryCorpusFileReturnsOrThrowsInputError) {
  const fs::path corpus = test::SourceDir() / "fuzz" / "corpus";
  if (!fs::is_directory(corpus)) GTEST_SKIP() << corpus << " is absent";
  const auto start = std::chrono::steady_clock::now();
  int files = 0, runs = 0;
  for (const auto& [name, entry] : fuzz::Targets()) {
    const fs::path dir = corpus / name;
    ASSERT_TRUE(fs::is_directory(dir)) << "no corpus for target " << name;
    std::vector<fs::path> inputs;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file()) inputs.push_back(e.path());
    std::sort(inputs.begin(), inputs.end());
    EXPECT_FALSE(inputs.empty()) << name;
    for (const auto& path : inputs) {
      ++files;
      const std::string bytes = ReadTextFile(path);
      std::vector<std::string> variants = {bytes, "", bytes.substr(0, bytes.size() / 2),
                                           bytes.substr(0, bytes.size() * 9 / 10)};
      for (size_t at : {size_t{7}, bytes.size() / 3, bytes.size() * 2 / 3}) {
        if (at >= bytes.size()) continue;
        std::string flipped = bytes;
        flipped[at] = static_cast<char>(flipped[at] ^ 0x5a);
        variants.push_back(flipped);
      }
      for (size_t v = 0; v < variants.size(); ++v) {
        ++runs;
        EXPECT_EQ(RunEntry(entry, variants[v]), "") << path << " variant " << v;
      }
    }
  }
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("replayed %d corpus files (%d runs) in %.2f s\n", files, runs, took);
  EXPECT_GT(files, 0);
}

// Findings of the fuzz targets whose fault a build without sanitizers does not show
// (undefined behaviour that happened to end in some InputError anyway): each must now
// be refused for its own reason.
TEST(FuzzReplay, FindingsAreRefusedForTheirOwnReason) {
  struct Finding {
    const char* target;
    const char* file;
    const char* why;  // in the InputError's message
  };
  const fs::path corpus = test::SourceDir() / "fuzz" / "corpus";
  if (!fs::is_directory(corpus)) GTEST_SKIP() << corpus << " is absent";
  const Finding findings[] = {
      // "points": 2.2e39 was converted to size_t (UBSan: float-cast-overflow).
      {"map_bundle", "regress_float_point_count", "\"points\" is 2.2"},
  };
  for (const Finding& f : findings) {
    const std::string bytes = ReadTextFile(corpus / f.target / f.file);
    try {
      fuzz::Targets().at(f.target)(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
      ADD_FAILURE() << f.file << " was accepted";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(f.why), std::string::npos) << f.file << ": " << e.what();
    }
  }
}

TEST(FuzzReplay, ArchivesRoundTripAndRefuseEscapingPaths) {
  const std::map<std::string, std::string> files = {{"a.txt", "x\ny"}, {"sensors/b.txt", ""}};
  const std::string packed = fuzz::Pack(files);
  EXPECT_EQ(fuzz::Unpack(reinterpret_cast<const uint8_t*>(packed.data()), packed.size()), files);
  const std::string evil = "--- ../x\nbad\n--- /etc/y\nbad\n--- ok\ngood\n";
  const auto got = fuzz::Unpack(reinterpret_cast<const uint8_t*>(evil.data()), evil.size());
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got.begin()->first, "ok");
}

}  // namespace
}  // namespace dnd
