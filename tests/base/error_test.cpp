#include "base/error.h"

#include <gtest/gtest.h>

#include <string>

namespace kinvis {
namespace {

std::string asFlag(std::string_view option) {
  std::string flag = "--" + std::string(option);
  for (char& c : flag)
    if (c == '.' || c == '_') c = '-';
  return flag;
}

TEST(ErrorMessages, OptionsAreNamedAndEachProgramSpellsThem) {
  const OutputError error("the file already exists", "out.raw", "pass {force} to replace it");
  EXPECT_STREQ(error.what(), "out.raw: the file already exists (pass `force` to replace it)");
  EXPECT_EQ(error.message(asFlag), "out.raw: the file already exists (pass --force to replace it)");
  EXPECT_EQ(error.hint(), "pass {force} to replace it");
  const ResourceError budget("{memory_limit} 1 MiB is too small", "", "raise {cache.budget}");
  EXPECT_EQ(budget.message(asFlag), "--memory-limit 1 MiB is too small (raise --cache-budget)");
}

TEST(ErrorMessages, BracesThatNameNoOptionStayAsTheyAre) {
  // A JSON parser's words, with braces of its own.
  EXPECT_EQ(spellOptions("expected '}' after {\"a\": 1", asFlag), "expected '}' after {\"a\": 1");
  EXPECT_EQ(spellOptions("{Not An Option} and {dims}", asFlag), "{Not An Option} and --dims");
  EXPECT_EQ(spellOptions("unclosed {resume", asFlag), "unclosed {resume");
  EXPECT_EQ(spellOptions("{}", asFlag), "{}");
}

}  // namespace
}  // namespace kinvis
