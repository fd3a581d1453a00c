#include "runtime/render/render_settings.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "base/error.h"
#include "runtime/render/embedded_presets.h"

namespace kinvis {
namespace {

template <typename Enum, std::size_t N>
void visitEnum(SettingsVisitor& visitor, const SettingInfo& info, Enum& value,
               const std::array<std::string_view, N>& names) {
  int index = static_cast<int>(value);
  visitor.visitChoice(info, index, names);
  value = static_cast<Enum>(index);
}

struct PhongKeys {
  std::string_view ambient, diffuse, specular, shininess;
};

void visitPhong(SettingsVisitor& v, PhongTerms& phong, const PhongKeys& keys) {
  v.visit({keys.ambient, "ambient weight", "", 0, 4}, phong.ambient);
  v.visit({keys.diffuse, "diffuse weight", "", 0, 4}, phong.diffuse);
  v.visit({keys.specular, "specular weight", "", 0, 4}, phong.specular);
  v.visit({keys.shininess, "specular exponent", "", 1, 1000}, phong.shininess);
}

// color.source folds the scalar's choice into the source: "curvature" and "gradient" are both
// the scalar source, of |k1| or of the gradient magnitude |g| (volumes; meshes have none).
void visitColorRules(ColorRules& c, ColorScalar& scalar, bool& autoRange, SettingsVisitor& v) {
  int index = c.source == ColorSource::kBase       ? 0
              : c.source == ColorSource::kVelocity ? 2
              : scalar == ColorScalar::kGradient   ? 3
                                                   : 1;
  v.visitChoice({"color.source", "base colour, |k1| or |g| through a colormap, or velocity"}, index,
                std::array<std::string_view, 4>{"base", "curvature", "velocity", "gradient"});
  c.source = index == 0   ? ColorSource::kBase
             : index == 2 ? ColorSource::kVelocity
                          : ColorSource::kScalar;
  if (index == 1) scalar = ColorScalar::kCurvature;
  if (index == 3) scalar = ColorScalar::kGradient;
  v.visit({"color.base", "base particle colour (sRGB)", "", 0, 1}, c.baseColor);
  visitEnum(v, {"color.colormap", "colormap of the curvature and gradient sources"},
            c.scalar.colormap, std::array<std::string_view, 2>{"viridis", "cool-warm"});
  v.visit({"color.auto_range", "map the 2-98 % percentiles of the scalar to the colormap's ends"},
          autoRange);
  v.visit({"color.range_min", "scalar at the colormap's low end (auto_range off)"},
          c.scalar.range.lo);
  v.visit({"color.range_max", "scalar at the colormap's high end (auto_range off)"},
          c.scalar.range.hi);
  v.visit({"color.gooch.enabled", "Gooch cool-to-warm tone from lighting (§3.5)"}, c.gooch.enabled);
  v.visit({"color.gooch.blue", "blue of the cool tone", "", 0, 1}, c.gooch.blue);
  v.visit({"color.gooch.yellow", "red and green of the warm tone", "", 0, 1}, c.gooch.yellow);
  v.visit({"color.gooch.alpha", "share of the source colour in the cool tone", "", 0, 1},
          c.gooch.alpha);
  v.visit({"color.gooch.beta", "share of the source colour in the warm tone", "", 0, 1},
          c.gooch.beta);
  v.visit({"color.view_hue.enabled", "warmer hue moving toward the viewer, cooler away (§3.5)"},
          c.viewHue.enabled);
  v.visit({"color.view_hue.shift", "hue shift at full approach", "degrees", 0, 180},
          c.viewHue.maxShift);
  v.visit({"color.smoothing.enabled", "blend with the previous colour (§3.5)"}, c.temporal.enabled);
  v.visit({"color.smoothing.amount", "share of the previous colour kept", "per 1/60 s", 0, 0.999},
          c.temporal.smoothing);
  v.visit({"color.contrast.enabled", "keep particles distinguishable from the surface (§3.5)"},
          c.contrast.enabled);
  v.visit({"color.contrast.delta_e", "least CIE76 difference from the surface colour", "", 0, 50},
          c.contrast.minDeltaE);
}

}  // namespace

void visitSettings(RenderSettings& s, SettingsVisitor& v) {
  RuleSet& r = s.rules;
  // Lum et al. 2002, §3.1.
  v.visit({"motion.speed", "particle speed (§3.1: constant)", "bounding-box diagonals/s", 0, 10},
          r.motion.speed);
  v.visit({"motion.radius", "neighbourhood of flocking, repulsion and density",
           "mean particle spacings", 0.5, 20},
          r.motion.neighborRadius);
  // §4: the unguided baseline.
  v.visit({"random.enabled", "random heading changes (the paper's unguided baseline)"},
          r.random.enabled);
  v.visit({"random.wander", "heading diffusion", "rad/sqrt(s)", 0, 100}, r.random.wander);
  // §3.2.
  v.visit({"curvature.enabled", "follow the first principal curvature direction (§3.2)"},
          r.curvature.enabled);
  v.visit({"curvature.s", "scale s in v' = v(1 - s·cm) + vc·s·cm", "per 1/60 s", 0, 1},
          r.curvature.s);
  // §3.3.
  v.visit({"flock.enabled", "match neighbours' velocity (§3.3)"}, r.flock.enabled);
  v.visit({"flock.k", "weight k in v' = (1 - k)v + k·vf", "per 1/60 s", 0, 1}, r.flock.k);
  v.visit({"preferred.enabled", "move towards a preferred direction, like water (§3.3)"},
          r.preferred.enabled);
  v.visit({"preferred.k", "weight k in v' = (1 - k)v + k·d", "per 1/60 s", 0, 1}, r.preferred.k);
  v.visit({"preferred.direction", "the preferred direction d (world space)"},
          r.preferred.direction);
  // §3.4.
  v.visit({"repulsion.enabled", "magnetic repulsion between neighbours (§3.4)"},
          r.repulsion.enabled);
  v.visit({"repulsion.c", "contribution c in P' = P + c·F·dt", "spacings/s", 0, 100},
          r.repulsion.c);
  v.visit({"repulsion.max_force", "clamp on the total force |F|", "", 0.01, 1000},
          r.repulsion.maxForce);
  v.visit({"density.enabled", "die where crowded, be reborn where sparse (§3.4)"},
          r.density.enabled);
  v.visit({"density.death_factor", "death above this multiple of the mean density", "", 1, 100},
          r.density.deathFactor);
  v.visit({"density.min_age", "minimum lifetime before a particle may die", "s", 0.125, 1000},
          r.density.minAge);
  v.visit({"density.fade", "fade-in at birth and fade-out at death", "s", 0.12, 10},
          r.density.fadeTime);
  v.visit({"density.curvature_bias", "report lower density at high curvature", "", 0, 100},
          r.density.curvatureBias);
  v.visit({"density.front_bias", "report lower density on front-facing surface", "", 0, 100},
          r.density.frontBias);
  v.visit({"density.candidates", "rebirth positions tried per birth", "", 1, 64},
          r.density.candidates);
  // §3.1 for volumes (issue 4).
  v.visit({"volume.strong_gradient", "|g| at which motion is wholly along the isosurface",
           "median |g| at seeding", 0.001, 1000},
          r.volume.strongGradient);
  v.visit({"volume.pull", "pull back to the particle's isosurface", "share per 1/60 s", 0, 1},
          r.volume.pull);
  v.visit({"volume.opacity_bias", "report higher density in transparent regions", "", 0, 1},
          r.volume.opacityBias);
  v.visit({"volume.look_ahead", "request the bricks particles reach this far ahead", "s", 0, 60},
          r.volume.lookAheadSeconds);
  v.visit({"volume.level", "finest store level sampled; -1: the finest that fits the cache", "", -1,
           30},
          r.volume.level);

  visitColorRules(s.color, s.colorScalar, s.colorAutoRange, v);
  VolumeContext& context = s.context;
  visitEnum(v, {"context.mode", "volume context: ray-marched volume, isosurface, or none"},
            context.mode, std::array<std::string_view, 3>{"volume", "isosurface", "none"});
  v.visit({"context.iso_auto", "isosurface at the median scalar the particles were born on"},
          context.isoAuto);
  v.visit({"context.iso_value", "isosurface value (iso_auto off)", "scalar units"},
          context.isoValue);
  v.visit({"context.budget", "memory for the context's level (3D texture or isosurface grid)",
           "MiB", 1, 65536},
          context.budgetMiB);
  v.visit({"context.opacity_scale",
           "volume rendering: opacity per voxel spacing of the transfer "
           "function's opacity",
           "", 0, 100},
          context.opacityScale);

  // §3.6.
  ParticleStyle& p = s.particles;
  visitEnum(v, {"particles.shape", "points, comets (with a tail) or trails (curves)"}, p.shape,
            std::array<std::string_view, 3>{"points", "comets", "trails"});
  visitEnum(v, {"particles.size_mode", "constant pixels, perspective, or density-adaptive"},
            p.sizeMode, std::array<std::string_view, 3>{"constant", "perspective", "density"});
  v.visit({"particles.pixel_size", "disc diameter for constant size", "px", 0.5, 128},
          p.pixelDiameter);
  v.visit({"particles.world_size", "disc radius for perspective size", "mean spacings", 0.01, 10},
          p.worldRadius);
  v.visit({"particles.line_width", "trail width", "px", 0.5, 32}, p.lineWidthPixels);
  visitPhong(v, p.lighting,
             {"particles.light.ambient", "particles.light.diffuse", "particles.light.specular",
              "particles.light.shininess"});
  v.visit({"particles.light.direction", "towards the particles' light (view space)"},
          p.light.towardLight);

  SurfaceStyle& surface = s.surface;
  v.visit({"surface.enabled", "draw the Phong-shaded surface under the particles"},
          surface.visible);
  v.visit({"surface.color", "surface colour (linear RGB)", "", 0, 1}, surface.color);
  visitPhong(v, surface.lighting,
             {"surface.light.ambient", "surface.light.diffuse", "surface.light.specular",
              "surface.light.shininess"});
  v.visit({"surface.light.direction", "towards the surface's light (view space)"},
          surface.light.towardLight);
  v.visit({"background", "background colour (linear RGB)", "", 0, 1}, s.background);

  CameraSettings& c = s.camera;
  v.visit({"camera.azimuth", "view direction about the up (+y) axis", "degrees", -360, 360},
          c.azimuthDegrees);
  v.visit({"camera.elevation", "view direction above the horizon", "degrees", -89, 89},
          c.elevationDegrees);
  v.visit({"camera.fov", "vertical field of view", "degrees", 5, 150}, c.fovDegrees);
  v.visit({"camera.margin", "bounding sphere framing (> 1 leaves a border)", "", 0.2, 20},
          c.margin);
  v.visit({"camera.turntable", "full turns about the up axis over the animation", "", -100, 100},
          c.turntableTurns);

  OutputSettings& o = s.output;
  v.visit({"output.frames", "frames to render", "", 1, 1000000}, o.frames);
  v.visit({"output.fps", "frames per second of the animation", "1/s", 1, 240}, o.fps);
  v.visit({"output.width", "image width", "px", 16, 16384}, o.width);
  v.visit({"output.height", "image height", "px", 16, 16384}, o.height);
  v.visit({"output.particles", "particle budget", "", 1, 50000000}, o.particles);
  v.visit({"output.seed", "random seed; the same seed gives the same output", "", 0, 2147483647},
          o.seed);
  v.visit({"output.warmup", "simulated time before the first frame", "s", 0, 600}, o.warmupSeconds);
  v.visit({"output.steps_per_frame", "simulation steps per frame", "", 1, 64}, o.stepsPerFrame);
  v.visit({"output.tail_frames", "history length of comets and trails", "frames", 2, 64},
          o.tailFrames);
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
                       "`kinvis render --help` lists every setting");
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

}  // namespace kinvis
