#include "runtime/render/render_settings.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <type_traits>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/error.h"
#include "runtime/render/embedded_presets.h"

namespace kinvis {
namespace {

// A row's field: `path` below RenderSettings, e.g. rules.curvature.s.
#define KINVIS_SETTING_FIELD(path)     \
  SettingAccess {                      \
    +[](RenderSettings & s) -> auto& { \
      return s.path;                   \
    }                                  \
  }
// A row for the enum at `path`, with the names of its values in order.
#define KINVIS_SETTING_ENUM(path, ...)                                        \
  SettingChoice {                                                             \
    [] {                                                                      \
      static constexpr std::string_view names[] = {__VA_ARGS__};              \
      return std::span<const std::string_view>(names);                        \
    }(),                                                                      \
        +[](const RenderSettings& s) { return static_cast<int>(s.path); },    \
        +[](RenderSettings& s, int index) {                                   \
          s.path = static_cast<std::remove_cvref_t<decltype(s.path)>>(index); \
        }                                                                     \
  }

constexpr std::string_view kColorSources[] = {"base", "curvature", "velocity", "gradient"};

int colorSourceIndex(const RenderSettings& s) {
  return s.color.source == ColorSource::kBase       ? 0
         : s.color.source == ColorSource::kVelocity ? 2
         : s.colorScalar == ColorScalar::kGradient  ? 3
                                                    : 1;
}

void setColorSource(RenderSettings& s, int index) {
  s.color.source = index == 0   ? ColorSource::kBase
                   : index == 2 ? ColorSource::kVelocity
                                : ColorSource::kScalar;
  if (index == 1) s.colorScalar = ColorScalar::kCurvature;
  if (index == 3) s.colorScalar = ColorScalar::kGradient;
}

}  // namespace

std::span<const Setting> settingsTable() {
  static const Setting table[] = {
      // Lum et al. 2002, §3.1.
      {{"motion.speed", "particle speed (§3.1: constant)", "bounding-box diagonals/s", 0, 10},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.motion.speed)},
      {{"motion.radius", "neighbourhood of flocking, repulsion and density",
        "mean particle spacings", 0.5, 20},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.motion.neighborRadius)},
      // §4: the unguided baseline.
      {{"random.enabled", "random heading changes (the paper's unguided baseline)"},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.random.enabled)},
      {{"random.wander", "heading diffusion", "rad/sqrt(s)", 0, 100},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.random.wander)},
      // §3.2.
      {{"curvature.enabled", "follow the first principal curvature direction (§3.2)"},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.curvature.enabled)},
      {{"curvature.s", "scale s in v' = v(1 - s·cm) + vc·s·cm", "per 1/60 s", 0, 1},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.curvature.s)},
      // §3.3.
      {{"flock.enabled", "match neighbours' velocity (§3.3)"},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.flock.enabled)},
      {{"flock.k", "weight k in v' = (1 - k)v + k·vf", "per 1/60 s", 0, 1},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.flock.k)},
      {{"preferred.enabled", "move towards a preferred direction, like water (§3.3)"},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.preferred.enabled)},
      {{"preferred.k", "weight k in v' = (1 - k)v + k·d", "per 1/60 s", 0, 1},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.preferred.k)},
      {{"preferred.direction", "the preferred direction d (world space)"},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.preferred.direction)},
      // §3.4.
      {{"repulsion.enabled", "magnetic repulsion between neighbours (§3.4)"},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.repulsion.enabled)},
      {{"repulsion.c", "contribution c in P' = P + c·F·dt", "spacings/s", 0, 100},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.repulsion.c)},
      {{"repulsion.max_force", "clamp on the total force |F|", "", 0.01, 1000},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.repulsion.maxForce)},
      {{"density.enabled", "die where crowded, be reborn where sparse (§3.4)"},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.density.enabled)},
      {{"density.death_factor", "death above this multiple of the mean density", "", 1, 100},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.density.deathFactor)},
      {{"density.min_age", "minimum lifetime before a particle may die", "s", 0.125, 1000},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.density.minAge)},
      {{"density.fade", "fade-in at birth and fade-out at death", "s", 0.12, 10},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.density.fadeTime)},
      {{"density.curvature_bias", "report lower density at high curvature", "", 0, 100},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.density.curvatureBias)},
      {{"density.front_bias", "report lower density on front-facing surface", "", 0, 100},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.density.frontBias)},
      {{"density.candidates", "rebirth positions tried per birth", "", 1, 64},
       SettingGroup::kMotion,
       KINVIS_SETTING_FIELD(rules.density.candidates)},
      // §3.1 for volumes (issue 4).
      {{"volume.strong_gradient", "|g| at which motion is wholly along the isosurface",
        "median |g| at seeding", 0.001, 1000},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.strongGradient)},
      {{"volume.pull", "pull back to the particle's isosurface", "share per 1/60 s", 0, 1},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.pull)},
      {{"volume.opacity_bias", "report higher density in transparent regions", "", 0, 1},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.opacityBias)},
      {{"volume.look_ahead", "request the bricks particles reach this far ahead", "s", 0, 60},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.lookAheadSeconds)},
      {{"volume.level", "finest store level sampled; -1: the finest that fits the cache", "", -1,
        30},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.level),
       "level"},
      {{"volume.lod_pixel_error",
        "level of detail: the coarsest level whose voxel is at most this on screen; 0: one level",
        "pixels", 0, 64},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.lodPixelError),
       "lod-pixel-error"},
      {{"volume.view_weight",
        "particles where they are seen: seeded in the first view, density per screen area, "
        "dying off screen; 0: per world area",
        "", 0, 1},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.viewWeight)},
      {{"volume.back_face_weight",
        "density kept on back faces (behind a solid's front) against the front's, under a view; "
        "1: no preference",
        "", 0, 1},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(rules.volume.backFaceWeight)},
      // §3.5.
      // color.source folds the scalar's choice into the source: "curvature" and "gradient" are
      // both the scalar source, of |k1| or of the gradient magnitude |g| (volumes only).
      {{"color.source", "base colour, |k1| or |g| through a colormap, or velocity"},
       SettingGroup::kAppearance,
       SettingChoice{kColorSources, &colorSourceIndex, &setColorSource}},
      {{"color.base", "base particle colour (sRGB)", "", 0, 1},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.baseColor)},
      {{"color.colormap", "colormap of the curvature and gradient sources"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_ENUM(color.scalar.colormap, "viridis", "cool-warm")},
      {{"color.auto_range", "map the 2-98 % percentiles of the scalar to the colormap's ends"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(colorAutoRange)},
      {{"color.range_min", "scalar at the colormap's low end (auto_range off)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.scalar.range.lo)},
      {{"color.range_max", "scalar at the colormap's high end (auto_range off)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.scalar.range.hi)},
      {{"color.gooch.enabled", "Gooch cool-to-warm tone from lighting (§3.5)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.gooch.enabled)},
      {{"color.gooch.blue", "blue of the cool tone", "", 0, 1},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.gooch.blue)},
      {{"color.gooch.yellow", "red and green of the warm tone", "", 0, 1},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.gooch.yellow)},
      {{"color.gooch.alpha", "share of the source colour in the cool tone", "", 0, 1},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.gooch.alpha)},
      {{"color.gooch.beta", "share of the source colour in the warm tone", "", 0, 1},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.gooch.beta)},
      {{"color.view_hue.enabled", "warmer hue moving toward the viewer, cooler away (§3.5)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.viewHue.enabled)},
      {{"color.view_hue.shift", "hue shift at full approach", "degrees", 0, 180},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.viewHue.maxShift)},
      {{"color.smoothing.enabled", "blend with the previous colour (§3.5)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.temporal.enabled)},
      {{"color.smoothing.amount", "share of the previous colour kept", "per 1/60 s", 0, 0.999},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.temporal.smoothing)},
      {{"color.contrast.enabled", "keep particles distinguishable from the surface (§3.5)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.contrast.enabled)},
      {{"color.contrast.delta_e", "least CIE76 difference from the surface colour", "", 0, 50},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(color.contrast.minDeltaE)},
      // What is drawn around a volume's particles.
      {{"context.mode", "volume context: ray-marched volume, isosurface, or none"},
       SettingGroup::kVolume,
       KINVIS_SETTING_ENUM(context.mode, "volume", "isosurface", "none")},
      {{"context.iso_auto", "isosurface at the median scalar the particles were born on"},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(context.isoAuto)},
      {{"context.iso_value", "isosurface value (iso_auto off)", "scalar units"},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(context.isoValue)},
      {{"context.budget",
        "memory for all the context holds (its levels read, their 3D textures or isosurfaces, "
        "the driver's copy, the windows being remade): the finest level that fits whole, or a "
        "coarser one and finer windows around where the view looks",
        "MiB", 1, 65536},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(context.budgetMiB)},
      {{"context.opacity_scale",
        "volume rendering: opacity per level-0 voxel spacing of the transfer function's opacity",
        "", 0, 100},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(context.opacityScale)},
      {{"context.shading",
        "volume rendering: lit with the store's gradient (Blinn-Phong, weighted by |g|)"},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(context.shaded)},
      {{"cache.budget", "stores: memory the resident bricks may take (e.g. 512M, 4G)", "bytes",
        1 << 20, 0x1p50},
       SettingGroup::kVolume,
       KINVIS_SETTING_FIELD(cache.budget)},
      // §3.6.
      {{"particles.shape", "points, comets (with a tail) or trails (curves)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_ENUM(particles.shape, "points", "comets", "trails")},
      {{"particles.size_mode", "constant pixels, perspective, or density-adaptive"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_ENUM(particles.sizeMode, "constant", "perspective", "density")},
      {{"particles.pixel_size",
        "disc diameter for constant size (0: frame height / 150, at least 3)", "px", 0, 128},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.pixelDiameter)},
      {{"particles.world_size", "disc radius for perspective size", "mean spacings", 0.01, 10},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.radiusSpacings)},
      {{"particles.line_width", "trail width", "px", 0.5, 32},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.lineWidthPixels)},
      {{"particles.light.ambient", "ambient weight", "", 0, 4},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.lighting.ambient)},
      {{"particles.light.diffuse", "diffuse weight", "", 0, 4},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.lighting.diffuse)},
      {{"particles.light.specular", "specular weight", "", 0, 4},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.lighting.specular)},
      {{"particles.light.shininess", "specular exponent", "", 1, 1000},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.lighting.shininess)},
      {{"particles.light.direction", "towards the particles' light (view space)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(particles.light.towardLight)},
      // The surface and the frame.
      {{"surface.enabled", "draw the Phong-shaded surface under the particles"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(surface.visible)},
      {{"surface.antialiasing",
        "smoothing of the surface's and the tails' edges: msaa (4 samples a pixel), fxaa (one "
        "sample, then FXAA: cheaper on a software renderer, more stepped) or off (cheapest)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_ENUM(surface.antialiasing, "msaa", "fxaa", "off")},
      {{"surface.color", "surface colour (linear RGB)", "", 0, 1},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(surface.color)},
      {{"surface.light.ambient", "ambient weight", "", 0, 4},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(surface.lighting.ambient)},
      {{"surface.light.diffuse", "diffuse weight", "", 0, 4},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(surface.lighting.diffuse)},
      {{"surface.light.specular", "specular weight", "", 0, 4},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(surface.lighting.specular)},
      {{"surface.light.shininess", "specular exponent", "", 1, 1000},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(surface.lighting.shininess)},
      {{"surface.light.direction", "towards the surface's light (view space)"},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(surface.light.towardLight)},
      {{"background", "background colour (linear RGB)", "", 0, 1},
       SettingGroup::kAppearance,
       KINVIS_SETTING_FIELD(background)},
      {{"camera.up",
        "world axis up on screen; auto: +y for meshes, for volumes the file's own (NRRD space, "
        "MetaImage orientation), else +z (the slice axis)"},
       SettingGroup::kOutput,
       KINVIS_SETTING_ENUM(camera.up, "auto", "+x", "+y", "+z", "-x", "-y", "-z")},
      {{"camera.azimuth", "view direction about the up axis (0: the front)", "degrees", -360, 360},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.azimuthDegrees)},
      {{"camera.elevation", "view direction above the horizon", "degrees", -90, 90},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.elevationDegrees)},
      {{"camera.fov", "vertical field of view", "degrees", 5, 150},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.fovDegrees)},
      {{"camera.margin", "bounding box framing (> 1 leaves a border)", "", 0.2, 20},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.margin)},
      {{"camera.turntable", "full turns about the up axis over the animation", "", -100, 100},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.turntableTurns)},
      {{"camera.roll", "turn of the picture about the view direction", "degrees", -180, 180},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.rollDegrees)},
      {{"camera.distance", "distance from camera.target (0: frame the data with camera.margin)", "",
        0, 1e9},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.distance)},
      {{"camera.target", "the point looked at when camera.distance is set (world space)"},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(camera.target)},
      {{"output.frames", "frames to render", "", 1, 1000000},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.frames),
       "frames"},
      {{"output.fps", "frames per second of the animation", "1/s", 1, 240},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.fps),
       "fps"},
      {{"output.width", "image width", "px", 16, 16384},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.width)},
      {{"output.height", "image height", "px", 16, 16384},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.height)},
      {{"output.particles",
        "particle budget (0: enough to cover 15 % of the surface on screen with discs)", "", 0,
        50000000},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.particles),
       "particles"},
      {{"output.seed", "random seed; the same seed gives the same output", "", 0, 2147483647},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.seed),
       "seed"},
      {{"output.warmup", "simulated time before the first frame", "s", 0, 600},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.warmupSeconds)},
      {{"output.steps_per_frame", "simulation steps per frame", "", 1, 64},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.stepsPerFrame)},
      {{"output.tail_frames",
        "history length of comets and trails (0: a tail 8 discs long on screen)", "frames", 0, 64},
       SettingGroup::kOutput,
       KINVIS_SETTING_FIELD(output.tailFrames)},
  };
  return table;
}

const Setting* findSetting(std::string_view key) {
  for (const Setting& setting : settingsTable())
    if (setting.info.key == key) return &setting;
  return nullptr;
}

std::string_view settingGroupTitle(SettingGroup group) {
  switch (group) {
    case SettingGroup::kMotion:
      return "Motion rules (paper 3)";
    case SettingGroup::kVolume:
      return "Volumes: rules, context and cache";
    case SettingGroup::kAppearance:
      return "Appearance (paper 3.5, 3.6)";
    case SettingGroup::kOutput:
      return "Output and camera";
  }
  return {};
}

void visitSettings(RenderSettings& settings, SettingsVisitor& visitor) {
  for (const Setting& setting : settingsTable()) {
    std::visit(
        [&](const auto& access) {
          using Access = std::decay_t<decltype(access)>;
          if constexpr (std::is_same_v<Access, SettingChoice>) {
            int index = access.get(settings);
            visitor.visitChoice(setting.info, index, access.names);
            access.set(settings, index);
          } else {
            visitor.visit(setting.info, access(settings));
          }
        },
        setting.access);
  }
}

namespace {

// Checks every value against its range.
class RangeChecker final : public SettingsVisitor {
 public:
  // Floats are compared with their limits rounded to float, so that a documented limit such as
  // 0.12 is itself accepted.
  void visit(const SettingInfo& info, float& value) override { checkFloat(info, value); }
  void visit(const SettingInfo& info, int& value) override { check(info, value); }
  void visit(const SettingInfo&, bool&) override {}
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    for (float x : value) checkFloat(info, x);
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    if (info.min < info.max && (static_cast<double>(value.bytes) < info.min ||
                                static_cast<double>(value.bytes) > info.max)) {
      std::ostringstream range;
      range << "allowed: " << byteSizeText(static_cast<std::uint64_t>(info.min)) << " to "
            << byteSizeText(static_cast<std::uint64_t>(info.max));
      throw UsageError(
          std::string(info.key) + ": " + byteSizeText(value.bytes) + " is out of range",
          range.str());
    }
  }
  void visitChoice(const SettingInfo&, int&, std::span<const std::string_view>) override {}

 private:
  void checkFloat(const SettingInfo& info, float value) {
    if (!std::isfinite(value)) throw UsageError(std::string(info.key) + ": not a finite number");
    if (info.min < info.max &&
        (value < static_cast<float>(info.min) || value > static_cast<float>(info.max)))
      outOfRange(info, value);
  }
  void check(const SettingInfo& info, double value) {
    if (!std::isfinite(value)) throw UsageError(std::string(info.key) + ": not a finite number");
    if (info.min < info.max && (value < info.min || value > info.max)) outOfRange(info, value);
  }
  [[noreturn]] static void outOfRange(const SettingInfo& info, double value) {
    std::ostringstream range;
    range << "allowed: " << info.min << " to " << info.max;
    if (!info.unit.empty()) range << " " << info.unit;
    std::ostringstream what;
    what << info.key << ": " << value << " is out of range";
    throw UsageError(what.str(), range.str());
  }
};

const nlohmann::json* findKey(const nlohmann::json& root, std::string_view key) {
  const nlohmann::json* node = &root;
  std::size_t begin = 0;
  while (true) {
    const std::size_t dot = key.find('.', begin);
    const std::string part(
        key.substr(begin, dot == std::string_view::npos ? key.npos : dot - begin));
    if (!node->is_object()) return nullptr;
    auto it = node->find(part);
    if (it == node->end()) return nullptr;
    node = &*it;
    if (dot == std::string_view::npos) return node;
    begin = dot + 1;
  }
}

// Reads the keys a preset gives and records which it used, to reject unknown ones.
class JsonReader final : public SettingsVisitor {
 public:
  JsonReader(const nlohmann::json& root, std::string_view where) : root_(root), where_(where) {}

  void visit(const SettingInfo& info, float& value) override {
    if (const auto* node = use(info)) value = static_cast<float>(number(info, *node));
  }
  void visit(const SettingInfo& info, int& value) override {
    if (const auto* node = use(info)) {
      const double x = number(info, *node);
      if (x != std::floor(x) || std::abs(x) > 2147483647.0) fail(info, "a whole number");
      value = static_cast<int>(x);
    }
  }
  void visit(const SettingInfo& info, bool& value) override {
    if (const auto* node = use(info)) {
      if (!node->is_boolean()) fail(info, "true or false");
      value = node->get<bool>();
    }
  }
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    if (const auto* node = use(info)) {
      if (!node->is_array() || node->size() != 3) fail(info, "an array of three numbers");
      for (int i = 0; i < 3; ++i)
        value[static_cast<std::size_t>(i)] = static_cast<float>(number(info, (*node)[i]));
    }
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    if (const auto* node = use(info)) {
      if (node->is_string())
        value.bytes = parseByteSize(node->get<std::string>(),
                                    std::string(where_) + ": " + std::string(info.key));
      else if (node->is_number_unsigned() && node->get<std::uint64_t>() > 0)
        value.bytes = node->get<std::uint64_t>();
      else
        fail(info, "a byte size such as \"512M\" or a number of bytes");
    }
  }
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    if (const auto* node = use(info)) {
      if (!node->is_string()) fail(info, choices(names));
      const std::string text = node->get<std::string>();
      const auto it = std::find(names.begin(), names.end(), text);
      if (it == names.end()) fail(info, choices(names));
      index = static_cast<int>(it - names.begin());
    }
  }

  // Every leaf of the JSON must have been a known key.
  void checkAllUsed() const { checkUsed(root_, ""); }

 private:
  const nlohmann::json* use(const SettingInfo& info) {
    const nlohmann::json* node = findKey(root_, info.key);
    if (node) used_.emplace_back(info.key);
    return node;
  }
  double number(const SettingInfo& info, const nlohmann::json& node) const {
    if (!node.is_number()) fail(info, "a number");
    return node.get<double>();
  }
  static std::string choices(std::span<const std::string_view> names) {
    std::string text = "one of";
    for (std::string_view n : names) text += std::string(" \"") + std::string(n) + "\"";
    return text;
  }
  [[noreturn]] void fail(const SettingInfo& info, const std::string& expected) const {
    throw UsageError(std::string(where_) + ": " + std::string(info.key) + " must be " + expected);
  }
  void checkUsed(const nlohmann::json& node, const std::string& prefix) const {
    if (node.is_object() && !(prefix.size() && isLeaf(prefix))) {
      for (auto it = node.begin(); it != node.end(); ++it)
        checkUsed(it.value(), prefix.empty() ? it.key() : prefix + "." + it.key());
      return;
    }
    if (!isLeaf(prefix))
      throw UsageError(std::string(where_) + ": unknown setting \"" + prefix + "\"",
                       "`kinvis render {help}` lists every setting");
  }
  bool isLeaf(const std::string& key) const {
    return std::find(used_.begin(), used_.end(), key) != used_.end();
  }

  const nlohmann::json& root_;
  std::string_view where_;
  std::vector<std::string> used_;
};

class JsonWriter final : public SettingsVisitor {
 public:
  void visit(const SettingInfo& info, float& value) override { at(info.key) = value; }
  void visit(const SettingInfo& info, int& value) override { at(info.key) = value; }
  void visit(const SettingInfo& info, bool& value) override { at(info.key) = value; }
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    at(info.key) = value;
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    at(info.key) = byteSizeText(value.bytes);
  }
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    at(info.key) = std::string(names[static_cast<std::size_t>(index)]);
  }
  nlohmann::json root = nlohmann::json::object();

 private:
  nlohmann::json& at(std::string_view key) {
    nlohmann::json* node = &root;
    std::size_t begin = 0;
    while (true) {
      const std::size_t dot = key.find('.', begin);
      const std::string part(key.substr(begin, dot == key.npos ? key.npos : dot - begin));
      node = &(*node)[part];
      if (dot == key.npos) return *node;
      begin = dot + 1;
    }
  }
};

// Parses command-line text into the one setting whose key matches.
class TextSetter final : public SettingsVisitor {
 public:
  TextSetter(std::string_view key, std::string_view text) : key_(key), text_(text) {}
  bool found = false;

  void visit(const SettingInfo& info, float& value) override {
    if (match(info)) value = static_cast<float>(parseNumber(info, text_));
  }
  void visit(const SettingInfo& info, int& value) override {
    if (!match(info)) return;
    const double x = parseNumber(info, text_);
    if (x != std::floor(x) || std::abs(x) > 2147483647.0) fail(info, "a whole number");
    value = static_cast<int>(x);
  }
  void visit(const SettingInfo& info, bool& value) override {
    if (!match(info)) return;
    std::string t(text_);
    for (char& ch : t) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
    if (t == "on" || t == "true" || t == "yes" || t == "1")
      value = true;
    else if (t == "off" || t == "false" || t == "no" || t == "0")
      value = false;
    else
      fail(info, "on or off");
  }
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    if (!match(info)) return;
    std::array<float, 3> parsed{};
    std::size_t begin = 0;
    for (std::size_t i = 0; i < 3; ++i) {
      const std::size_t comma = text_.find(',', begin);
      if ((i < 2) != (comma != std::string_view::npos)) fail(info, "three numbers X,Y,Z");
      parsed[i] = static_cast<float>(
          parseNumber(info, text_.substr(begin, i < 2 ? comma - begin : std::string_view::npos)));
      begin = comma + 1;
    }
    value = parsed;
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    if (match(info)) value.bytes = parseByteSize(text_, info.key);
  }
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    if (!match(info)) return;
    const auto it = std::find(names.begin(), names.end(), text_);
    if (it == names.end()) {
      std::string options;
      for (std::string_view n : names) options += (options.empty() ? "" : ", ") + std::string(n);
      fail(info, "one of " + options);
    }
    index = static_cast<int>(it - names.begin());
  }

 private:
  bool match(const SettingInfo& info) {
    if (info.key != key_) return false;
    found = true;
    return true;
  }
  double parseNumber(const SettingInfo& info, std::string_view text) const {
    const std::string t(text);
    char* end = nullptr;
    const double x = std::strtod(t.c_str(), &end);
    if (t.empty() || end != t.c_str() + t.size()) fail(info, "a number");
    return x;
  }
  [[noreturn]] void fail(const SettingInfo& info, const std::string& expected) const {
    throw UsageError(std::string(info.key) + ": '" + std::string(text_) + "' is not " + expected);
  }
  std::string_view key_, text_;
};

}  // namespace

void applySettingText(RenderSettings& settings, std::string_view key, std::string_view text) {
  TextSetter setter(key, text);
  visitSettings(settings, setter);
  if (!setter.found) throw UsageError("unknown setting '" + std::string(key) + "'");
}

void validateSettings(const RenderSettings& settings) {
  RenderSettings copy = settings;
  RangeChecker checker;
  visitSettings(copy, checker);
  if (length(settings.rules.preferred.direction) == 0 && settings.rules.preferred.enabled)
    throw UsageError("preferred.direction: must not be zero");
  if (length(settings.particles.light.towardLight) == 0)
    throw UsageError("particles.light.direction: must not be zero");
  if (length(settings.surface.light.towardLight) == 0)
    throw UsageError("surface.light.direction: must not be zero");
  if (!settings.colorAutoRange &&
      !(settings.color.scalar.range.lo < settings.color.scalar.range.hi))
    throw UsageError("color.range_min must be below color.range_max",
                     "or leave color.auto_range on");
}

void applyPresetJson(RenderSettings& settings, std::string_view jsonText, std::string_view where) {
  nlohmann::json root;
  try {
    root = nlohmann::json::parse(jsonText);
  } catch (const nlohmann::json::parse_error& e) {
    std::string message = e.what();
    throw UsageError(std::string(where) + ": not valid JSON (" + message + ")");
  }
  if (!root.is_object()) throw UsageError(std::string(where) + ": a preset must be a JSON object");
  // Metadata a written preset carries for people; not a setting.
  root.erase("kinvis");
  RenderSettings updated = settings;
  JsonReader reader(root, where);
  visitSettings(updated, reader);
  reader.checkAllUsed();
  settings = updated;
}

namespace {

// Each setting as text applySettingText reads back exactly (floats to 9 digits).
class TextWriter final : public SettingsVisitor {
 public:
  std::vector<std::pair<std::string, std::string>> texts;
  void visit(const SettingInfo& info, float& value) override { add(info, number(value)); }
  void visit(const SettingInfo& info, int& value) override { add(info, std::to_string(value)); }
  void visit(const SettingInfo& info, bool& value) override { add(info, value ? "on" : "off"); }
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    add(info, number(value[0]) + "," + number(value[1]) + "," + number(value[2]));
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    add(info, byteSizeText(value.bytes));
  }
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    add(info, std::string(names[static_cast<std::size_t>(index)]));
  }

 private:
  static std::string number(float value) {
    char buffer[32];
    std::snprintf(buffer, sizeof buffer, "%.9g", static_cast<double>(value));
    return buffer;
  }
  void add(const SettingInfo& info, std::string text) {
    texts.emplace_back(std::string(info.key), std::move(text));
  }
};

}  // namespace

std::vector<std::pair<std::string, std::string>> settingTexts(const RenderSettings& settings) {
  RenderSettings copy = settings;
  TextWriter writer;
  visitSettings(copy, writer);
  return std::move(writer.texts);
}

std::vector<std::string> changedSettings(const RenderSettings& before,
                                         const RenderSettings& after) {
  const auto a = settingTexts(before), b = settingTexts(after);
  std::vector<std::string> changed;
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i)
    if (a[i].second != b[i].second) changed.push_back(a[i].first);
  return changed;
}

std::string presetJson(const RenderSettings& settings) {
  RenderSettings copy = settings;
  JsonWriter writer;
  visitSettings(copy, writer);
  return writer.root.dump(2) + "\n";
}

std::span<const std::string_view> builtInPresetNames() {
  static const std::vector<std::string_view> names = [] {
    std::vector<std::string_view> result;
    for (std::string_view file : embeddedPresetFiles())
      if (file.ends_with(".json")) result.push_back(file.substr(0, file.size() - 5));
    return result;
  }();
  return names;
}

std::string_view builtInPreset(std::string_view name) {
  return embeddedPresetFile(std::string(name) + ".json");
}

Vec3f upAxis(CameraSettings::Up up, Vec3f dataUp) {
  switch (up) {
    case CameraSettings::kAuto:
      return dataUp;
    case CameraSettings::kPlusX:
      return {1, 0, 0};
    case CameraSettings::kPlusY:
      return {0, 1, 0};
    case CameraSettings::kPlusZ:
      return {0, 0, 1};
    case CameraSettings::kMinusX:
      return {-1, 0, 0};
    case CameraSettings::kMinusY:
      return {0, -1, 0};
    case CameraSettings::kMinusZ:
      return {0, 0, -1};
  }
  return dataUp;
}

RenderSettings benchDefaults() {
  RenderSettings settings;
  settings.output.particles = 100000;
  settings.output.frames = 60;
  settings.output.width = 640;
  settings.output.height = 360;
  settings.surface.visible = false;
  settings.context.mode = VolumeContext::kNone;
  // A fixed workload: discs of 4 px, as before render's sizes followed the frame (issue 12),
  // so the figures stay comparable.
  settings.particles.pixelDiameter = 4;
  settings.output.tailFrames = 8;
  return settings;
}

}  // namespace kinvis
