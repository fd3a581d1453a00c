#include "formats/header_text.h"

#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "base/error.h"
#include "tests/support/test_support.h"

namespace kinvis::header_text {
namespace {

struct IntegerCase {
  const char* text;
  std::optional<std::int64_t> expected;
};
void PrintTo(const IntegerCase& c, std::ostream* out) {
  *out << '"' << c.text << '"';
}

class ParseIntegerTest : public ::testing::TestWithParam<IntegerCase> {};

TEST_P(ParseIntegerTest, ParsesTheWholeTextOrNothing) {
  EXPECT_EQ(parseInteger(GetParam().text), GetParam().expected);
}

INSTANTIATE_TEST_SUITE_P(
    Cases, ParseIntegerTest,
    ::testing::Values(IntegerCase{"42", 42}, IntegerCase{"  -7\t", -7}, IntegerCase{"+3", 3},
                      IntegerCase{"9223372036854775807", INT64_MAX},
                      IntegerCase{"9223372036854775808", std::nullopt},
                      IntegerCase{"", std::nullopt}, IntegerCase{"+", std::nullopt},
                      IntegerCase{"++3", std::nullopt}, IntegerCase{"3 4", std::nullopt},
                      IntegerCase{"3.0", std::nullopt}, IntegerCase{"0x10", std::nullopt}));

struct RealCase {
  const char* text;
  std::optional<double> real;        // parseReal; NaN compares by isnan
  std::optional<double> finiteReal;  // parseFiniteReal
};
void PrintTo(const RealCase& c, std::ostream* out) {
  *out << '"' << c.text << '"';
}

class ParseRealTest : public ::testing::TestWithParam<RealCase> {};

TEST_P(ParseRealTest, AcceptsNonFiniteOnlyWhereAsked) {
  const RealCase& c = GetParam();
  const auto real = parseReal(c.text);
  ASSERT_EQ(real.has_value(), c.real.has_value());
  if (real && std::isnan(*c.real)) {
    EXPECT_TRUE(std::isnan(*real));
  } else if (real) {
    EXPECT_EQ(*real, *c.real);
  }
  EXPECT_EQ(parseFiniteReal(c.text), c.finiteReal);
}

INSTANTIATE_TEST_SUITE_P(Cases, ParseRealTest,
                         ::testing::Values(RealCase{"1.5", 1.5, 1.5},
                                           RealCase{" +2e3 ", 2000.0, 2000.0},
                                           RealCase{"-0.25", -0.25, -0.25},
                                           RealCase{"nan", NAN, std::nullopt},
                                           RealCase{"inf", INFINITY, std::nullopt},
                                           RealCase{"-inf", -INFINITY, std::nullopt},
                                           RealCase{"1e999", std::nullopt, std::nullopt},
                                           RealCase{"1.5mm", std::nullopt, std::nullopt},
                                           RealCase{"", std::nullopt, std::nullopt}));

TEST(HeaderTextTest, TrimsAndSplitsOnEveryBlank) {
  EXPECT_EQ(trim(" \t\r\n\f\va b\v\f\n\r\t "), "a b");
  EXPECT_EQ(trim("   "), "");
  EXPECT_EQ(splitWords("  unsigned\tShort \r\n int "),
            (std::vector<std::string_view>{"unsigned", "Short", "int"}));
  EXPECT_TRUE(splitWords(" \t ").empty());
  EXPECT_EQ(normalizedWords("  Unsigned   SHORT\tint "), "unsigned short int");
  EXPECT_EQ(lowercase("MET_Float"), "met_float");
  EXPECT_EQ(uppercase("vx"), "VX");
}

TEST(HeaderTextTest, QuoteHidesControlBytesAndCutsLongText) {
  EXPECT_EQ(quote("abc"), "\"abc\"");
  EXPECT_EQ(quote(std::string_view("a\0\x7f\n", 4)), "\"a???\"");
  const std::string quoted = quote(std::string(100, 'x'));
  EXPECT_EQ(quoted, "\"" + std::string(60, 'x') + "...\"");
}

TEST(HeaderTextTest, ReadFilePrefixReadsAtMostTheLimit) {
  const testing::ScratchDir dir("header-text");
  testing::writeFile(dir.file("a.txt"), "0123456789");
  EXPECT_EQ(readFilePrefix(dir.file("a.txt"), 4), "0123");
  EXPECT_EQ(readFilePrefix(dir.file("a.txt"), 100), "0123456789");
  try {
    readFilePrefix(dir.file("missing.txt"), 4);
    FAIL() << "no error for a missing file";
  } catch (const InputError& error) {
    EXPECT_EQ(error.where(), dir.file("missing.txt"));
    EXPECT_NE(error.problem().find("cannot open"), std::string::npos) << error.problem();
  }
}

TEST(HeaderTextTest, DataFilesResolveBesideTheHeader) {
  EXPECT_EQ(besideHeader("/data/scan/head.nhdr", "head.raw"), "/data/scan/head.raw");
  EXPECT_EQ(besideHeader("/data/scan/head.nhdr", "../raw/head.raw"), "/data/scan/../raw/head.raw");
  EXPECT_EQ(besideHeader("/data/scan/head.nhdr", "/elsewhere/head.raw"), "/elsewhere/head.raw");
  EXPECT_EQ(besideHeader("head.nhdr", "head.raw"), "head.raw");
  const testing::ScratchDir dir("header-text-data");
  testing::writeFile(dir.file("v.raw"), "x");
  EXPECT_TRUE(isRegularFile(dir.file("v.raw")));
  EXPECT_FALSE(isRegularFile(dir.file("none.raw")));
  EXPECT_FALSE(isRegularFile(dir.path().string()));
}

TEST(HeaderTextTest, TrailingDataOffsetCountsBackFromTheEnd) {
  const testing::ScratchDir dir("header-text-trailing");
  testing::writeFile(dir.file("v.raw"), std::string(100, 'x'));
  EXPECT_EQ(trailingDataOffset(dir.file("v.raw"), 10, 64), 36u);
  EXPECT_EQ(trailingDataOffset(dir.file("v.raw"), 0, 100), 0u);
  try {
    trailingDataOffset(dir.file("v.raw"), 40, 64);
    FAIL() << "no error when the voxels do not fit after the header";
  } catch (const InputError& error) {
    EXPECT_EQ(error.problem(),
              "the data file has 100 bytes, fewer than the 64 bytes of voxels the header "
              "describes");
  }
}

}  // namespace
}  // namespace kinvis::header_text
