#include "formats/transfer_function.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "base/error.h"
#include "base/value_histogram.h"
#include "tests/support/test_support.h"

namespace kinvis {
namespace {

::testing::AssertionResult contains(const std::string& text, const std::string& part) {
  if (text.find(part) != std::string::npos) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure() << "\"" << text << "\" lacks \"" << part << "\"";
}

TransferFunction threePoints() {
  TransferFunction function;
  function.opacity = {{0.0, 0.0}, {10.0, 0.5}, {30.0, 1.0}};
  return function;
}

struct OpacityCase {
  double value, expected;
};
void PrintTo(const OpacityCase& c, std::ostream* out) {
  *out << "opacityAt(" << c.value << ") = " << c.expected;
}

class TransferOpacityAt : public ::testing::TestWithParam<OpacityCase> {};

TEST_P(TransferOpacityAt, InterpolatesLinearlyAndClamps) {
  EXPECT_NEAR(threePoints().opacityAt(GetParam().value), GetParam().expected, 1e-12)
      << "at value " << GetParam().value;
}

INSTANTIATE_TEST_SUITE_P(Cases, TransferOpacityAt,
                         ::testing::Values(OpacityCase{-5.0, 0.0}, OpacityCase{0.0, 0.0},
                                           OpacityCase{5.0, 0.25}, OpacityCase{10.0, 0.5},
                                           OpacityCase{20.0, 0.75}, OpacityCase{30.0, 1.0},
                                           OpacityCase{1e9, 1.0}));

TEST(TransferFunction, SinglePointIsConstant) {
  TransferFunction function;
  function.opacity = {{3.0, 0.4}};
  EXPECT_DOUBLE_EQ(function.opacityAt(-100.0), 0.4);
  EXPECT_DOUBLE_EQ(function.opacityAt(3.0), 0.4);
  EXPECT_DOUBLE_EQ(function.opacityAt(100.0), 0.4);
}

TEST(TransferFunction, RepeatedValueIsAStepContinuousFromTheRight) {
  TransferFunction function;
  function.opacity = {{0.0, 0.0}, {1.0, 0.2}, {1.0, 0.8}, {2.0, 1.0}};
  EXPECT_DOUBLE_EQ(function.opacityAt(0.5), 0.1);
  EXPECT_DOUBLE_EQ(function.opacityAt(1.0), 0.8);
  EXPECT_DOUBLE_EQ(function.opacityAt(1.5), 0.9);
}

// nonZeroIntervals against maxOpacityOver on random functions with steps, zero stretches and
// non-zero ends: a range meets an interval exactly when the function is non-zero somewhere in
// it, except for ranges that only touch an interval's end and single values (where it may be
// zero between two non-zero stretches).
TEST(TransferFunction, NonZeroIntervalsAreWhereTheOpacityIsNotZero) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> value(0, 20), pick(0, 2), points(1, 7);
  int checked = 0, met = 0;
  for (int trial = 0; trial < 300; ++trial) {
    TransferFunction f;
    const int count = points(rng);
    std::vector<double> values;
    for (int i = 0; i < count; ++i) values.push_back(value(rng));
    std::sort(values.begin(), values.end());
    for (double v : values) f.opacity.push_back({v, pick(rng) == 0 ? 0.0 : 0.5 * pick(rng)});
    const auto intervals = f.nonZeroIntervals();
    for (std::size_t i = 0; i < intervals.size(); ++i) {
      ASSERT_LE(intervals[i][0], intervals[i][1]);
      if (i > 0) {
        ASSERT_LT(intervals[i - 1][1], intervals[i][0]) << "apart, not touching";
      }
    }
    for (double low = -1.5; low < 22; low += 0.5)
      for (double high = low; high < 22; high += 0.5) {
        bool meets = false, touchesOnly = false;
        for (const auto& [from, to] : intervals) {
          meets = meets || (low <= to && high >= from);
          touchesOnly = touchesOnly || high == from || low == to;
        }
        const bool nonZero = f.maxOpacityOver(low, high) > 0;
        if (nonZero) {
          ASSERT_TRUE(meets) << "trial " << trial << " [" << low << ", " << high << "]";
        }
        if (meets && !touchesOnly && low < high) {
          ASSERT_TRUE(nonZero) << "trial " << trial << " [" << low << ", " << high << "]";
        }
        ++checked;
        met += meets;
      }
  }
  EXPECT_GT(met, checked / 10);
  EXPECT_LT(met, checked);
}

TEST(TransferFunction, DefaultForRangeRampsFromFivePercentToTheTop) {
  const TransferFunction function = TransferFunction::defaultForRange(100.0, 300.0);
  EXPECT_DOUBLE_EQ(function.opacityAt(100.0), 0.0);  // the background is transparent
  EXPECT_DOUBLE_EQ(function.opacityAt(110.0), 0.0);
  EXPECT_DOUBLE_EQ(function.opacityAt(205.0), 0.5);
  EXPECT_DOUBLE_EQ(function.opacityAt(300.0), 1.0);
  ASSERT_EQ(function.color.size(), 3u);
  EXPECT_DOUBLE_EQ(function.color[0].value, 100.0);
  EXPECT_DOUBLE_EQ(function.color[1].value, 200.0);
  EXPECT_DOUBLE_EQ(function.color[2].value, 300.0);
  EXPECT_EQ(function.color[0].rgb, (std::array<double, 3>{0.23, 0.299, 0.754}));
  EXPECT_EQ(function.color[1].rgb, (std::array<double, 3>{0.865, 0.865, 0.865}));
  EXPECT_EQ(function.color[2].rgb, (std::array<double, 3>{0.706, 0.016, 0.150}));
}

TEST(TransferFunction, DefaultForConstantRangeIsWellFormed) {
  const TransferFunction function = TransferFunction::defaultForRange(7.0, 7.0);
  ASSERT_EQ(function.opacity.size(), 2u);
  EXPECT_LT(function.opacity[0].value, function.opacity[1].value);
  EXPECT_DOUBLE_EQ(function.opacityAt(7.0), 0.0);
  // It survives its own validation.
  EXPECT_NO_THROW(TransferFunction::fromJson(function.toJson(), "default"));
}

// A CT's three materials, in HU: half air (-1000), 45 % soft tissue (40), 5 % bone (~1000).
// The default must make the bone opaque and leave skin and tissue transparent.
TEST(TransferFunction, DefaultForACtHistogramMakesOnlyTheBoneOpaque) {
  std::mt19937 random(5);
  std::normal_distribution<double> air(-1000, 15), tissue(40, 20), bone(1000, 200);
  std::vector<float> values;
  for (int i = 0; i < 100000; ++i) {
    const int material = i % 20;
    values.push_back(float(material < 10   ? air(random)
                           : material < 19 ? tissue(random)
                                           : bone(random)));
  }
  ValueHistogram histogram;
  histogram.add(values);
  const DefaultTransfer chosen = TransferFunction::defaultForHistogram(histogram);
  EXPECT_EQ(chosen.classes, 3);
  EXPECT_DOUBLE_EQ(chosen.function.opacityAt(-1000), 0.0);
  EXPECT_DOUBLE_EQ(chosen.function.opacityAt(40), 0.0);
  EXPECT_DOUBLE_EQ(chosen.function.opacityAt(150), 0.0);
  EXPECT_DOUBLE_EQ(chosen.function.opacityAt(1000), 1.0);
  EXPECT_NEAR(chosen.opaqueShare, 0.05, 0.01);
  EXPECT_TRUE(contains(chosen.explanation, "opaque above")) << chosen.explanation;
  EXPECT_TRUE(contains(chosen.explanation, "three classes")) << chosen.explanation;
  EXPECT_NO_THROW(TransferFunction::fromJson(chosen.function.toJson(), "default"));
}

// A label image of 0 and 1 is split midway; so is a smooth solid (two values and the ramp of
// its edge between them, whose counts are highest at the ends: no third material).
TEST(TransferFunction, DefaultForTwoValuedDataSplitsBetweenTheValues) {
  ValueHistogram labels;
  std::vector<float> values(9000, 0.0f);
  values.resize(10000, 1.0f);
  labels.add(values);
  const DefaultTransfer label = TransferFunction::defaultForHistogram(labels);
  EXPECT_EQ(label.classes, 2);
  EXPECT_NEAR(label.threshold, 0.5, 0.01);
  EXPECT_DOUBLE_EQ(label.function.opacityAt(1.0), 1.0);
  EXPECT_NEAR(label.opaqueShare, 0.1, 1e-9);

  ValueHistogram solid;
  std::vector<float> edge;
  for (int i = 0; i < 60000; ++i) edge.push_back(0.0f);
  for (int i = 0; i < 20000; ++i) edge.push_back(1000.0f);
  // Values across a tanh edge sampled at even distances: 0.5 (1 - tanh(d)).
  for (int i = -400; i <= 400; ++i)
    for (int copy = 0; copy < 10; ++copy) edge.push_back(float(500 * (1 - std::tanh(i / 100.0))));
  solid.add(edge);
  const DefaultTransfer smooth = TransferFunction::defaultForHistogram(solid);
  EXPECT_EQ(smooth.classes, 2) << smooth.explanation;
  EXPECT_DOUBLE_EQ(smooth.function.opacityAt(0), 0.0);
  EXPECT_DOUBLE_EQ(smooth.function.opacityAt(1000), 1.0);
}

TEST(TransferFunction, DefaultForConstantDataIsWellFormed) {
  ValueHistogram constant;
  constant.add(std::vector<float>(100, 7.0f));
  const DefaultTransfer chosen = TransferFunction::defaultForHistogram(constant);
  EXPECT_DOUBLE_EQ(chosen.function.opacityAt(7.0), 0.0);
  EXPECT_NO_THROW(TransferFunction::fromJson(chosen.function.toJson(), "default"));
}

TEST(TransferFunction, JsonRoundTripIsExact) {
  TransferFunction function;
  function.name = "bone \"CT\" \\ preset";
  function.opacity = {{-1024.0, 0.0}, {1.0 / 3.0, 0.1}, {3071.5, 1.0}};
  function.color = {{-1024.0, {0.1, 0.2, 0.3}}, {3071.5, {1.0, 2.0 / 3.0, 0.0}}};
  const TransferFunction back = TransferFunction::fromJson(function.toJson(), "attr");
  EXPECT_EQ(back.name, function.name);
  ASSERT_EQ(back.opacity.size(), function.opacity.size());
  for (std::size_t i = 0; i < back.opacity.size(); ++i) {
    EXPECT_EQ(back.opacity[i].value, function.opacity[i].value);
    EXPECT_EQ(back.opacity[i].opacity, function.opacity[i].opacity);
  }
  ASSERT_EQ(back.color.size(), function.color.size());
  for (std::size_t i = 0; i < back.color.size(); ++i) {
    EXPECT_EQ(back.color[i].value, function.color[i].value);
    EXPECT_EQ(back.color[i].rgb, function.color[i].rgb);
  }
}

TEST(TransferFunction, JsonFormIsKinvisOwn) {
  TransferFunction function;
  function.name = "n";
  function.opacity = {{0.0, 0.5}};
  function.color = {{1.0, {0.0, 0.5, 1.0}}};
  EXPECT_EQ(function.toJson(), R"({"color":[[1.0,0.0,0.5,1.0]],"name":"n","opacity":[[0.0,0.5]]})");
}

struct BadText {
  const char* name;
  std::string text;
  std::string problem;  // must appear in the message, next to the file name
};
void PrintTo(const BadText& c, std::ostream* out) {
  *out << c.name;
}

class TransferFromJsonRejects : public ::testing::TestWithParam<BadText> {};

TEST_P(TransferFromJsonRejects, WithWhereAndProblem) {
  try {
    TransferFunction::fromJson(GetParam().text, "store.h5:/attr");
    FAIL() << "accepted " << GetParam().text;
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), "store.h5:/attr"));
    EXPECT_TRUE(contains(e.what(), GetParam().problem));
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, TransferFromJsonRejects,
    ::testing::Values(
        BadText{"Syntax", R"({"opacity": [[0, 1]})", "invalid transfer function JSON"},
        BadText{"NotObject", "[1, 2]", "not an object"},
        BadText{"NoOpacity", R"({"name": "x"})", "\"opacity\" is missing"},
        BadText{"EmptyOpacity", R"({"opacity": []})", "has no points"},
        BadText{"OpacityNotList", R"({"opacity": 3})", "\"opacity\" is not a list"},
        BadText{"WrongWidth", R"({"opacity": [[0, 1, 2]]})",
                "\"opacity\" point 0 is not a list of 2"},
        BadText{"NotNumber", R"({"opacity": [[0, "a"]]})", "not a number"},
        BadText{"OutOfRange", R"({"opacity": [[0, 0], [1, 1.5]]})", "\"opacity\" point 1"},
        BadText{"Unsorted", R"({"opacity": [[1, 0], [0, 1]]})", "not sorted"},
        BadText{"Overflow", R"({"opacity": [[1e999, 0]]})", "number overflow"},
        BadText{"BadColor", R"({"opacity": [[0, 0]], "color": [[0, 0, 2, 0]]})",
                "colour component 2"},
        BadText{"NameNotString", R"({"name": 3, "opacity": [[0, 0]]})", "\"name\""}),
    [](const auto& testCase) { return std::string(testCase.param.name); });

// Issue 12: a file of several presets is not read as its first one silently.
TEST(TransferFunction, AParaviewFileOfSeveralPresetsNeedsTheOnesName) {
  testing::ScratchDir dir("transfer-paraview");
  const std::string path = dir.file("presets.json");
  testing::writeFile(path, R"([
    {"Name": "Categories", "IndexedColors": [1, 0, 0, 0, 1, 0]},
    {"Name": "Ramp", "ColorSpace": "Diverging", "NanColor": [1, 1, 0],
     "Points": [0, 0, 0.5, 0,  10, 0.5, 0.5, 0,  20, 1, 0.5, 0],
     "RGBPoints": [0, 0, 0, 1,  20, 1, 0, 0]},
    {"Name": "Later", "Points": [0, 1, 0.5, 0]}
  ])");
  try {
    readTransferFunction(path);
    FAIL() << "several presets read without a name";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("holds 2 presets: Ramp, Later"), std::string::npos)
        << error.what();
    EXPECT_NE(error.hint().find(path + ":NAME"), std::string::npos) << error.what();
  }
  try {
    readTransferFunction(path + ":Nope");
    FAIL() << "a missing preset was read";
  } catch (const InputError& error) {
    EXPECT_NE(std::string(error.what()).find("no preset named \"Nope\""), std::string::npos);
    EXPECT_NE(error.hint().find("Ramp, Later"), std::string::npos) << error.what();
  }
  EXPECT_EQ(readTransferFunction(path + ":Later").name, "Later");
  const TransferFunction function = readTransferFunction(path + ":Ramp");
  EXPECT_EQ(function.name, "Ramp");
  EXPECT_TRUE(function.ignored.empty()) << "ParaView's defaults make a straight curve";
  ASSERT_EQ(function.opacity.size(), 3u);
  EXPECT_DOUBLE_EQ(function.opacityAt(5.0), 0.25);
  EXPECT_DOUBLE_EQ(function.opacityAt(15.0), 0.75);
  ASSERT_EQ(function.color.size(), 2u);
  EXPECT_EQ(function.color[1].rgb, (std::array<double, 3>{1.0, 0.0, 0.0}));
}

TEST(TransferFunction, ParaviewCurveShapesThatAreNotDrawnAreSaid) {
  testing::ScratchDir dir("transfer-paraview-curve");
  const std::string path = dir.file("curve.json");
  testing::writeFile(path, R"({"Name": "Curved", "Points": [0, 0, 0.3, 0.8,  10, 1, 0.5, 0]})");
  const TransferFunction function = readTransferFunction(path);
  EXPECT_NE(function.ignored.find("midpoints and sharpness"), std::string::npos);
  EXPECT_DOUBLE_EQ(function.opacityAt(5.0), 0.5);  // drawn as a straight line
}

TEST(TransferFunction, ColourOnlyParaviewPresetRampsOpacityOverItsRange) {
  testing::ScratchDir dir("transfer-rgb-only");
  const std::string path = dir.file("cool.json");
  testing::writeFile(path, R"({"RGBPoints": [-1, 0, 0, 1,  0, 0.5, 0.5, 0.5,  3, 1, 0, 0]})");
  const TransferFunction function = readTransferFunction(path);
  EXPECT_EQ(function.name, "cool");  // no "Name": the file's stem
  EXPECT_DOUBLE_EQ(function.opacityAt(-2.0), 0.0);
  EXPECT_DOUBLE_EQ(function.opacityAt(1.0), 0.5);
  EXPECT_DOUBLE_EQ(function.opacityAt(3.0), 1.0);
  EXPECT_EQ(function.color.size(), 3u);
}

TEST(TransferFunction, ReadsTextListWithCommentsAndBlankLines) {
  testing::ScratchDir dir("transfer-text");
  const std::string path = dir.file("bone.txt");
  testing::writeFile(path,
                     "# CT bone\n"
                     "\n"
                     "  -1000   0.0   # air\n"
                     "+200 +0.1\r\n"
                     "\t1200, 1.0\n"
                     "# end\n");
  const TransferFunction function = readTransferFunction(path);
  EXPECT_EQ(function.name, "bone");
  ASSERT_EQ(function.opacity.size(), 3u);
  EXPECT_TRUE(function.color.empty());
  EXPECT_DOUBLE_EQ(function.opacityAt(-400.0), 0.05);
  EXPECT_DOUBLE_EQ(function.opacityAt(700.0), 0.55);
}

class TransferFileRejects : public ::testing::TestWithParam<BadText> {};

TEST_P(TransferFileRejects, WithFileAndProblem) {
  testing::ScratchDir dir("transfer-bad");
  const std::string path = dir.file("tf.txt");
  testing::writeFile(path, GetParam().text);
  try {
    readTransferFunction(path);
    FAIL() << "accepted " << GetParam().text;
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), path));
    EXPECT_TRUE(contains(e.what(), GetParam().problem));
    EXPECT_EQ(e.code(), ExitCode::kBadInput);
  }
}

INSTANTIATE_TEST_SUITE_P(
    Cases, TransferFileRejects,
    ::testing::Values(
        BadText{"Empty", "", "empty"}, BadText{"Blank", " \n\t\n", "empty"},
        BadText{"OnlyComments", "# nothing\n\n# here\n", "no points"},
        BadText{"TextNotNumber", "0 0\nabc 0.5\n", "\"abc\" on line 2 is not a number"},
        BadText{"TextPlusMinus", "+-1 0\n", "\"+-1\" on line 1 is not a number"},
        BadText{"TextTrailingJunk", "0 0.5x\n", "\"0.5x\" on line 1 is not a number"},
        BadText{"TextThreeFields", "0 0 1\n", "expected two numbers \"value opacity\" on line 1"},
        BadText{"TextOneField", "\n\n5\n", "on line 3"},
        BadText{"TextOpacityAbove", "0 1.5\n", "opacity 1.5 at line 1 is outside [0, 1]"},
        BadText{"TextOpacityBelow", "0 0\n1 -0.1\n", "at line 2 is outside [0, 1]"},
        BadText{"TextNaN", "nan 0.5\n", "value is NaN at line 1"},
        BadText{"TextInf", "0 0\ninf 1\n", "value is infinite at line 2"},
        BadText{"TextUnsorted", "1 0\n0 1\n", "values are not sorted: 0 at line 2 comes after 1"},
        BadText{"JsonSyntax", "[{\"Points\": [0, 0, 0.5, 0]", "invalid JSON"},
        BadText{"JsonNoPreset", R"([{"Name": "x"}])", "no preset in the list"},
        BadText{"JsonObjectWithoutPoints", R"({"Name": "x"})", "no \"Points\" or \"RGBPoints\""},
        BadText{"JsonNotMultipleOf4", R"({"Points": [0, 0, 0.5, 0, 1]})",
                "\"Points\" has 5 numbers, not a multiple of 4"},
        BadText{"JsonEmptyPoints", R"({"Points": []})", "\"Points\" has no points"},
        BadText{"JsonPointsNotList", R"({"Points": "0 0"})", "not a list of numbers"},
        BadText{"JsonNotNumber", R"({"Points": [0, "a", 0.5, 0]})",
                "\"Points\" element 1 is not a number"},
        BadText{"JsonOpacityOutOfRange", R"({"Name": "P", "Points": [0, 2, 0.5, 0]})",
                "preset \"P\": opacity 2 at \"Points\" element 1 is outside [0, 1]"},
        BadText{"JsonOverflow", R"({"Points": [1e999, 0, 0.5, 0]})", "number overflow"},
        BadText{"JsonUnsorted", R"({"Points": [5, 0, 0.5, 0, 4, 1, 0.5, 0]})",
                "values are not sorted: 4 at \"Points\" element 4 comes after 5"},
        BadText{"JsonRgbNotMultipleOf4", R"({"RGBPoints": [0, 1, 1]})", "not a multiple of 4"},
        BadText{"JsonRgbOutOfRange", R"({"RGBPoints": [0, 0, 1.5, 0]})",
                "colour component 1.5 at \"RGBPoints\" element 2"},
        BadText{"JsonRgbUnsorted", R"({"RGBPoints": [1, 0, 0, 0, 0, 1, 1, 1]})", "not sorted"}),
    [](const auto& testCase) { return std::string(testCase.param.name); });

TEST(TransferFunction, MissingFileIsAnInputError) {
  testing::ScratchDir dir("transfer-missing");
  const std::string path = dir.file("absent.json");
  try {
    readTransferFunction(path);
    FAIL();
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), path));
    EXPECT_TRUE(contains(e.what(), "cannot open"));
  }
}

TEST(TransferFunction, DirectoryIsAnInputError) {
  testing::ScratchDir dir("transfer-dir");
  try {
    readTransferFunction(dir.path().string());
    FAIL();
  } catch (const InputError& e) {
    EXPECT_TRUE(contains(e.what(), dir.path().string()));
    EXPECT_TRUE(contains(e.what(), "directory"));
  }
}

}  // namespace
}  // namespace kinvis
