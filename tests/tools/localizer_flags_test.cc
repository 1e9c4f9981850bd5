// dnd localize, query and serve take the same localiser flags (tools/localizer_cli.h):
// they parse into LocalizerOptions, read the same in every command's --help, and a
// bad value exits 2 naming the flag in each.
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "tests/test_util.h"
#include "tools/number_checks.h"
#include "tools/query_cli.h"

namespace dnd {
namespace {

const std::vector<std::string> kLocalizerFlags = {
    "--seed",      "--max-features", "--query-first-octave", "--min-inliers", "--min-tentative-inliers",
    "--max-error", "--top-k",        "--min-confidence",     "--rival-slide", "--doubled-octave-retry",
    "--rival"};

// The arguments each command requires, pointing nowhere: a run that parses stops at the map.
const std::vector<std::pair<std::string, std::string>> kCommands = {
    {"localize", " --map /nonexistent/map --input /nonexistent/q --out /nonexistent/est.txt"},
    {"query", " --map /nonexistent/map --input /nonexistent/q --out /nonexistent/out"},
    {"serve", " --map /nonexistent/map --port 0"}};

QueryPipelineOptions ParsePipeline(const std::string& args) {
  CLI::App app;
  PipelineFlags flags;
  AddPipelineFlags(&app, &flags);
  app.parse(args, false);
  return PipelineOptionsFromFlags(flags);
}

TEST(LocalizerFlags, QueryAndServeFlagsReachTheLocalizerOptions) {
  const LocalizerOptions set =
      ParsePipeline("--top-k 7 --min-confidence 0.3 --rival-slide 1.5 --no-doubled-octave-retry --no-rival").localizer;
  EXPECT_EQ(set.retrieval.top_k, 7);
  EXPECT_DOUBLE_EQ(set.verification.min_confidence, 0.3);
  EXPECT_DOUBLE_EQ(set.verification.rival_slide_m, 1.5);
  EXPECT_FALSE(set.doubled_octave_retry);
  EXPECT_FALSE(set.verification.find_rival);
  const LocalizerOptions search =
      ParsePipeline(
          "--seed 9 --max-features 500 --query-first-octave -1 --min-inliers 15 --min-tentative-inliers 8 "
          "--max-error 4.5")
          .localizer;
  EXPECT_EQ(search.matching.seed, 9u);
  EXPECT_EQ(search.pose.ransac.seed, 9u);
  EXPECT_EQ(search.features.max_features, 500);
  EXPECT_EQ(search.features.first_octave, -1);
  EXPECT_EQ(search.min_inliers, 15);
  EXPECT_EQ(search.min_tentative_inliers, 8);
  EXPECT_DOUBLE_EQ(search.pose.ransac.max_error, 4.5);

  // Without them, LocalizerOptions' defaults, as dnd localize has them.
  const LocalizerOptions defaults, unset = ParsePipeline("").localizer;
  EXPECT_EQ(unset.retrieval.top_k, defaults.retrieval.top_k);
  EXPECT_DOUBLE_EQ(unset.verification.min_confidence, defaults.verification.min_confidence);
  EXPECT_DOUBLE_EQ(unset.verification.rival_slide_m, defaults.verification.rival_slide_m);
  EXPECT_EQ(unset.doubled_octave_retry, defaults.doubled_octave_retry);
  EXPECT_EQ(unset.verification.find_rival, defaults.verification.find_rival);
  EXPECT_EQ(unset.pose.ransac.seed, defaults.pose.ransac.seed);
  EXPECT_EQ(unset.features.max_features, defaults.features.max_features);
  EXPECT_EQ(unset.features.first_octave, defaults.features.first_octave);
  EXPECT_EQ(unset.min_inliers, defaults.min_inliers);
  EXPECT_EQ(unset.min_tentative_inliers, defaults.min_tentative_inliers);
  EXPECT_DOUBLE_EQ(unset.pose.ransac.max_error, defaults.pose.ransac.max_error);
  EXPECT_TRUE(unset.verification.find_rival);  // on by default: --rival must be able to say so
  EXPECT_TRUE(unset.doubled_octave_retry);

  const LocalizerOptions on = ParsePipeline("--no-rival --rival --doubled-octave-retry").localizer;
  EXPECT_TRUE(on.verification.find_rival);
  EXPECT_TRUE(on.doubled_octave_retry);
}

// A flag's lines in a --help text: from its own line ("  --rival,--no-rival ...",
// not "  --rival-slide") to the next option's.
std::string HelpOf(const std::string& help, const std::string& flag) {
  size_t start = help.find("\n  " + flag);
  while (start != std::string::npos && std::string(" ,").find(help[start + 3 + flag.size()]) == std::string::npos)
    start = help.find("\n  " + flag, start + 1);
  if (start == std::string::npos) return "";
  std::string lines = help.substr(start, help.find("\n  -", start + 1) - start);
  lines.erase(lines.find_last_not_of(" \n") + 1);  // the last option is followed by blank lines
  return lines;
}

TEST(LocalizerFlags, LocalizeQueryAndServeExplainThemAlike) {
  const std::string dnd = test::DndBinary().string();
  std::string localize_help;
  ASSERT_EQ(test::RunCommand(dnd + " localize --help", &localize_help), 0) << test::Tail(localize_help);
  for (const std::string command : {"query", "serve"}) {
    std::string help;
    ASSERT_EQ(test::RunCommand(dnd + " " + command + " --help", &help), 0) << test::Tail(help);
    for (const std::string& flag : kLocalizerFlags) {
      const std::string expected = HelpOf(localize_help, flag);
      ASSERT_FALSE(expected.empty()) << "dnd localize --help lacks " << flag;
      EXPECT_EQ(HelpOf(help, flag), expected) << "dnd " << command << " " << flag;
    }
  }
}

// CLI11 would list "--rival,--no-rival{false}", which reads as "off by default".
TEST(LocalizerFlags, NegatableFlagsShowBothNamesWithoutCli11sValue) {
  const std::string dnd = test::DndBinary().string();
  for (const std::string command : {"localize", "query", "serve"}) {
    std::string help;
    ASSERT_EQ(test::RunCommand(dnd + " " + command + " --help", &help), 0) << test::Tail(help);
    EXPECT_EQ(help.find("{false}"), std::string::npos) << command << ": " << HelpOf(help, "--rival");
    EXPECT_NE(help.find("\n  --rival,--no-rival "), std::string::npos) << command;
    EXPECT_NE(help.find("\n  --doubled-octave-retry,--no-doubled-octave-retry"), std::string::npos) << command;
  }
}

TEST(LocalizerFlags, ABadValueExitsTwoNamingTheFlagInEveryCommand) {
  const std::string dnd = test::DndBinary().string();
  for (const auto& [command, required] : kCommands) {
    for (const std::string bad : {"--min-confidence 2", "--rival-slide -1", "--top-k 0", "--min-inliers 3",
                                  "--query-first-octave 1", "--max-error 0"}) {
      std::string out;
      EXPECT_EQ(test::RunCommand(dnd + " " + command + " " + bad + required, &out), 2) << command << " " << bad;
      const std::string flag = bad.substr(0, bad.find(' '));
      EXPECT_NE(out.find(flag), std::string::npos) << command << " " << bad << ": " << test::Tail(out);
    }
    // Good values parse: the run gets as far as the absent map.
    std::string out;
    EXPECT_NE(test::RunCommand(
                  dnd + " " + command +
                      " --top-k 3 --min-confidence 0 --rival-slide 1 --no-doubled-octave-retry --no-rival" + required,
                  &out),
              0);
    EXPECT_NE(out.find("/nonexistent/map"), std::string::npos) << command << ": " << test::Tail(out);
  }
}

// A refusal says what is wanted in a line, not CLI11's range up to the largest
// double (over 300 digits).
TEST(NumberChecks, RefusalsSayWhatIsWanted) {
  std::string non_negative_text = "-1";
  EXPECT_EQ(NonNegativeNumber()(non_negative_text), "-1 is negative (give 0 or more)");
  for (std::string good : {"0", "2.5", "1e3"}) EXPECT_EQ(NonNegativeNumber()(good), "") << good;
  std::string zero = "0", text = "abc", infinite = "inf";
  EXPECT_EQ(PositiveNumber()(zero), "0 is not positive (give more than 0)");
  EXPECT_EQ(PositiveNumber()(text), "abc is not a number");
  EXPECT_EQ(NonNegativeNumber()(infinite), "inf is not a number");
  std::string positive = "0.001";
  EXPECT_EQ(PositiveNumber()(positive), "");

  std::string out;
  EXPECT_EQ(
      test::RunCommand(test::DndBinary().string() +
                           " localize --map /nonexistent/map --input /nonexistent/q --out /tmp/x --rival-slide -1",
                       &out),
      2);
  EXPECT_NE(out.find("--rival-slide: -1 is negative (give 0 or more)"), std::string::npos) << test::Tail(out);
  EXPECT_LT(out.size(), 200u) << out;
}

}  // namespace
}  // namespace dnd
