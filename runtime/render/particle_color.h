// Particle colour (Lum et al. 2002, §3.5) as parameter structs and functions over the spans of a
// struct-of-arrays particle set, on the CPU (the renderer uploads the result).
//
// A particle's colour is built in a fixed order, each step optional:
//   1. source: the base colour, a scalar through a colormap ("particle tone can also be used to
//      indicate other scalar values, such as curvature magnitude"), or the velocity mapped to
//      RGB ("we map each X,Y,Z component of the velocity vector into each primary color");
//   2. Gooch tone from lighting ("the tone of each particle can be varied from cool to warm
//      based on lighting", after Gooch et al. 1998), taking step 1's colour as the diffuse one;
//   3. hue shift by the velocity's component toward the viewer ("particles having a velocity
//      toward the viewer being rendered in warmer colors than receding particles");
//   4. temporal smoothing with the previous colour ("to avoid rapid changes in particles
//      colors, we use previous color value in computing the new color as well");
//   5. surface contrast: pushed lighter or darker if too close to the surface's colour ("the
//      particles should not be the exact same color as the surface or they will not be
//      visible"). Last, so that every colour written keeps that contrast, also while it moves
//      between two colours on either side of the surface's.
// Colours are sRGB-encoded (display values, as the colormaps are published) in [0, 1]; every
// result is clamped to it. A renderer that writes colours to the framebuffer unconverted shows
// them as intended; one that blends in linear light (GL_FRAMEBUFFER_SRGB) converts them with
// linearFromSrgb first. Alpha (colour[3]) is never touched: the caller owns it for the birth
// and death fades (DensityRule::fadeTime).
//
// Every rule below is also a small pure function of one particle, so a GL shader or a test can
// mirror it; computeParticleColors applies them all over the particle set.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <span>
#include <string_view>

#include "base/vec.h"

namespace kinvis {

// ---------------------------------------------------------------------------------------------
// Colormaps.

enum class Colormap {
  kViridis,   // matplotlib's perceptually uniform sequential map (van der Walt & Smith 2015)
  kCoolWarm,  // Moreland 2009, "Diverging Color Maps for Scientific Visualization"
};
// "viridis", "cool-warm".
std::string_view colormapName(Colormap map);
std::optional<Colormap> parseColormap(std::string_view name);

// The colour at t, with t clamped to [0, 1] (NaN reads as 0), interpolated linearly between
// the map's samples: viridis' 256 matplotlib entries (t = i / 255 gives entry i exactly);
// cool-warm's 257 samples of Moreland's Msh interpolation between blue Msh (80, 1.08, -1.1)
// and red (80, 1.08, 0.5) through white M = 88, which reproduce his published 33-point table.
Vec3f colormap(Colormap map, float t);

// matplotlib's viridis (`_viridis_data`), generated into runtime/colormap_tables.cpp.
extern const std::array<Vec3f, 256> kViridisTable;

// The values mapped to the two ends of a colormap.
struct ScalarRange {
  float lo = 0.0f;
  float hi = 1.0f;
};
// The lowPercent and highPercent percentiles (linear between order statistics) of the finite
// values, so a few outliers (curvature spikes at creases) do not wash out the map. {0, 1} when
// no value is finite.
ScalarRange percentileRange(std::span<const float> values, float lowPercent = 2.0f,
                            float highPercent = 98.0f);
// (value - lo) / (hi - lo) clamped to [0, 1]; 0.5 when hi <= lo (a constant field), 0 for NaN.
float normalizeScalar(float value, ScalarRange range);

// ---------------------------------------------------------------------------------------------
// The rules' parameters: defaults and units in one place, for presets, CLI flags and sliders.

enum class ColorSource {
  kBase,      // ColorRules::baseColor
  kScalar,    // ColorInputs::scalar through ScalarColorRule (the base colour when it is empty)
  kVelocity,  // 0.5 + 0.5 * unit velocity, world axes to R, G, B (mid grey when v = 0)
};

// The paper raises the hue with the gradient magnitude; a perceptual colormap carries the same
// scalar without the uneven lightness of a hue ramp.
struct ScalarColorRule {
  Colormap colormap = Colormap::kViridis;
  ScalarRange range;  // scalar units; percentileRange(scalar) gives the 2-98 % default
};

// Gooch et al. 1998: t = (1 + N·L) / 2, colour = (1 - t) k_cool + t k_warm, with
// k_cool = (0, 0, b) + alpha * source and k_warm = (y, y, 0) + beta * source, so the side facing
// the light is warm, as in their figures (their equation's sign convention differs). Their
// defaults b = 0.55, y = 0.3, alpha = 0.25, beta = 0.5 keep every channel <= 0.8.
struct GoochRule {
  bool enabled = true;
  float blue = 0.55f;   // b, the blue of the cool tone, [0, 1]
  float yellow = 0.3f;  // y, the red and green of the warm tone, [0, 1]
  float alpha = 0.25f;  // share of the source colour in the cool tone, [0, 1]
  float beta = 0.5f;    // share of the source colour in the warm tone, [0, 1]
};

// §3.5 view vector: approach a = v̂·ê, ê the unit vector from the particle to the eye, in
// [-1, 1]. The HSV hue turns by up to maxShift * |a| degrees toward warm orange (30°) when
// a > 0 and toward cool azure (210°, its opposite) when a < 0, along the shorter arc and never
// past that pole, so red minus blue never falls for an approaching particle nor rises for a
// receding one. Grey has no hue: an unsaturated colour is left as it is (Gooch tone or a
// colormap before this rule gives it one).
struct ViewHueRule {
  bool enabled = false;
  float maxShift = 60.0f;  // degrees of hue at |a| = 1, [0, 180]
};

// §3.5 previous colour: c' = mix(previous, new, w) with w = 1 - smoothing^(dt / (1/60 s)), the
// convention of the motion rules (particle_rules.h, stepWeight): at 60 frames per second each
// frame keeps `smoothing` of the old colour, and at any frame rate the remaining difference
// decays as smoothing^(elapsed * 60), a time constant of -1 / (60 ln smoothing) seconds
// (0.10 s for 0.85). A particle born this frame (age <= dt) takes the new colour at once.
struct TemporalSmoothingRule {
  bool enabled = true;
  float smoothing = 0.85f;  // share of the previous colour kept per 1/60 s, [0, 1)
};

// §3.5 surface contrast, measured as CIE76 ΔE (Euclidean distance in CIELAB, D65), which also
// catches the paper's case of two dark colours of different hue (small ΔE). A colour closer
// than minDeltaE is mixed with white (dark surface, L* < 50) or black (light surface) just
// enough to reach it.
struct SurfaceContrastRule {
  bool enabled = true;
  Vec3f surfaceColor{0.8f, 0.8f, 0.8f};  // sRGB; set it to the renderer's surface colour
  float minDeltaE = 20.0f;  // ΔE units (about 2.3 is a just-noticeable difference), [0, 50]
};

struct ColorRules {
  ColorSource source = ColorSource::kBase;
  // sRGB. Orange, far from the default light-grey surface both before and after Gooch tone.
  Vec3f baseColor{0.85f, 0.35f, 0.1f};
  ScalarColorRule scalar;
  GoochRule gooch;
  ViewHueRule viewHue;
  TemporalSmoothingRule temporal;
  SurfaceContrastRule contrast;
};

// What the rules read, one entry per particle in each non-empty span. A rule that is on needs
// its span (a missing one is a bug in the caller and fails a KINVIS_CHECK), except `scalar`:
// without it the scalar source falls back to the base colour.
struct ColorInputs {
  std::span<const Vec3f> normals;     // unit surface normals (Gooch); need not be normalised
  std::span<const Vec3f> velocities;  // world space (velocity source, view hue)
  std::span<const float> scalar;      // e.g. |k1| (scalar source); may be empty
  std::span<const Vec3f> positions;   // world space; empty: an orthographic view (viewDirection)
  std::span<const float> ages;        // seconds since (re)birth; empty: nobody was just born
  Vec3f toLight{0, 0, 1};             // world-space direction toward a directional light
  Vec3f eye{0, 0, 10};                // camera position, with `positions`
  Vec3f viewDirection{0, 0, -1};      // the direction the camera looks, without `positions`
  float dt = 0.0f;                    // seconds since the colours in colorsInOut were computed
  bool firstFrame = false;            // colorsInOut holds no previous colours yet: no smoothing
};

// ---------------------------------------------------------------------------------------------
// The rules, one particle at a time.

Vec3f velocityColor(Vec3f velocity);
Vec3f scalarColor(float value, const ScalarColorRule& rule);
Vec3f goochTone(Vec3f source, Vec3f normal, Vec3f toLight, const GoochRule& rule);
// `approach` = v̂·ê in [-1, 1] (ViewHueRule).
Vec3f shiftHueByApproach(Vec3f color, float approach, float maxShiftDegrees);
// Weight of the new colour for one step of dt seconds (TemporalSmoothingRule).
float smoothingWeight(float smoothing, float dt);

// The sRGB transfer function (IEC 61966-2-1), per channel, clamped to [0, 1].
Vec3f linearFromSrgb(Vec3f srgb);
Vec3f srgbFromLinear(Vec3f linear);

// CIE76 colour difference of two sRGB colours.
float deltaE(Vec3f a, Vec3f b);
// True when the colours differ by at least minDeltaE (default: SurfaceContrastRule's).
bool contrastsWith(Vec3f color, Vec3f surfaceColor, float minDeltaE = 20.0f);
// The colour, or its least mix with white or black that contrastsWith the surface.
Vec3f keepContrast(Vec3f color, const SurfaceContrastRule& rule);

// Steps 1-5 of the header comment for every particle: colorsInOut holds the previous colours
// (read only when temporal smoothing is on, dt > 0 and not firstFrame) and receives the new
// ones; alpha is kept. Particles are independent, so the result does not depend on `threaded`,
// which splits the work over TBB's pool in chunks of `grainSize` particles (pass false when the
// caller already runs this on one of its own chunks).
void computeParticleColors(const ColorRules& rules, const ColorInputs& inputs,
                           std::span<std::array<float, 4>> colorsInOut, bool threaded = true,
                           std::size_t grainSize = 4096);

}  // namespace kinvis
