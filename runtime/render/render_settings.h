// Everything that decides a `kinvis render` result, in one struct, and its one description:
// settingsTable(), a row per setting (key, help, unit, range, group, short flag and the field it
// reads and writes). The command-line flags, presets (JSON), the file written beside each
// output, validation and a viewer's panel all read that table (STYLE.md practice 3), so a
// parameter is added in exactly one place; SettingsVisitor walks it with each field typed.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <variant>

#include "base/byte_size.h"
#include "base/vec.h"
#include "runtime/particles/particle_rules.h"
#include "runtime/render/frame_scene.h"
#include "runtime/render/particle_color.h"

namespace kinvis {

struct CameraSettings {
  // Which world axis is up on screen. kAuto: the data's own (Framing::up: +y for meshes, +z for
  // volumes, whose last axis is a scanner's slice axis).
  enum Up { kAuto, kPlusX, kPlusY, kPlusZ, kMinusX, kMinusY, kMinusZ };
  Up up = kAuto;
  // The view direction about the up axis and above the horizon. At azimuth 0 and elevation 0
  // the camera looks along -(right x up), where right is +x (+y when x is up): down -z for +y
  // up, along +y (at the face of a CT) for +z up.
  float azimuthDegrees = 25;
  float elevationDegrees = 20;
  float fovDegrees = 40;     // vertical field of view
  float margin = 1.15f;      // > 1 leaves a border around the data's projected bounding box
  float turntableTurns = 0;  // full turns about the up axis over the whole animation
  // A turn of the picture about the view direction, counter-clockwise on screen.
  float rollDegrees = 0;
  // 0: the camera frames the data (margin). Otherwise it stands this far from `target` (world
  // units), which is what a viewer's pan and zoom save.
  float distance = 0;
  Vec3f target{0, 0, 0};
};

// The world axis `up` names, given the data's own up for kAuto.
Vec3f upAxis(CameraSettings::Up up, Vec3f dataUp);

struct OutputSettings {
  int frames = 240;
  float fps = 30;
  int width = 1280, height = 720;
  int particles = 0;  // 0: automatic, from the surface's size on screen
  int seed = 1;
  float warmupSeconds = 1.0f;  // simulated before the first frame, so density rules settle
  int stepsPerFrame = 2;       // simulation steps between two frames
  // Frames of history for comets and trails; 0: automatic, as many as make a tail about
  // kAutoTailDiscs disc diameters long on screen at the particles' speed.
  int tailFrames = 0;
  static constexpr float kAutoTailDiscs = 8;
};

// Which scalar ColorSource::kScalar maps: |k1|, or the gradient magnitude |g| of a volume.
enum class ColorScalar { kCurvature, kGradient };

// What is drawn of a volume around its particles (issue 4).
struct VolumeContext {
  enum Mode { kVolumeRendering, kIsosurface, kNone };
  Mode mode = kVolumeRendering;
  bool isoAuto = true;  // the median of the particles' birth scalars
  float isoValue = 0;
  int budgetMiB = 512;        // all the context holds (planContext)
  float opacityScale = 0.1f;  // opacity per level-0 voxel spacing, times the transfer function's
  bool shaded = true;         // volume rendering lit with the store's gradient
};

// Stores only: the brick cache (runtime/bricks/brick_cache.h).
struct CacheSettings {
  ByteSize budget{std::uint64_t{1} << 30};  // what the resident bricks may take
};

// The particles' look as set (§3.6), with the perspective radius in mean particle spacings, so
// that a preset means the same on any data; ParticleAnimation turns it into the world units of
// the renderer's ParticleStyle.
struct ParticleSettings : ParticleLook {
  // 0: automatic, from the frame's height (autoParticleDefaults in particle_animation.h).
  ParticleSettings() { pixelDiameter = 0.0f; }
  float radiusSpacings = 0.35f;  // kPerspective and the base of kPerParticle
};

struct RenderSettings {
  RuleSet rules;
  ColorRules color;
  ColorScalar colorScalar = ColorScalar::kCurvature;
  // color.range from the percentiles of the scalar: over the mesh's vertices, or the volume's
  // particles after warm-up.
  bool colorAutoRange = true;
  VolumeContext context;
  ParticleSettings particles;
  SurfaceStyle surface;
  Rgb background{0.08f, 0.09f, 0.11f};
  CameraSettings camera;
  OutputSettings output;
  CacheSettings cache;
};

struct SettingInfo {
  std::string_view key;     // "section.name", e.g. "curvature.s"
  std::string_view help;    // one line
  std::string_view unit;    // empty when dimensionless
  double min = 0, max = 0;  // inclusive; min == max means unbounded
};

// Receives each setting in turn. Implementations read or write the referenced value.
class SettingsVisitor {
 public:
  virtual ~SettingsVisitor() = default;
  virtual void visit(const SettingInfo& info, float& value) = 0;
  virtual void visit(const SettingInfo& info, int& value) = 0;
  virtual void visit(const SettingInfo& info, bool& value) = 0;
  virtual void visit(const SettingInfo& info, std::array<float, 3>& value) = 0;  // colour, vector
  virtual void visit(const SettingInfo& info, ByteSize& value) = 0;
  // A direction: visited as three numbers, through a copy (no aliasing between the types).
  void visit(const SettingInfo& info, Vec3f& value) {
    std::array<float, 3> numbers{value.x, value.y, value.z};
    visit(info, numbers);
    value = {numbers[0], numbers[1], numbers[2]};
  }
  // One of `names`; `index` is the position of the current value.
  virtual void visitChoice(const SettingInfo& info, int& index,
                           std::span<const std::string_view> names) = 0;
};

// Where a setting is listed (in --help, in a panel).
enum class SettingGroup { kMotion, kVolume, kAppearance, kOutput };
std::string_view settingGroupTitle(SettingGroup group);

// How a row reaches its field: a function from the settings to the field, or, for a choice, the
// names and the index's get and set (a choice may fold more than one field, as color.source).
template <typename T>
using SettingField = T& (*)(RenderSettings&);
struct SettingChoice {
  std::span<const std::string_view> names;
  int (*get)(const RenderSettings&);
  void (*set)(RenderSettings&, int);
};
using SettingAccess = std::variant<SettingField<float>, SettingField<int>, SettingField<bool>,
                                   SettingField<std::array<float, 3>>, SettingField<Vec3f>,
                                   SettingField<ByteSize>, SettingChoice>;

struct Setting {
  SettingInfo info;
  SettingGroup group;
  SettingAccess access;
  std::string_view shortFlag = {};  // a second flag, "frames" for --frames; empty when none
};

// Every setting, in the order of --help and of a panel.
std::span<const Setting> settingsTable();

// The workload `kinvis bench` (and benchmarks/volume_step_bench.cpp) measures unless told
// otherwise: 100 000 particles, 60 measured frames at 640x360, discs of 4 px (tails of 8
// frames), the particles alone (no surface, no context: what the budget pays for).
RenderSettings benchDefaults();
// The row of `key`, or null.
const Setting* findSetting(std::string_view key);

// Calls the visitor once per row of the table, with that row's field.
void visitSettings(RenderSettings& settings, SettingsVisitor& visitor);

// Checks ranges and the few relations between settings; throws UsageError naming the key.
void validateSettings(const RenderSettings& settings);

// Sets one setting from command-line text ("0.3", "on", "1,0,0", "comets"); throws UsageError
// naming `key` when the text does not fit or the key is unknown.
void applySettingText(RenderSettings& settings, std::string_view key, std::string_view text);

// Every setting as (key, text), in the table's order; the text is what applySettingText reads
// back to the same value.
std::vector<std::pair<std::string, std::string>> settingTexts(const RenderSettings& settings);
// The keys whose values differ between the two, in the table's order.
std::vector<std::string> changedSettings(const RenderSettings& before, const RenderSettings& after);

// A preset: JSON with the same keys, nested by section ({"curvature": {"s": 0.3}}). Keys it
// leaves out keep their current value; an unknown key or a wrong type is a UsageError naming
// `where` (a file or preset name).
void applyPresetJson(RenderSettings& settings, std::string_view jsonText, std::string_view where);
// Every setting, so the file reproduces the run exactly.
std::string presetJson(const RenderSettings& settings);

// The presets shipped with kinvis (presets/*.json, embedded at build time).
std::span<const std::string_view> builtInPresetNames();
// The JSON text of a built-in preset; empty when there is none of that name.
std::string_view builtInPreset(std::string_view name);

}  // namespace kinvis
