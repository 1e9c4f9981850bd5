// A partitioned `dnd map --partitions 2` of the tiny venue (issue 22), through the
// command: in process, where the merged bundle must hold the single build's images,
// about its points, a retrieval index that finds the images of both parts, localise
// the queries as well and load in `dnd serve`; and through a real one-node Slurm
// cluster (scripts/slurm_local_cluster.sh: munge + slurmctld + slurmd), where the job
// array and the merge job it depends on must give the same bundle byte for byte
// (ctest label "slurm"; skipped without root or the slurm-wlm and munge packages).
#include <gtest/gtest.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <regex>
#include <set>
#include <string>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/fs.h"
#include "datasets/kapture.h"
#include "localize/retrieval.h"
#include "mapping/map_bundle.h"
#include "tests/test_util.h"
#include "tests/tools/child_process.h"
#include "tests/tools/server_test_util.h"  // last: see there

namespace dnd {
namespace {

using Clock = std::chrono::steady_clock;

const test::DndWorld& World() {
  static const test::DndWorld world =
      test::CachedDndWorld("e2e_tiny7", "--preset tiny --seed 7 --threads 2", "--threads 2");
  return world;
}

std::string Dnd() { return test::DndBinary().string(); }

// The partitioned build's command line, minus the scheduler flags.
std::string PartitionedMap(const fs::path& out) {
  return Dnd() + " map --input " + (World().dataset / "mapping").string() + " --out " + out.string() +
         " --partitions 2 --no-venue-segmenter --no-venue-network --threads 2";
}

std::string ReadFile(const fs::path& path) { return fs::exists(path) ? ReadTextFile(path) : std::string(); }

// recall at (0.25 m, 2 deg) of `dnd localize` on `map`.
double Recall(const fs::path& map, const fs::path& dir) {
  std::string out;
  const std::string est = (dir / "est.txt").string(), json = (dir / "pose.json").string();
  const int rc =
      test::RunCommand(Dnd() + " localize --map " + map.string() + " --input " + (World().dataset / "query").string() +
                           " --out " + est + " --threads 2 && " + Dnd() + " eval pose --gt " +
                           (World().dataset / "query_gt").string() + " --est " + est + " --json " + json,
                       &out);
  EXPECT_EQ(rc, 0) << test::Tail(out);
  if (rc != 0) return -1;
  return nlohmann::json::parse(ReadTextFile(json))["recall"]["0.25m_2deg"].get<double>();
}

TEST(PartitionedMap, InProcessMergeLocalisesAsTheSingleBuildAndServes) {
  DND_REQUIRE_WORLD(World());
  const fs::path dir = test::MakeTempDir("dnd_partitioned_map");
  const fs::path merged_dir = dir / "map";
  std::string out;
  ASSERT_EQ(test::RunCommand(PartitionedMap(merged_dir) + " --json " + (dir / "merge.json").string(), &out), 0)
      << test::Tail(out);
  const MapBundle single = MapBundle::Load(World().map);
  const MapBundle merged = MapBundle::Load(merged_dir);

  // Each image once, the same set; the overlap's points once.
  std::set<std::string> single_names, merged_names;
  for (const MapImage& im : single.images) single_names.insert(im.name);
  for (const MapImage& im : merged.images) merged_names.insert(im.name);
  EXPECT_EQ(merged_names, single_names);
  EXPECT_EQ(merged_names.size(), merged.images.size());
  EXPECT_NEAR(static_cast<double>(merged.points.size()), static_cast<double>(single.points.size()),
              0.02 * single.points.size());
  const nlohmann::json report = nlohmann::json::parse(ReadTextFile(dir / "merge.json"));
  EXPECT_GT(report["duplicate_images_removed"].get<int>(), 0);
  EXPECT_GT(report["points_joined"].get<int64_t>(), 1000);
  ASSERT_EQ(merged.info["partitions"]["count"], 2);

  // Each part is a bundle of its own (for a replica that holds one), and the merged
  // retrieval index finds a core image of each part as its own best match.
  const nlohmann::json plan = nlohmann::json::parse(ReadTextFile(dir / "map.parts" / "plan.json"));
  const std::unique_ptr<RetrievalIndex> index = LoadRetrievalIndex(merged);
  ASSERT_EQ(index->NumImages(), static_cast<int>(merged.images.size()));
  for (int part = 0; part < 2; ++part) {
    const MapBundle bundle = MapBundle::Load(dir / "map.parts" / std::to_string(part));
    EXPECT_EQ(bundle.info["partition"]["index"], part);
    const std::string name = plan["parts"][part]["core_images"][0].get<std::string>();
    int merged_index = -1;
    for (size_t i = 0; i < merged.images.size(); ++i)
      if (merged.images[i].name == name) merged_index = static_cast<int>(i);
    ASSERT_GE(merged_index, 0) << name;
    const std::vector<RetrievalMatch> top = index->Query(merged.images[merged_index].descriptors, 1);
    ASSERT_EQ(top.size(), 1u);
    EXPECT_EQ(top[0].image_index, merged_index) << "part " << part << ": " << name;
  }

  // Localisation on the merged map is as good as on the single build (within one of 15 queries).
  const double single_recall = Recall(World().map, dir), merged_recall = Recall(merged_dir, dir);
  std::printf("recall (0.25 m, 2 deg): single %.3f, merged %.3f\n", single_recall, merged_recall);
  EXPECT_GE(merged_recall, single_recall - 0.07);

  // dnd serve loads it unchanged and answers a query.
  test::ChildProcess serve(
      {Dnd(), "serve", "--map", merged_dir.string(), "--cameras", (World().dataset / "query").string(), "--host",
       "127.0.0.1", "--port", "0", "--threads", "2"},
      dir / "serve.out", dir / "serve.err");
  int port = -1;
  const std::regex listening("listening on http://127\\.0\\.0\\.1:([0-9]+)");
  for (const auto end = Clock::now() + std::chrono::seconds(120); Clock::now() < end && port < 0;) {
    std::smatch m;
    const std::string text = serve.Stdout();
    if (std::regex_search(text, m, listening)) port = std::stoi(m[1]);
    if (!serve.Running()) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  ASSERT_GT(port, 0) << test::Tail(serve.Stderr(), 1500);
  // Every answer is a pose or a refusal with its reason, and the merged map
  // registers some of the first queries (the first is refused by the slide rival:
  // 0.14 m off, a rival 0.78 m away re-matches more).
  const Kapture query = ReadKapture(World().dataset / "query");
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(60, 0);
  int registered = 0;
  for (size_t i = 0; i < 3 && i < query.records_camera.size(); ++i) {
    const KaptureRecord& record = query.records_camera[i];
    const auto res = client.Post(("/v1/query?camera=" + record.sensor_id).c_str(),
                                 ReadTextFile(RecordPath(World().dataset / "query", record)), "image/png");
    ASSERT_TRUE(res && res->status == 200) << (res ? res->body.substr(0, 300) : "no answer");
    const nlohmann::json answer = nlohmann::json::parse(res->body);
    if (answer["registered"].get<bool>()) {
      ++registered;
    } else {
      EXPECT_FALSE(answer.value("reason", "").empty()) << res->body.substr(0, 300);
    }
  }
  EXPECT_GE(registered, 2);
  fs::remove_all(dir);
}

// An image-only map partitions too: each part triangulates its images' matches at
// the recording's poses (in the world frame, so the parts need no alignment), and
// the merge joins the points that the overlap's images observe in both parts.
TEST(PartitionedMap, SfmPartsKnownOrUnknownPosesJoinTheirPointsThroughTheOverlap) {
  DND_REQUIRE_WORLD(World());
  const fs::path dir = test::MakeTempDir("dnd_partitioned_sfm");
  const fs::path merged_dir = dir / "map";
  std::string out;
  ASSERT_EQ(test::RunCommand(PartitionedMap(merged_dir) + " --source sfm --json " + (dir / "merge.json").string(),
                             &out),
            0)
      << test::Tail(out);
  const MapBundle merged = MapBundle::Load(merged_dir);
  EXPECT_EQ(merged.info["source"], "sfm");
  EXPECT_EQ(merged.images.size(), MapBundle::Load(World().map).images.size());
  const nlohmann::json report = nlohmann::json::parse(ReadTextFile(dir / "merge.json"));
  // tiny seed 7: 1,651 points, 566 copies joined across the cut (with --mvs, session 18).
  EXPECT_GT(report["points_joined"].get<int64_t>(), 200);
  EXPECT_GT(merged.points.size(), 1000u);
  // A single sfm build of this venue: 0.733 at (0.25 m, 2 deg).
  EXPECT_GE(Recall(merged_dir, dir), 0.6);

  // Unknown poses: each part runs the mapper and is aligned to the recorded positions,
  // so the parts share the world frame and their points join as above. Parts of 27
  // images are small for the mapper (session 18: part 1 registered 19 of 27; recall
  // 0.667 against a single build's 0.867 at (0.25 m, 2 deg)).
  const fs::path unposed_dir = dir / "unposed";
  ASSERT_EQ(test::RunCommand(PartitionedMap(unposed_dir) + " --source sfm --poses unknown --json " +
                                 (dir / "unposed.json").string(),
                             &out),
            0)
      << test::Tail(out);
  const MapBundle unposed = MapBundle::Load(unposed_dir);
  EXPECT_EQ(unposed.info["poses"], "unknown");
  EXPECT_GE(unposed.images.size(), 36u);
  EXPECT_GT(nlohmann::json::parse(ReadTextFile(dir / "unposed.json"))["points_joined"].get<int64_t>(), 100);
  EXPECT_GE(Recall(unposed_dir, dir), 0.5);
  fs::remove_all(dir);
}

TEST(PartitionedMap, RefusesWhatItCannotSplit) {
  DND_REQUIRE_WORLD(World());
  const fs::path dir = test::MakeTempDir("dnd_partitioned_refusals");
  const std::string base = Dnd() + " map --input " + (World().dataset / "mapping").string() + " --out " +
                           (dir / "map").string() + " --no-venue-segmenter --no-venue-network";
  struct Case {
    std::string flags, message;
  } cases[] = {
      {"--partitions 41", "41 partitions for 40 images"},
      {"--partitions 20 --partition-overlap 0", "need at least 3"},
      {"--scheduler slurm", "for partitioned builds"},
      {"--partition-index 0", "needs --partition-plan"},
  };
  for (const Case& c : cases) {
    std::string out;
    EXPECT_EQ(test::RunCommand(base + " " + c.flags, &out), 2) << c.flags << "\n" << test::Tail(out);
    EXPECT_NE(out.find(c.message), std::string::npos) << c.flags << "\n" << test::Tail(out);
  }
  EXPECT_FALSE(fs::exists(dir / "map"));
  std::string out;
  EXPECT_EQ(test::RunCommand(
                Dnd() + " map-merge --in " + (dir / "none").string() + " --out " + (dir / "merged").string(), &out),
            2)
      << test::Tail(out);
  fs::remove_all(dir);
}

// A one-node Slurm cluster of our own under `dir`, stopped when the object goes.
struct LocalSlurm {
  explicit LocalSlurm(const fs::path& dir) : dir(dir) {
    started = test::RunCommand(Script() + " start " + dir.string() + " 2", &log) == 0;
  }
  ~LocalSlurm() { test::RunCommand(Script() + " stop " + dir.string()); }
  static std::string Script() { return (test::SourceDir() / "scripts" / "slurm_local_cluster.sh").string(); }
  std::string Env() const { return "SLURM_CONF=" + (dir / "slurm.conf").string() + " PATH=$PATH:/usr/sbin "; }
  fs::path dir;
  bool started = false;
  std::string log;
};

TEST(PartitionedMapSlurm, JobArrayAndMergeJobGiveTheInProcessBundle) {
  for (const char* tool : {"/usr/sbin/slurmctld", "/usr/sbin/slurmd", "/usr/sbin/munged", "/usr/bin/sbatch"})
    if (!fs::exists(tool)) GTEST_SKIP() << tool << " is missing (apt-get install slurm-wlm munge); skipping";
  if (::geteuid() != 0) GTEST_SKIP() << "a local Slurm cluster needs root (SlurmUser=root); skipping";
  DND_REQUIRE_WORLD(World());
  const fs::path dir = test::MakeTempDir("dnd_slurm_map");
  LocalSlurm slurm(dir / "cluster");
  ASSERT_TRUE(slurm.started) << slurm.log;

  std::string out;
  ASSERT_EQ(test::RunCommand(PartitionedMap(dir / "inprocess"), &out), 0) << test::Tail(out);
  const std::string slurm_map = PartitionedMap(dir / "slurm") + " --scheduler slurm --slurm-cpus 1 --slurm-timeout 100";
  const int rc = test::RunCommand(slurm.Env() + slurm_map, &out);
  ASSERT_EQ(rc, 0) << test::Tail(out) << "\n" << test::Tail(ReadFile(dir / "cluster" / "log" / "slurmctld.log"));
  EXPECT_NE(out.find("submitted to Slurm"), std::string::npos) << test::Tail(out);
  // The jobs ran as Slurm ran them: an array of 2 with a log each, then the merge.
  const std::string script = ReadFile(dir / "slurm.parts" / "slurm" / "parts.sbatch");
  EXPECT_NE(script.find("#SBATCH --array=0-1"), std::string::npos) << script;
  for (const char* log : {"part_0.log", "part_1.log", "merge.log"})
    EXPECT_TRUE(fs::exists(dir / "slurm.parts" / "slurm" / "logs" / log)) << log;
  EXPECT_NE(ReadFile(dir / "slurm.parts" / "slurm" / "logs" / "merge.log").find("dnd map-merge: merged 2 parts"),
            std::string::npos);
  // Slurm changes where the jobs run, not what they compute.
  for (const char* file : {"points.bin", "images.bin", "retrieval.bin"})
    EXPECT_EQ(ReadFile(dir / "slurm" / file), ReadFile(dir / "inprocess" / file)) << file;
  const MapBundle merged = MapBundle::Load(dir / "slurm");
  EXPECT_EQ(merged.info["partitions"]["count"], 2);
  EXPECT_GT(merged.info["merge"]["duplicate_images_removed"].get<int>(), 0);

  // --no-wait: the ids on the last line, the jobs finish on their own.
  ASSERT_EQ(test::RunCommand(slurm.Env() + PartitionedMap(dir / "nowait") + " --scheduler slurm --no-wait", &out), 0)
      << test::Tail(out);
  std::smatch ids;
  ASSERT_TRUE(std::regex_search(out, ids, std::regex("\n([0-9]+) ([0-9]+)\n?$"))) << test::Tail(out);
  for (const auto end = Clock::now() + std::chrono::seconds(100); Clock::now() < end;) {
    std::string queue;
    test::RunCommand(slurm.Env() + "squeue -h -j " + ids[1].str() + "," + ids[2].str(), &queue);
    if (queue.find_first_not_of(" \n") == std::string::npos) break;
    std::this_thread::sleep_for(std::chrono::seconds(1));
  }
  EXPECT_EQ(ReadFile(dir / "nowait" / "points.bin"), ReadFile(dir / "inprocess" / "points.bin"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dnd
