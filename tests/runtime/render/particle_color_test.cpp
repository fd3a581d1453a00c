#include "runtime/render/particle_color.h"

#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <ostream>
#include <random>
#include <vector>

#include "tests/support/test_support.h"

namespace kinvis {
namespace {

using testing::NameOfCase;

::testing::AssertionResult near(Vec3f actual, Vec3f expected, float tolerance) {
  if (std::abs(actual.x - expected.x) <= tolerance &&
      std::abs(actual.y - expected.y) <= tolerance && std::abs(actual.z - expected.z) <= tolerance)
    return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << actual << " is not within " << tolerance << " of " << expected;
}

Vec3f rgb(const std::array<float, 4>& c) {
  return {c[0], c[1], c[2]};
}
float warmth(Vec3f c) {
  return c.x - c.z;
}  // red minus blue

// A rule set with everything off, for testing one rule at a time.
ColorRules plainRules() {
  ColorRules rules;
  rules.gooch.enabled = false;
  rules.viewHue.enabled = false;
  rules.temporal.enabled = false;
  rules.contrast.enabled = false;
  return rules;
}

// ---------------------------------------------------------------------------------------------
// Colormaps.

TEST(Colormap, ViridisIsMatplotlibs) {
  // matplotlib._cm_listed._viridis_data[0], [128] and [255].
  EXPECT_EQ(colormap(Colormap::kViridis, 0.0f), (Vec3f{0.267004f, 0.004874f, 0.329415f}));
  EXPECT_EQ(colormap(Colormap::kViridis, 1.0f), (Vec3f{0.993248f, 0.906157f, 0.143936f}));
  EXPECT_EQ(kViridisTable[128], (Vec3f{0.127568f, 0.566949f, 0.550556f}));
  EXPECT_TRUE(near(colormap(Colormap::kViridis, 128.0f / 255.0f),
                   Vec3f{0.127568f, 0.566949f, 0.550556f}, 1e-6f));
}

TEST(Colormap, InterpolatesLinearlyBetweenEntries) {
  const Vec3f between = colormap(Colormap::kViridis, 127.5f / 255.0f);
  EXPECT_TRUE(near(between, (kViridisTable[127] + kViridisTable[128]) * 0.5f, 1e-6f));
}

TEST(Colormap, ClampsT) {
  for (Colormap map : {Colormap::kViridis, Colormap::kCoolWarm}) {
    EXPECT_EQ(colormap(map, -3.0f), colormap(map, 0.0f));
    EXPECT_EQ(colormap(map, 7.0f), colormap(map, 1.0f));
    EXPECT_EQ(colormap(map, std::numeric_limits<float>::quiet_NaN()), colormap(map, 0.0f));
    EXPECT_EQ(colormap(map, std::numeric_limits<float>::infinity()), colormap(map, 1.0f));
  }
}

// Moreland's published 33-point float table (t = k / 32), as matplotlib's coolwarm holds it.
struct CoolWarmCase {
  const char* name;
  int k;
  Vec3f expected;
};
void PrintTo(const CoolWarmCase& c, std::ostream* out) {
  *out << c.name;
}

const CoolWarmCase kCoolWarm[] = {
    {"blue_end", 0, {0.2298057f, 0.298717966f, 0.753683153f}},
    {"k4", 4, {0.38301334f, 0.50941904f, 0.917387822f}},
    {"k8", 8, {0.552953156f, 0.688929332f, 0.995375608f}},
    {"white_middle", 16, {0.865395197f, 0.86541021f, 0.865395561f}},
    {"k24", 24, {0.958003065f, 0.602842431f, 0.481775914f}},
    {"k28", 28, {0.869186849f, 0.378313092f, 0.300267182f}},
    {"red_end", 32, {0.705673158f, 0.01555616f, 0.150232812f}},
};

class CoolWarmTable : public ::testing::TestWithParam<CoolWarmCase> {};

TEST_P(CoolWarmTable, MatchesMoreland) {
  const CoolWarmCase& c = GetParam();
  EXPECT_TRUE(
      near(colormap(Colormap::kCoolWarm, static_cast<float>(c.k) / 32.0f), c.expected, 2e-4f));
}

INSTANTIATE_TEST_SUITE_P(Moreland2009, CoolWarmTable, ::testing::ValuesIn(kCoolWarm), NameOfCase());

TEST(Colormap, Names) {
  for (Colormap map : {Colormap::kViridis, Colormap::kCoolWarm})
    EXPECT_EQ(parseColormap(colormapName(map)), map);
  EXPECT_EQ(colormapName(Colormap::kCoolWarm), "cool-warm");
  EXPECT_EQ(parseColormap("jet"), std::nullopt);
}

// ---------------------------------------------------------------------------------------------
// Scalars.

TEST(ScalarColor, PercentileRangeSkipsOutliersAndNonFinite) {
  std::vector<float> values;
  for (int i = 0; i <= 100; ++i) values.push_back(static_cast<float>(i));
  EXPECT_FLOAT_EQ(percentileRange(values).lo, 2.0f);
  EXPECT_FLOAT_EQ(percentileRange(values).hi, 98.0f);
  // Percentiles between order statistics interpolate: 25 % of 0..3 is 0.75.
  const std::vector<float> four{3, 0, 2, 1};
  EXPECT_FLOAT_EQ(percentileRange(four, 25, 50).lo, 0.75f);
  EXPECT_FLOAT_EQ(percentileRange(four, 25, 50).hi, 1.5f);
  values.push_back(std::numeric_limits<float>::quiet_NaN());
  values.push_back(std::numeric_limits<float>::infinity());
  EXPECT_FLOAT_EQ(percentileRange(values).hi, 98.0f);
  EXPECT_FLOAT_EQ(percentileRange(values, 0, 100).hi, 100.0f);
  const std::vector<float> none{std::numeric_limits<float>::quiet_NaN()};
  EXPECT_EQ(percentileRange(none).lo, 0.0f);
  EXPECT_EQ(percentileRange(none).hi, 1.0f);
}

TEST(ScalarColor, NormalizesIntoTheRange) {
  EXPECT_EQ(normalizeScalar(5, {0, 10}), 0.5f);
  EXPECT_EQ(normalizeScalar(-5, {0, 10}), 0.0f);
  EXPECT_EQ(normalizeScalar(50, {0, 10}), 1.0f);
  EXPECT_EQ(normalizeScalar(3, {3, 3}), 0.5f);
  EXPECT_EQ(normalizeScalar(std::numeric_limits<float>::quiet_NaN(), {0, 1}), 0.0f);
  ScalarColorRule rule{Colormap::kCoolWarm, {2, 4}};
  EXPECT_EQ(scalarColor(3, rule), colormap(Colormap::kCoolWarm, 0.5f));
  EXPECT_EQ(scalarColor(100, rule), colormap(Colormap::kCoolWarm, 1.0f));
}

TEST(ScalarColor, SourceFallsBackToBaseWithoutScalars) {
  ColorRules rules = plainRules();
  rules.source = ColorSource::kScalar;
  std::vector<std::array<float, 4>> colors(3, {0, 0, 0, 1});
  computeParticleColors(rules, ColorInputs{}, colors);
  for (const auto& c : colors) EXPECT_EQ(rgb(c), rules.baseColor);
  const std::vector<float> scalar{0, 0.5f, 1};
  ColorInputs inputs;
  inputs.scalar = scalar;
  computeParticleColors(rules, inputs, colors);
  EXPECT_EQ(rgb(colors[0]), colormap(Colormap::kViridis, 0));
  EXPECT_EQ(rgb(colors[2]), colormap(Colormap::kViridis, 1));
}

// ---------------------------------------------------------------------------------------------
// Gooch tone, view hue, velocity.

TEST(GoochTone, WarmFacingTheLightCoolFacingAway) {
  const GoochRule rule;
  const Vec3f base{0.85f, 0.35f, 0.1f};
  const Vec3f light{0, 0, 1};
  const Vec3f warm = goochTone(base, {0, 0, 1}, light, rule);   // N·L = 1
  const Vec3f cool = goochTone(base, {0, 0, -1}, light, rule);  // N·L = -1
  EXPECT_TRUE(near(warm, Vec3f{0.3f, 0.3f, 0} + base * 0.5f, 1e-6f));
  EXPECT_TRUE(near(cool, Vec3f{0, 0, 0.55f} + base * 0.25f, 1e-6f));
  EXPECT_GT(warmth(warm), 0.5f);
  EXPECT_LT(warmth(cool), -0.2f);
  // N·L = 0 is halfway; unnormalised inputs give the same tone.
  EXPECT_TRUE(near(goochTone(base, {3, 0, 0}, {0, 0, 5}, rule), (warm + cool) * 0.5f, 1e-6f));
}

TEST(ViewHue, ShiftsAtMostToThePole) {
  // Hue 40° (orange-yellow) approaching with a 60° allowance stops at the warm pole, 30°.
  const Vec3f orange{1.0f, 2.0f / 3.0f, 0.0f};  // HSV (40°, 1, 1)
  EXPECT_TRUE(near(shiftHueByApproach(orange, 1.0f, 60.0f), Vec3f{1.0f, 0.5f, 0.0f}, 1e-5f));
  // Green (120°) receding half-way with 60° turns 30° toward 210°: hue 150°.
  EXPECT_TRUE(near(shiftHueByApproach({0, 1, 0}, -0.5f, 60.0f), Vec3f{0, 1, 0.5f}, 1e-5f));
  EXPECT_EQ(shiftHueByApproach({0, 1, 0}, 0.0f, 60.0f), (Vec3f{0, 1, 0}));
  // Grey has no hue to shift.
  EXPECT_EQ(shiftHueByApproach({0.4f, 0.4f, 0.4f}, 1.0f, 60.0f), (Vec3f{0.4f, 0.4f, 0.4f}));
}

TEST(ViewHue, TowardTheViewerIsWarmerForEveryHue) {
  for (int degrees = 0; degrees < 360; degrees += 5) {
    // A saturated colour of this hue.
    const float h = static_cast<float>(degrees) / 60.0f;
    const float x = 1.0f - std::abs(std::fmod(h, 2.0f) - 1.0f);
    const Vec3f color = h < 1   ? Vec3f{1, x, 0}
                        : h < 2 ? Vec3f{x, 1, 0}
                        : h < 3 ? Vec3f{0, 1, x}
                        : h < 4 ? Vec3f{0, x, 1}
                        : h < 5 ? Vec3f{x, 0, 1}
                                : Vec3f{1, 0, x};
    const float toward = warmth(shiftHueByApproach(color, 1.0f, 60.0f));
    const float away = warmth(shiftHueByApproach(color, -1.0f, 60.0f));
    EXPECT_GE(toward, warmth(color) - 1e-6f) << degrees << "°";
    EXPECT_LE(away, warmth(color) + 1e-6f) << degrees << "°";
    EXPECT_GT(toward, away) << degrees << "°";
  }
}

TEST(ViewHue, ApproachingParticleIsWarmerInThePipeline) {
  ColorRules rules;  // the defaults, with the view rule on
  rules.viewHue.enabled = true;
  rules.temporal.enabled = false;
  const std::vector<Vec3f> positions{{0, 0, 0}, {0, 0, 0}, {0, 0, 0}};
  const std::vector<Vec3f> normals{{1, 0, 0}, {1, 0, 0}, {1, 0, 0}};
  // The eye is at +z: the first moves toward it, the second away, the third sideways.
  const std::vector<Vec3f> velocities{{0, 0, 2}, {0, 0, -2}, {0, 2, 0}};
  ColorInputs inputs;
  inputs.normals = normals;
  inputs.velocities = velocities;
  inputs.toLight = {0, 1, 1};
  for (bool perspective : {true, false}) {
    inputs.positions = perspective ? std::span<const Vec3f>(positions) : std::span<const Vec3f>();
    inputs.eye = {0, 0, 10};
    inputs.viewDirection = {0, 0, -1};
    std::vector<std::array<float, 4>> colors(3, {0, 0, 0, 1});
    computeParticleColors(rules, inputs, colors);
    EXPECT_GT(warmth(rgb(colors[0])), warmth(rgb(colors[2]))) << perspective;
    EXPECT_GT(warmth(rgb(colors[2])), warmth(rgb(colors[1]))) << perspective;
  }
}

TEST(VelocityColor, AxesMapToPrimaries) {
  EXPECT_EQ(velocityColor({1, 0, 0}), (Vec3f{1, 0.5f, 0.5f}));
  EXPECT_EQ(velocityColor({-4, 0, 0}), (Vec3f{0, 0.5f, 0.5f}));
  EXPECT_EQ(velocityColor({0, 2, 0}), (Vec3f{0.5f, 1, 0.5f}));
  EXPECT_EQ(velocityColor({0, -0.25f, 0}), (Vec3f{0.5f, 0, 0.5f}));
  EXPECT_EQ(velocityColor({0, 0, 3}), (Vec3f{0.5f, 0.5f, 1}));
  EXPECT_EQ(velocityColor({0, 0, -1}), (Vec3f{0.5f, 0.5f, 0}));
  EXPECT_EQ(velocityColor({0, 0, 0}), (Vec3f{0.5f, 0.5f, 0.5f}));
}

// ---------------------------------------------------------------------------------------------
// Temporal smoothing.

// The distance to a constant target after `frames` frames of `dt` from black.
float remainingAfter(int frames, float dt, float smoothing) {
  ColorRules rules = plainRules();
  rules.temporal.enabled = true;
  rules.temporal.smoothing = smoothing;
  rules.baseColor = {1, 1, 1};
  ColorInputs inputs;
  inputs.dt = dt;
  std::vector<std::array<float, 4>> colors(1, {0, 0, 0, 1});
  for (int f = 0; f < frames; ++f) computeParticleColors(rules, inputs, colors);
  return 1.0f - colors[0][0];
}

TEST(TemporalSmoothing, ConvergesGeometricallyAtTheDocumentedRate) {
  const float s = 0.85f;
  for (int n : {1, 2, 5, 20}) {
    // 60 fps: each frame keeps s of the difference.
    EXPECT_NEAR(remainingAfter(n, 1.0f / 60, s), std::pow(s, n), 1e-5f) << n;
    // 30 fps: s^2 per frame, so the same wall-clock time leaves the same difference.
    EXPECT_NEAR(remainingAfter(n, 1.0f / 30, s), std::pow(s, 2 * n), 1e-5f) << n;
  }
  EXPECT_NEAR(remainingAfter(60, 1.0f / 60, s), remainingAfter(24, 1.0f / 24, s), 1e-5f);
  // The documented time constant: -1 / (60 ln s) seconds leaves 1/e.
  const float tau = -1.0f / (60.0f * std::log(s));
  EXPECT_NEAR(tau, 0.1026f, 1e-3f);
  EXPECT_NEAR(smoothingWeight(s, tau), 1.0f - std::exp(-1.0f), 1e-5f);
}

TEST(TemporalSmoothing, FirstFrameAndNewbornTakeTheNewColour) {
  ColorRules rules = plainRules();
  rules.temporal.enabled = true;
  rules.baseColor = {1, 1, 1};
  const std::vector<float> ages{0.5f, 1.0f / 60};  // the second was born this frame
  ColorInputs inputs;
  inputs.dt = 1.0f / 60;
  inputs.ages = ages;
  std::vector<std::array<float, 4>> colors(2, {0, 0, 0, 1});
  computeParticleColors(rules, inputs, colors);
  EXPECT_NEAR(colors[0][0], 0.15f, 1e-5f);
  EXPECT_EQ(colors[1][0], 1.0f);
  inputs.firstFrame = true;
  colors.assign(2, {0, 0, 0, 1});
  computeParticleColors(rules, inputs, colors);
  EXPECT_EQ(colors[0][0], 1.0f);
  EXPECT_EQ(smoothingWeight(0.85f, 0.0f), 1.0f);
}

// ---------------------------------------------------------------------------------------------
// Surface contrast.

TEST(SrgbTransfer, KnownValuesAndRoundTrip) {
  EXPECT_TRUE(near(linearFromSrgb({0, 0.5f, 1}), Vec3f{0, 0.214041f, 1}, 1e-6f));
  EXPECT_TRUE(
      near(linearFromSrgb({0.02f, 0.04045f, 2}), Vec3f{0.02f / 12.92f, 0.0031308f, 1}, 1e-6f));
  for (float v = 0; v <= 1; v += 1.0f / 64)
    EXPECT_TRUE(near(srgbFromLinear(linearFromSrgb({v, v, v})), Vec3f{v, v, v}, 1e-6f)) << v;
}

TEST(SurfaceContrast, MeasuresCie76) {
  EXPECT_NEAR(deltaE({1, 1, 1}, {0, 0, 0}), 100.0f, 0.01f);
  EXPECT_EQ(deltaE({0.3f, 0.6f, 0.9f}, {0.3f, 0.6f, 0.9f}), 0.0f);
  EXPECT_FALSE(contrastsWith({0.8f, 0.8f, 0.8f}, {0.8f, 0.8f, 0.8f}));
  EXPECT_TRUE(contrastsWith({0.0f, 0.0f, 0.6f}, {0.8f, 0.8f, 0.8f}));
  // The paper's warning: two very dark colours differ little even when their hues do.
  EXPECT_FALSE(contrastsWith({0.06f, 0.0f, 0.0f}, {0.0f, 0.0f, 0.06f}));
}

TEST(SurfaceContrast, DefaultsStayVisibleOnTheDefaultSurface) {
  const ColorRules rules;
  const Vec3f surface = rules.contrast.surfaceColor;
  EXPECT_TRUE(contrastsWith(rules.baseColor, surface, rules.contrast.minDeltaE));
  for (float nDotL : {-1.0f, -0.5f, 0.0f, 0.5f, 1.0f}) {
    const Vec3f toned = goochTone(rules.baseColor, {std::sqrt(1 - nDotL * nDotL), 0, nDotL},
                                  {0, 0, 1}, rules.gooch);
    EXPECT_TRUE(contrastsWith(toned, surface, rules.contrast.minDeltaE)) << nDotL;
  }
}

TEST(SurfaceContrast, PushesLighterOnDarkAndDarkerOnLightSurfaces) {
  SurfaceContrastRule light;
  light.surfaceColor = {0.8f, 0.8f, 0.8f};
  const Vec3f onLight = keepContrast({0.8f, 0.8f, 0.8f}, light);
  EXPECT_LT(onLight.x, 0.8f);
  EXPECT_GE(deltaE(onLight, light.surfaceColor), light.minDeltaE);
  EXPECT_LT(deltaE(onLight, light.surfaceColor), light.minDeltaE + 0.1f);  // just enough

  SurfaceContrastRule dark;
  dark.surfaceColor = {0.1f, 0.05f, 0.05f};
  const Vec3f onDark = keepContrast({0.05f, 0.05f, 0.12f}, dark);
  EXPECT_GT(onDark.x, 0.1f);
  EXPECT_GE(deltaE(onDark, dark.surfaceColor), dark.minDeltaE);
  // A colour that already contrasts is left alone.
  EXPECT_EQ(keepContrast({0, 0, 1}, light), (Vec3f{0, 0, 1}));
}

TEST(SurfaceContrast, EveryColourWrittenContrasts) {
  ColorRules rules = plainRules();
  rules.contrast.enabled = true;
  rules.temporal.enabled = true;
  rules.source = ColorSource::kScalar;
  rules.scalar.colormap = Colormap::kCoolWarm;  // its white middle is near the grey surface
  std::vector<float> scalar;
  for (int i = 0; i <= 64; ++i) scalar.push_back(static_cast<float>(i) / 64);
  ColorInputs inputs;
  inputs.scalar = scalar;
  inputs.dt = 1.0f / 60;
  std::vector<std::array<float, 4>> colors(scalar.size(), {0.8f, 0.8f, 0.8f, 1});
  for (int frame = 0; frame < 3; ++frame) {
    computeParticleColors(rules, inputs, colors);
    for (const auto& c : colors)
      EXPECT_TRUE(contrastsWith(rgb(c), rules.contrast.surfaceColor, rules.contrast.minDeltaE));
  }
}

// The rule decides most colours from L* alone (ΔE >= |ΔL*|), and most of those from their
// luminance against the luminances where |ΔL*| is the threshold: it must leave a colour alone
// exactly when the full CIE76 distance says it contrasts, over the colour cube and on greys a
// float ulp apart across those luminances, for light, dark and saturated surfaces and several
// thresholds.
TEST(SurfaceContrast, LeavesAColourAloneExactlyWhenItsFullDeltaEContrasts) {
  int alone = 0, moved = 0;
  for (const Vec3f surface : {Vec3f{0.8f, 0.8f, 0.8f}, Vec3f{0.5f, 0.5f, 0.5f},
                              Vec3f{0.1f, 0.05f, 0.05f}, Vec3f{0.2f, 0.5f, 0.9f}})
    for (const float minDeltaE : {10.0f, 20.0f, 40.0f}) {
      SurfaceContrastRule rule;
      rule.surfaceColor = surface;
      rule.minDeltaE = minDeltaE;
      for (int r = 0; r <= 16; ++r)
        for (int g = 0; g <= 16; ++g)
          for (int b = 0; b <= 16; ++b) {
            const Vec3f c{r / 16.0f, g / 16.0f, b / 16.0f};
            const bool contrasts = contrastsWith(c, surface, minDeltaE);
            EXPECT_EQ(keepContrast(c, rule) == c, contrasts) << c.x << " " << c.y << " " << c.z;
            ++(contrasts ? alone : moved);
          }
      // The greys where ΔE crosses the threshold, found by bisection from black and from white
      // towards the surface's grey level, and the 64 floats on each side of each.
      const float level = 0.2126f * surface.x + 0.7152f * surface.y + 0.0722f * surface.z;
      for (const float end : {0.0f, 1.0f}) {
        if (!contrastsWith({end, end, end}, surface, minDeltaE)) continue;
        float far = end, near = level;  // contrasts at far, not (or less) towards near
        for (int i = 0; i < 40; ++i) {
          const float mid = 0.5f * (far + near);
          (contrastsWith({mid, mid, mid}, surface, minDeltaE) ? far : near) = mid;
        }
        float g = far;
        for (int i = 0; i < 64; ++i) g = std::nextafter(g, near);
        for (int i = 0; i < 128; ++i, g = std::nextafter(g, far)) {
          const Vec3f c{g, g, g};
          const bool contrasts = contrastsWith(c, surface, minDeltaE);
          EXPECT_EQ(keepContrast(c, rule) == c, contrasts) << "grey " << g;
          ++(contrasts ? alone : moved);
        }
      }
    }
  EXPECT_GT(alone, 1000);
  EXPECT_GT(moved, 1000);
}

// ---------------------------------------------------------------------------------------------
// The whole pipeline.

struct RandomParticles {
  std::vector<Vec3f> normals, velocities, positions;
  std::vector<float> scalar, ages;
  std::vector<std::array<float, 4>> previous;
  explicit RandomParticles(std::size_t n, unsigned seed) {
    std::mt19937 random(seed);
    std::uniform_real_distribution<float> unit(-1, 1);
    auto vector = [&] { return Vec3f{unit(random), unit(random), unit(random)}; };
    for (std::size_t i = 0; i < n; ++i) {
      normals.push_back(vector());
      velocities.push_back(vector());
      positions.push_back(vector() * 3.0f);
      scalar.push_back(unit(random) * 5);
      ages.push_back(unit(random) * 0.5f + 1.5f);
      previous.push_back({0.5f + 0.5f * unit(random), 0.5f + 0.5f * unit(random),
                          0.5f + 0.5f * unit(random), 0.5f + 0.5f * unit(random)});
    }
  }
  ColorInputs inputs() const {
    ColorInputs in;
    in.normals = normals;
    in.velocities = velocities;
    in.positions = positions;
    in.scalar = scalar;
    in.ages = ages;
    in.toLight = {1, 2, 3};
    in.eye = {0, 0, 10};
    in.dt = 1.0f / 45;
    return in;
  }
};

ColorRules everyRule() {
  ColorRules rules;
  rules.source = ColorSource::kScalar;
  rules.scalar.range = {-4, 4};
  rules.viewHue.enabled = true;
  return rules;
}

TEST(ParticleColors, ComposesTheRulesInTheDocumentedOrder) {
  const RandomParticles p(200, 1);
  const ColorRules rules = everyRule();
  const ColorInputs inputs = p.inputs();
  std::vector<std::array<float, 4>> colors = p.previous;
  computeParticleColors(rules, inputs, colors);
  const float w = smoothingWeight(rules.temporal.smoothing, inputs.dt);
  for (std::size_t i = 0; i < colors.size(); ++i) {
    Vec3f c = scalarColor(p.scalar[i], rules.scalar);             // 1. source
    c = goochTone(c, p.normals[i], inputs.toLight, rules.gooch);  // 2. Gooch
    const float approach = dot(normalize(p.velocities[i]), normalize(inputs.eye - p.positions[i]));
    c = shiftHueByApproach(c, approach, rules.viewHue.maxShift);  // 3. view hue
    const Vec3f previous = rgb(p.previous[i]);
    c = previous * (1 - w) + c * w;       // 4. smoothing
    c = keepContrast(c, rules.contrast);  // 5. contrast
    EXPECT_TRUE(near(rgb(colors[i]), c, 1e-5f)) << i;
    EXPECT_EQ(colors[i][3], p.previous[i][3]) << "alpha is the caller's";
  }
}

TEST(ParticleColors, DeterministicAndIndependentOfThreading) {
  const RandomParticles p(20000, 2);
  const ColorRules rules = everyRule();
  std::vector<std::array<float, 4>> serial = p.previous;
  std::vector<std::array<float, 4>> threaded = p.previous;
  std::vector<std::array<float, 4>> again = p.previous;
  computeParticleColors(rules, p.inputs(), serial, false);
  computeParticleColors(rules, p.inputs(), threaded, true, 256);
  computeParticleColors(rules, p.inputs(), again, true, 256);
  EXPECT_EQ(serial, threaded);
  EXPECT_EQ(threaded, again);
}

TEST(ParticleColors, ResultsStayInTheUnitCube) {
  const RandomParticles p(2000, 3);
  ColorRules rules = everyRule();
  rules.gooch.alpha = 1;  // channels up to 1.55 before clamping
  rules.gooch.beta = 1;
  for (ColorSource source : {ColorSource::kBase, ColorSource::kScalar, ColorSource::kVelocity}) {
    rules.source = source;
    std::vector<std::array<float, 4>> colors = p.previous;
    computeParticleColors(rules, p.inputs(), colors);
    for (const auto& c : colors)
      for (int k = 0; k < 3; ++k) {
        EXPECT_GE(c[k], 0.0f);
        EXPECT_LE(c[k], 1.0f);
      }
  }
}

TEST(ParticleColorsDeathTest, MissingInputIsABug) {
  const ColorRules rules;  // Gooch tone needs normals
  std::vector<std::array<float, 4>> colors(4, {0, 0, 0, 1});
  EXPECT_DEATH(computeParticleColors(rules, ColorInputs{}, colors, false), "normals");
}

}  // namespace
}  // namespace kinvis
