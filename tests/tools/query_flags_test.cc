// One name per option across commands: the query paths' person-mask source is
// --masks, as in dnd depth; --occluders, its former name, still works but is hidden.
#include <string>

#include <gtest/gtest.h>

#include "tests/test_util.h"
#include "tools/query_cli.h"

namespace dnd {
namespace {

TEST(QueryFlags, MasksIsTheNameOccludersAHiddenDeprecatedAlias) {
  const std::string dnd = test::DndBinary().string();
  std::string help;
  ASSERT_EQ(test::RunCommand(dnd + " query --help", &help), 0) << test::Tail(help);
  EXPECT_NE(help.find("--masks TEXT"), std::string::npos) << test::Tail(help);
  EXPECT_EQ(help.find("--occluders TEXT"), std::string::npos) << "the alias is listed as an option";
  EXPECT_NE(help.find("--occluders, its former name"), std::string::npos) << "the alias is not mentioned";
  // The alias is parsed and checked like --masks: a bad value is refused by the
  // parser, a good one gets as far as the (absent) map.
  const std::string absent = " --map /nonexistent/map --input /nonexistent/q --out /nonexistent/out";
  for (const std::string flag : {"--masks", "--occluders"}) {
    std::string out;
    EXPECT_NE(test::RunCommand(dnd + " query " + flag + " bogus" + absent, &out), 0);
    EXPECT_NE(out.find("bogus"), std::string::npos) << flag << ": " << test::Tail(out);
    EXPECT_NE(test::RunCommand(dnd + " query " + flag + " none" + absent, &out), 0);
    EXPECT_EQ(out.find("not a valid option"), std::string::npos) << flag << ": " << test::Tail(out);
    EXPECT_EQ(out.find("extra"), std::string::npos) << flag << ": " << test::Tail(out);
    EXPECT_NE(out.find("/nonexistent/map"), std::string::npos) << flag << ": " << test::Tail(out);
  }
}

// --verify-masks unset leaves the choice to the map (image-only maps verify the
// shipped segmenter's people, QueryPipelineOptions::image_only_verify_masks); given,
// even as 0, it is the caller's on every map.
TEST(QueryFlags, VerifyMasksUnsetIsAutoGivenIsTheCallers) {
  PipelineFlags flags;
  QueryPipelineOptions options = PipelineOptionsFromFlags(flags);
  EXPECT_EQ(options.depth.completion.people.verification.min_inconsistent, 0.0);
  EXPECT_GT(options.image_only_verify_masks, 0.0);
  for (const double given : {0.0, 0.35}) {
    flags.verify_masks = given;
    options = PipelineOptionsFromFlags(flags);
    EXPECT_EQ(options.depth.completion.people.verification.min_inconsistent, given);
    EXPECT_LT(options.image_only_verify_masks, 0.0);
  }
  CLI::App app;
  PipelineFlags parsed;
  AddPipelineFlags(&app, &parsed);
  app.parse(std::vector<std::string>{"0.2", "--verify-masks"});  // CLI11 takes the arguments reversed
  ASSERT_TRUE(parsed.verify_masks.has_value());
  EXPECT_EQ(*parsed.verify_masks, 0.2);
}

}  // namespace
}  // namespace dnd
