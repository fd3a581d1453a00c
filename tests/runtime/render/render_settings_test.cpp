// One description of every setting drives presets, flags and the file written beside outputs:
// a written preset reads back to the same settings, and bad presets are refused by name.
#include "runtime/render/render_settings.h"

#include <gtest/gtest.h>

#include <functional>
#include <map>

#include <nlohmann/json.hpp>

#include <ostream>

#include "base/error.h"

namespace kinvis {
namespace {

// Sets every setting to a value different from its default, to catch a key that is written
// but not read (or the other way round).
class Perturb final : public SettingsVisitor {
 public:
  void visit(const SettingInfo& info, float& value) override {
    value = info.min < info.max ? static_cast<float>(info.min + 0.37 * (info.max - info.min))
                                : value + 0.5f;
  }
  void visit(const SettingInfo& info, int& value) override {
    value =
        info.min < info.max ? static_cast<int>(info.min + 0.37 * (info.max - info.min)) : value + 1;
  }
  void visit(const SettingInfo&, bool& value) override { value = !value; }
  void visit(const SettingInfo&, std::array<float, 3>& value) override {
    value = {0.25f, 0.5f, 0.75f};
  }
  void visit(const SettingInfo&, ByteSize& value) override { value.bytes = 3 * value.bytes / 2; }
  void visitChoice(const SettingInfo&, int& index,
                   std::span<const std::string_view> names) override {
    index = (index + 1) % static_cast<int>(names.size());
  }
};

// Perturb for the one setting `key`, leaving every other as it is.
class PerturbOne final : public SettingsVisitor {
 public:
  explicit PerturbOne(std::string_view key) : key_(key) {}
  void visit(const SettingInfo& i, float& v) override {
    if (i.key == key_) perturb_.visit(i, v);
  }
  void visit(const SettingInfo& i, int& v) override {
    if (i.key == key_) perturb_.visit(i, v);
  }
  void visit(const SettingInfo& i, bool& v) override {
    if (i.key == key_) perturb_.visit(i, v);
  }
  void visit(const SettingInfo& i, std::array<float, 3>& v) override {
    if (i.key == key_) perturb_.visit(i, v);
  }
  void visit(const SettingInfo& i, ByteSize& v) override {
    if (i.key == key_) perturb_.visit(i, v);
  }
  void visitChoice(const SettingInfo& i, int& index,
                   std::span<const std::string_view> names) override {
    if (i.key == key_) perturb_.visitChoice(i, index, names);
  }

 private:
  std::string_view key_;
  Perturb perturb_;
};

class CountKeys final : public SettingsVisitor {
 public:
  std::vector<std::string> keys;
  void visit(const SettingInfo& i, float&) override { keys.emplace_back(i.key); }
  void visit(const SettingInfo& i, int&) override { keys.emplace_back(i.key); }
  void visit(const SettingInfo& i, bool&) override { keys.emplace_back(i.key); }
  void visit(const SettingInfo& i, std::array<float, 3>&) override { keys.emplace_back(i.key); }
  void visit(const SettingInfo& i, ByteSize&) override { keys.emplace_back(i.key); }
  void visitChoice(const SettingInfo& i, int&, std::span<const std::string_view>) override {
    keys.emplace_back(i.key);
  }
};

TEST(RenderSettings, KeysAreUniqueAndDescribed) {
  RenderSettings settings;
  CountKeys counter;
  visitSettings(settings, counter);
  std::vector<std::string> sorted = counter.keys;
  std::sort(sorted.begin(), sorted.end());
  EXPECT_EQ(std::adjacent_find(sorted.begin(), sorted.end()), sorted.end());
  EXPECT_GT(counter.keys.size(), 40u);
  validateSettings(settings);  // the defaults are valid
}

// The leaves of a preset's JSON, by key, as text.
std::map<std::string, std::string> presetLeaves(const RenderSettings& settings) {
  std::map<std::string, std::string> leaves;
  std::function<void(const nlohmann::json&, const std::string&)> walk =
      [&](const nlohmann::json& node, const std::string& prefix) {
        if (!node.is_object()) {
          leaves[prefix] = node.dump();
          return;
        }
        for (auto it = node.begin(); it != node.end(); ++it)
          walk(it.value(), prefix.empty() ? it.key() : prefix + "." + it.key());
      };
  walk(nlohmann::json::parse(presetJson(settings)), "");
  return leaves;
}

TEST(SettingsTable, EachRowReachesItsOwnFieldAndNoOther) {
  // Changing one row's field through the table changes that key of the preset and no other:
  // no two rows share a field, and every row's field is the one its key names in presets.
  const std::map<std::string, std::string> defaults = presetLeaves(RenderSettings{});
  ASSERT_EQ(defaults.size(), settingsTable().size());
  for (const Setting& setting : settingsTable()) {
    RenderSettings changed;
    PerturbOne perturb(setting.info.key);
    visitSettings(changed, perturb);
    const std::map<std::string, std::string> leaves = presetLeaves(changed);
    std::vector<std::string> differing;
    for (const auto& [key, text] : leaves)
      if (defaults.at(key) != text) differing.push_back(key);
    EXPECT_EQ(differing, std::vector<std::string>{std::string(setting.info.key)})
        << setting.info.key;
    EXPECT_EQ(findSetting(setting.info.key), &setting);
    EXPECT_FALSE(settingGroupTitle(setting.group).empty()) << setting.info.key;
    EXPECT_FALSE(setting.info.help.empty()) << setting.info.key;
  }
  EXPECT_EQ(findSetting("no.such"), nullptr);
}

TEST(SettingsTable, TheCacheBudgetIsASettingWithAUnit) {
  RenderSettings settings;
  EXPECT_EQ(settings.cache.budget.bytes, std::uint64_t{1} << 30);
  applySettingText(settings, "cache.budget", "512M");
  EXPECT_EQ(settings.cache.budget.bytes, std::uint64_t{512} << 20);
  EXPECT_NE(presetJson(settings).find("\"512M\""), std::string::npos) << presetJson(settings);
  RenderSettings read;
  applyPresetJson(read, R"({"cache": {"budget": "2G"}})", "test");
  EXPECT_EQ(read.cache.budget.bytes, std::uint64_t{2} << 30);
  applyPresetJson(read, R"({"cache": {"budget": 1048576}})", "test");
  EXPECT_EQ(read.cache.budget.bytes, std::uint64_t{1} << 20);
  EXPECT_THROW(applySettingText(settings, "cache.budget", "lots"), UsageError);
  EXPECT_THROW(applyPresetJson(read, R"({"cache": {"budget": true}})", "test"), UsageError);
  settings.cache.budget.bytes = 1000;  // below the 1 MiB floor
  EXPECT_THROW(validateSettings(settings), UsageError);
}

TEST(ByteSize, TextReadsBackExactly) {
  for (std::uint64_t bytes :
       {std::uint64_t{1} << 30, std::uint64_t{384} << 20, std::uint64_t{1536} << 10,
        std::uint64_t{1000}, std::uint64_t{3} << 40})
    EXPECT_EQ(parseByteSize(byteSizeText(bytes), "test"), bytes) << byteSizeText(bytes);
  EXPECT_EQ(byteSizeText(std::uint64_t{1} << 30), "1G");
  EXPECT_EQ(parseByteSize("1.5G", "test"), std::uint64_t{3} << 29);
  EXPECT_THROW(parseByteSize("0", "test"), UsageError);
  EXPECT_THROW(parseByteSize("5Q", "test"), UsageError);
}

TEST(RenderSettings, AWrittenPresetReadsBackExactly) {
  RenderSettings changed;
  Perturb perturb;
  visitSettings(changed, perturb);
  const std::string json = presetJson(changed);
  RenderSettings read;
  applyPresetJson(read, json, "test");
  EXPECT_EQ(presetJson(read), json);
  EXPECT_NE(presetJson(RenderSettings{}), json);
}

TEST(RenderSettings, APresetChangesOnlyTheKeysItGives) {
  RenderSettings settings;
  applyPresetJson(settings, R"({"flock": {"enabled": true, "k": 0.4}})", "test");
  EXPECT_TRUE(settings.rules.flock.enabled);
  EXPECT_FLOAT_EQ(settings.rules.flock.k, 0.4f);
  EXPECT_FLOAT_EQ(settings.rules.curvature.s, RuleSet{}.curvature.s);
}

struct BadPreset {
  const char* name;
  const char* json;
  const char* message;
};
std::ostream& operator<<(std::ostream& out, const BadPreset& c) {
  return out << c.name;
}
class BadPresets : public ::testing::TestWithParam<BadPreset> {};
TEST_P(BadPresets, AreRefusedWithTheKeyNamed) {
  RenderSettings settings;
  try {
    applyPresetJson(settings, GetParam().json, "my.json");
    FAIL() << "accepted";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find(GetParam().message), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("my.json"), std::string::npos) << e.what();
  }
}
const BadPreset kBadPresets[] = {
    {"UnknownKey", R"({"flock": {"kk": 1}})", "unknown setting \"flock.kk\""},
    {"UnknownSection", R"({"flok": {"k": 1}})", "unknown setting \"flok.k\""},
    {"WrongType", R"({"flock": {"k": "high"}})", "flock.k must be a number"},
    {"NotABool", R"({"flock": {"enabled": 1}})", "flock.enabled must be true or false"},
    {"BadChoice", R"({"particles": {"shape": "stars"}})", "particles.shape must be one of"},
    {"NotJson", R"({"flock": )", "not valid JSON"},
    {"NotAnObject", R"([1, 2])", "must be a JSON object"},
    {"FractionalInteger", R"({"output": {"frames": 2.5}})", "output.frames must be a whole"},
};
INSTANTIATE_TEST_SUITE_P(Cases, BadPresets, ::testing::ValuesIn(kBadPresets),
                         [](const auto& i) { return std::string(i.param.name); });

TEST(RenderSettings, OutOfRangeValuesAreRefused) {
  RenderSettings settings;
  settings.rules.density.minAge = 0.05f;  // below the 125 ms of Treue et al.
  EXPECT_THROW(validateSettings(settings), UsageError);
  settings = {};
  settings.rules.flock.k = 1.5f;
  EXPECT_THROW(validateSettings(settings), UsageError);
}

TEST(RenderSettings, DocumentedLimitsAreAccepted) {
  // Float settings at their documented limits (0.12 s fade, 0.999 smoothing) are valid,
  // though the float nearest the limit is on the wrong side of the double.
  RenderSettings settings;
  applySettingText(settings, "density.fade", "0.12");
  applySettingText(settings, "color.smoothing.amount", "0.999");
  applySettingText(settings, "repulsion.max_force", "0.01");
  EXPECT_NO_THROW(validateSettings(settings));
}

TEST(RenderSettings, InconsistentSettingsAreRefused) {
  RenderSettings settings;
  settings.colorAutoRange = false;
  settings.color.scalar.range = {2, 1};
  EXPECT_THROW(validateSettings(settings), UsageError);
  settings = {};
  settings.surface.light.towardLight = {0, 0, 0};
  EXPECT_THROW(validateSettings(settings), UsageError);
}

TEST(RenderSettings, CommandLineText) {
  RenderSettings settings;
  applySettingText(settings, "curvature.s", "0.125");
  applySettingText(settings, "flock.enabled", "on");
  applySettingText(settings, "preferred.direction", "0,0,-1");
  applySettingText(settings, "particles.shape", "comets");
  EXPECT_FLOAT_EQ(settings.rules.curvature.s, 0.125f);
  EXPECT_TRUE(settings.rules.flock.enabled);
  EXPECT_FLOAT_EQ(settings.rules.preferred.direction.z, -1);
  EXPECT_EQ(settings.particles.shape, ParticleShape::kComets);
  EXPECT_THROW(applySettingText(settings, "curvature.s", "lots"), UsageError);
  EXPECT_THROW(applySettingText(settings, "flock.enabled", "maybe"), UsageError);
  EXPECT_THROW(applySettingText(settings, "preferred.direction", "1,2"), UsageError);
  EXPECT_THROW(applySettingText(settings, "no.such", "1"), UsageError);
}

TEST(RenderSettings, BuiltInPresetsAreValidAndDiffer) {
  const auto names = builtInPresetNames();
  for (const char* expected : {"curvature", "flock", "water", "uniform", "random"})
    EXPECT_NE(std::find(names.begin(), names.end(), expected), names.end()) << expected;
  std::vector<std::string> written;
  for (std::string_view name : names) {
    RenderSettings settings;
    applyPresetJson(settings, builtInPreset(name), name);
    validateSettings(settings);
    written.push_back(presetJson(settings));
  }
  std::sort(written.begin(), written.end());
  EXPECT_EQ(std::adjacent_find(written.begin(), written.end()), written.end());
}

}  // namespace
}  // namespace kinvis
