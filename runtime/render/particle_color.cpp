#include "runtime/render/particle_color.h"

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <vector>

#include "base/check.h"
#include "runtime/particles/particle_rules.h"

namespace kinvis {
namespace {

Vec3f clamp01(Vec3f c) {
  return {std::clamp(c.x, 0.0f, 1.0f), std::clamp(c.y, 0.0f, 1.0f), std::clamp(c.z, 0.0f, 1.0f)};
}

Vec3f mix(Vec3f a, Vec3f b, float t) {
  return a * (1.0f - t) + b * t;
}

// t in [0, 1] (NaN reads as 0) to a position in a table of `size` samples, linearly
// interpolated.
template <std::size_t size>
Vec3f sampleTable(const std::array<Vec3f, size>& table, float t) {
  if (!(t > 0.0f)) return table.front();
  if (t >= 1.0f) return table.back();
  const float x = t * static_cast<float>(size - 1);
  const auto i = std::min(static_cast<std::size_t>(x), size - 2);
  return mix(table[i], table[i + 1], x - static_cast<float>(i));
}

// ---------------------------------------------------------------------------------------------
// CIELAB (D65) and Moreland's Msh (M = |Lab|, s = acos(L / M), h = atan2(b, a)), in double: the
// cool-warm table is built once from them, and ΔE needs them per particle only near the
// surface colour.

struct Lab {
  double l, a, b;
};
constexpr double kWhite[3] = {0.95047, 1.0, 1.08883};

double srgbToLinear(double c) {
  return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4);
}
double linearToSrgb(double c) {
  return c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
}
double labF(double t) {
  return t > 0.008856 ? std::cbrt(t) : 7.787 * t + 16.0 / 116.0;
}
double labFInverse(double t) {
  return t > 0.206893 ? t * t * t : (t - 16.0 / 116.0) / 7.787;
}

// sRGB decoding sampled at 1024 intervals and interpolated (error below 1e-6): the contrast
// rule converts every particle's colour, and std::pow dominated its cost.
float srgbToLinearFast(float c) {
  static const std::array<float, 1025> table = [] {
    std::array<float, 1025> samples;
    for (std::size_t i = 0; i < samples.size(); ++i)
      samples[i] = static_cast<float>(srgbToLinear(static_cast<double>(i) / 1024));
    return samples;
  }();
  const float x = std::clamp(c, 0.0f, 1.0f) * 1024.0f;
  const auto i = std::min(static_cast<std::size_t>(x), std::size_t{1023});
  return table[i] + (table[i + 1] - table[i]) * (x - static_cast<float>(i));
}

// rgbToLab in its steps, for the contrast rule, which often needs L* alone: the linear
// channels, labF of each of X, Y, Z over the white point's, and L*a*b* from those.
struct LinearRgb {
  double r, g, b;
};
LinearRgb linearRgb(Vec3f rgb) {
  return {srgbToLinearFast(rgb.x), srgbToLinearFast(rgb.y), srgbToLinearFast(rgb.z)};
}
double labFx(LinearRgb c) {
  return labF((0.4124 * c.r + 0.3576 * c.g + 0.1805 * c.b) / kWhite[0]);
}
// Y over the white point's.
double relativeLuminance(LinearRgb c) {
  return (0.2126 * c.r + 0.7152 * c.g + 0.0722 * c.b) / kWhite[1];
}
double labFy(LinearRgb c) {
  return labF(relativeLuminance(c));
}
double labFz(LinearRgb c) {
  return labF((0.0193 * c.r + 0.1192 * c.g + 0.9505 * c.b) / kWhite[2]);
}
double lightnessOf(double fy) {
  return 116.0 * fy - 16.0;
}
Lab labOf(double fx, double fy, double fz) {
  return {lightnessOf(fy), 500.0 * (fx - fy), 200.0 * (fy - fz)};
}

Lab rgbToLab(Vec3f rgb) {
  const LinearRgb c = linearRgb(rgb);
  return labOf(labFx(c), labFy(c), labFz(c));
}

Vec3f labToRgb(Lab lab) {
  const double fy = (lab.l + 16.0) / 116.0;
  const double fx = fy + lab.a / 500.0, fz = fy - lab.b / 200.0;
  const double x = kWhite[0] * labFInverse(fx), y = kWhite[1] * labFInverse(fy),
               z = kWhite[2] * labFInverse(fz);
  const double r = 3.2406 * x - 1.5372 * y - 0.4986 * z;
  const double g = -0.9689 * x + 1.8758 * y + 0.0415 * z;
  const double b = 0.0557 * x - 0.2040 * y + 1.0570 * z;
  return clamp01({static_cast<float>(linearToSrgb(r)), static_cast<float>(linearToSrgb(g)),
                  static_cast<float>(linearToSrgb(b))});
}

struct Msh {
  double m, s, h;
};
Lab mshToLab(Msh c) {
  return {c.m * std::cos(c.s), c.m * std::sin(c.s) * std::cos(c.h),
          c.m * std::sin(c.s) * std::sin(c.h)};
}

// Moreland 2009, §5: the hue of an unsaturated end point is spun toward the saturated one so
// the map does not bend in hue next to white.
double adjustHue(Msh saturated, double unsaturatedM) {
  if (saturated.m >= unsaturatedM) return saturated.h;
  const double spin = saturated.s *
                      std::sqrt(unsaturatedM * unsaturatedM - saturated.m * saturated.m) /
                      (saturated.m * std::sin(saturated.s));
  return saturated.h > -std::numbers::pi / 3 ? saturated.h + spin : saturated.h - spin;
}

// Moreland 2009, §5 "interpolateColor": two saturated, distinct hues meet at white, M = 88.
Msh interpolateMsh(Msh a, Msh b, double t) {
  if (a.s > 0.05 && b.s > 0.05 && std::abs(a.h - b.h) > std::numbers::pi / 3) {
    const double white = std::max({a.m, b.m, 88.0});
    if (t < 0.5) {
      b = {white, 0, 0};
      t *= 2;
    } else {
      a = {white, 0, 0};
      t = 2 * t - 1;
    }
  }
  if (a.s < 0.05 && b.s > 0.05)
    a.h = adjustHue(b, a.m);
  else if (b.s < 0.05 && a.s > 0.05)
    b.h = adjustHue(a, b.m);
  return {(1 - t) * a.m + t * b.m, (1 - t) * a.s + t * b.s, (1 - t) * a.h + t * b.h};
}

// 257 samples, so Moreland's 33 published points (t = k / 32) fall on samples.
const std::array<Vec3f, 257>& coolWarmTable() {
  static const std::array<Vec3f, 257> table = [] {
    std::array<Vec3f, 257> samples;
    constexpr Msh kBlue{80, 1.08, -1.1}, kRed{80, 1.08, 0.5};
    for (std::size_t i = 0; i < samples.size(); ++i)
      samples[i] = labToRgb(mshToLab(interpolateMsh(kBlue, kRed, static_cast<double>(i) / 256)));
    return samples;
  }();
  return table;
}

// ---------------------------------------------------------------------------------------------
// HSV with h in degrees [0, 360), s and v in [0, 1].

Vec3f rgbToHsv(Vec3f c) {
  const float maximum = std::max({c.x, c.y, c.z});
  const float minimum = std::min({c.x, c.y, c.z});
  const float chroma = maximum - minimum;
  float h = 0;
  if (chroma > 0) {
    if (maximum == c.x)
      h = 60.0f * std::fmod((c.y - c.z) / chroma + 6.0f, 6.0f);
    else if (maximum == c.y)
      h = 60.0f * ((c.z - c.x) / chroma + 2.0f);
    else
      h = 60.0f * ((c.x - c.y) / chroma + 4.0f);
  }
  return {h, maximum > 0 ? chroma / maximum : 0.0f, maximum};
}

Vec3f hsvToRgb(Vec3f hsv) {
  const float chroma = hsv.z * hsv.y;
  const float h = std::fmod(hsv.x, 360.0f) / 60.0f;
  const float x = chroma * (1.0f - std::abs(std::fmod(h, 2.0f) - 1.0f));
  const float m = hsv.z - chroma;
  Vec3f rgb;
  if (h < 1)
    rgb = {chroma, x, 0};
  else if (h < 2)
    rgb = {x, chroma, 0};
  else if (h < 3)
    rgb = {0, chroma, x};
  else if (h < 4)
    rgb = {0, x, chroma};
  else if (h < 5)
    rgb = {x, 0, chroma};
  else
    rgb = {chroma, 0, x};
  return rgb + Vec3f{m, m, m};
}

float labDistance(Lab p, Lab q) {
  return static_cast<float>(
      std::sqrt((p.l - q.l) * (p.l - q.l) + (p.a - q.a) * (p.a - q.a) + (p.b - q.b) * (p.b - q.b)));
}

// labDistance(rgbToLab(c), surface) >= wanted for c in [0, 1]³, mostly from L* alone: ΔE is
// at least |ΔL*|, and L* needs only the luminance Y (the contrast rule tests every particle's
// colour every frame, and most differ from the surface in lightness). L* rises with Y, so
// |ΔL*| >= wanted where Y lies above the Y of L* = surface + wanted or below that of L* =
// surface - wanted, found once per surface: a colour's Y is compared with those, and only one
// within kYGuard of either (where rounding could tell otherwise) or between them takes the
// cube roots, so every answer is the one the cube roots give. (The guard is far above the
// rounding of L*(Y), and above the step of 4e-5 in L*, 4e-8 in Y, where labF's two pieces
// meet.)
struct ContrastTest {
  static constexpr double kYGuard = 1e-6;
  Lab surface;
  float wanted;
  double yLow, yHigh;

  // White and black differ from any surface by at least 50 in L*, so the bisection's target
  // always contrasts: the threshold is clamped to that.
  explicit ContrastTest(const SurfaceContrastRule& rule)
      : surface(rgbToLab(clamp01(rule.surfaceColor))),
        wanted(std::clamp(rule.minDeltaE, 0.0f, 50.0f)) {
    const auto yOf = [](double lightness) {
      return kWhite[1] * labFInverse((lightness + 16) / 116);
    };
    yLow = yOf(surface.l - wanted);
    yHigh = yOf(surface.l + wanted);
  }
  bool operator()(Vec3f rgb) const {
    const LinearRgb c = linearRgb(rgb);
    const double y = relativeLuminance(c);
    if (y > yHigh + kYGuard || y < yLow - kYGuard) return true;
    const double fy = labFy(c);
    if (!(y > yLow + kYGuard && y < yHigh - kYGuard) &&
        std::abs(lightnessOf(fy) - surface.l) >= wanted)
      return true;
    return labDistance(labOf(labFx(c), fy, labFz(c)), surface) >= wanted;
  }
};

// SurfaceContrastRule with the surface's Lab computed once per frame, not once per particle.
Vec3f keepContrast(Vec3f color, const ContrastTest& test) {
  auto contrasts = [&](Vec3f c) { return test(clamp01(c)); };
  if (contrasts(color)) return color;
  const Vec3f target = test.surface.l < 50.0 ? Vec3f{1, 1, 1} : Vec3f{0, 0, 0};
  // Bisection for the least mix that contrasts: 16 halvings leave it within 2^-16 above.
  float lo = 0.0f, hi = 1.0f;
  for (int iteration = 0; iteration < 16; ++iteration) {
    const float t = 0.5f * (lo + hi);
    if (contrasts(mix(color, target, t)))
      hi = t;
    else
      lo = t;
  }
  return mix(color, target, hi);
}

constexpr float kWarmHue = 30.0f;
constexpr float kCoolHue = 210.0f;

// ---------------------------------------------------------------------------------------------

void checkSpanSize(std::size_t inputSize, std::size_t count) {
  if (inputSize != 0) KINVIS_CHECK_EQ(inputSize, count);
}

struct PreparedRules {
  const ColorRules& rules;
  const ColorInputs& inputs;
  bool scalarSource, velocitySource, gooch, viewHue, contrast;
  float smoothingWeight;  // 1: take the new colour
  Vec3f toLight, toEyeOrthographic;
  ContrastTest contrastTest;
};

void colorRange(const PreparedRules& p, std::span<std::array<float, 4>> colors, std::size_t begin,
                std::size_t end) {
  const ColorRules& rules = p.rules;
  const ColorInputs& in = p.inputs;
  for (std::size_t i = begin; i < end; ++i) {
    Vec3f c = rules.baseColor;
    if (p.scalarSource)
      c = scalarColor(in.scalar[i], rules.scalar);
    else if (p.velocitySource)
      c = velocityColor(in.velocities[i]);
    if (p.gooch) c = goochTone(c, in.normals[i], p.toLight, rules.gooch);
    if (p.viewHue) {
      const Vec3f toEye =
          in.positions.empty() ? p.toEyeOrthographic : normalize(in.eye - in.positions[i]);
      c = shiftHueByApproach(c, dot(normalize(in.velocities[i]), toEye), rules.viewHue.maxShift);
    }
    c = clamp01(c);
    std::array<float, 4>& out = colors[i];
    const bool justBorn = !in.ages.empty() && in.ages[i] <= in.dt;
    if (p.smoothingWeight < 1.0f && !justBorn)
      c = mix(Vec3f{out[0], out[1], out[2]}, c, p.smoothingWeight);
    if (p.contrast) c = keepContrast(c, p.contrastTest);
    out[0] = c.x;
    out[1] = c.y;
    out[2] = c.z;
  }
}

}  // namespace

std::string_view colormapName(Colormap map) {
  switch (map) {
    case Colormap::kViridis:
      return "viridis";
    case Colormap::kCoolWarm:
      return "cool-warm";
  }
  return "unknown";
}

std::optional<Colormap> parseColormap(std::string_view name) {
  for (Colormap map : {Colormap::kViridis, Colormap::kCoolWarm})
    if (colormapName(map) == name) return map;
  return std::nullopt;
}

Vec3f colormap(Colormap map, float t) {
  switch (map) {
    case Colormap::kViridis:
      return sampleTable(kViridisTable, t);
    case Colormap::kCoolWarm:
      return sampleTable(coolWarmTable(), t);
  }
  return sampleTable(kViridisTable, t);
}

ScalarRange percentileRange(std::span<const float> values, float lowPercent, float highPercent) {
  std::vector<float> finite;
  finite.reserve(values.size());
  for (float v : values)
    if (std::isfinite(v)) finite.push_back(v);
  if (finite.empty()) return {};
  auto percentile = [&](float percent) {
    const double position =
        std::clamp(percent, 0.0f, 100.0f) / 100.0 * static_cast<double>(finite.size() - 1);
    const auto below = static_cast<std::size_t>(position);
    std::nth_element(finite.begin(), finite.begin() + static_cast<std::ptrdiff_t>(below),
                     finite.end());
    const float low = finite[below];
    if (below + 1 >= finite.size()) return low;
    // The next order statistic is the smallest of the elements after `below`.
    const float high =
        *std::min_element(finite.begin() + static_cast<std::ptrdiff_t>(below) + 1, finite.end());
    return static_cast<float>(low + (position - static_cast<double>(below)) * (high - low));
  };
  return {percentile(lowPercent), percentile(highPercent)};
}

float normalizeScalar(float value, ScalarRange range) {
  if (std::isnan(value)) return 0.0f;
  if (!(range.hi > range.lo)) return 0.5f;
  return std::clamp((value - range.lo) / (range.hi - range.lo), 0.0f, 1.0f);
}

Vec3f velocityColor(Vec3f velocity) {
  // Lum et al. 2002, §3.5: X, Y, Z of the velocity to red, green, blue.
  return Vec3f{0.5f, 0.5f, 0.5f} + normalize(velocity) * 0.5f;
}

Vec3f scalarColor(float value, const ScalarColorRule& rule) {
  return colormap(rule.colormap, normalizeScalar(value, rule.range));
}

Vec3f goochTone(Vec3f source, Vec3f normal, Vec3f toLight, const GoochRule& rule) {
  // Gooch et al. 1998, eq. 2-3, warm toward the light.
  const float t = 0.5f * (1.0f + dot(normalize(normal), normalize(toLight)));
  const Vec3f cool = Vec3f{0, 0, rule.blue} + source * rule.alpha;
  const Vec3f warm = Vec3f{rule.yellow, rule.yellow, 0} + source * rule.beta;
  return mix(cool, warm, t);
}

Vec3f shiftHueByApproach(Vec3f color, float approach, float maxShiftDegrees) {
  const float amount = std::clamp(approach, -1.0f, 1.0f);
  if (!(amount != 0.0f)) return color;
  Vec3f hsv = rgbToHsv(clamp01(color));
  if (hsv.y == 0.0f) return color;
  const float pole = amount > 0 ? kWarmHue : kCoolHue;
  // Signed shorter arc from the hue to the pole, in (-180, 180].
  float arc = std::fmod(pole - hsv.x + 540.0f, 360.0f) - 180.0f;
  if (arc == -180.0f) arc = 180.0f;
  const float step = std::min(std::abs(arc), std::max(maxShiftDegrees, 0.0f) * std::abs(amount));
  hsv.x = std::fmod(hsv.x + std::copysign(step, arc) + 360.0f, 360.0f);
  return hsvToRgb(hsv);
}

float smoothingWeight(float smoothing, float dt) {
  if (!(dt > 0.0f)) return 1.0f;
  return stepWeight(1.0f - std::clamp(smoothing, 0.0f, 1.0f), dt);
}

Vec3f linearFromSrgb(Vec3f srgb) {
  const Vec3f c = clamp01(srgb);
  return {static_cast<float>(srgbToLinear(c.x)), static_cast<float>(srgbToLinear(c.y)),
          static_cast<float>(srgbToLinear(c.z))};
}

Vec3f srgbFromLinear(Vec3f linear) {
  const Vec3f c = clamp01(linear);
  return {static_cast<float>(linearToSrgb(c.x)), static_cast<float>(linearToSrgb(c.y)),
          static_cast<float>(linearToSrgb(c.z))};
}

float deltaE(Vec3f a, Vec3f b) {
  return labDistance(rgbToLab(clamp01(a)), rgbToLab(clamp01(b)));
}

bool contrastsWith(Vec3f color, Vec3f surfaceColor, float minDeltaE) {
  return deltaE(color, surfaceColor) >= minDeltaE;
}

Vec3f keepContrast(Vec3f color, const SurfaceContrastRule& rule) {
  return keepContrast(color, ContrastTest(rule));
}

void computeParticleColors(const ColorRules& rules, const ColorInputs& inputs,
                           std::span<std::array<float, 4>> colorsInOut, bool threaded,
                           std::size_t grainSize) {
  const std::size_t n = colorsInOut.size();
  checkSpanSize(inputs.normals.size(), n);
  checkSpanSize(inputs.velocities.size(), n);
  checkSpanSize(inputs.scalar.size(), n);
  checkSpanSize(inputs.positions.size(), n);
  checkSpanSize(inputs.ages.size(), n);
  const PreparedRules prepared{
      .rules = rules,
      .inputs = inputs,
      .scalarSource = rules.source == ColorSource::kScalar && !inputs.scalar.empty(),
      .velocitySource = rules.source == ColorSource::kVelocity,
      .gooch = rules.gooch.enabled,
      .viewHue = rules.viewHue.enabled,
      .contrast = rules.contrast.enabled,
      .smoothingWeight = rules.temporal.enabled && !inputs.firstFrame
                             ? smoothingWeight(rules.temporal.smoothing, inputs.dt)
                             : 1.0f,
      .toLight = normalize(inputs.toLight),
      .toEyeOrthographic = -normalize(inputs.viewDirection),
      .contrastTest = ContrastTest(rules.contrast),
  };
  // A rule that is on needs its input; a missing one is a bug in the caller.
  if (prepared.velocitySource || prepared.viewHue) KINVIS_CHECK_EQ(inputs.velocities.size(), n);
  if (prepared.gooch) KINVIS_CHECK_EQ(inputs.normals.size(), n);

  if (!threaded || n <= grainSize) {
    colorRange(prepared, colorsInOut, 0, n);
    return;
  }
  tbb::parallel_for(tbb::blocked_range<std::size_t>(0, n, std::max<std::size_t>(grainSize, 1)),
                    [&](const tbb::blocked_range<std::size_t>& range) {
                      colorRange(prepared, colorsInOut, range.begin(), range.end());
                    });
}

}  // namespace kinvis
