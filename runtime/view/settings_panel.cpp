#include "runtime/view/settings_panel.h"

#include <imgui.h>

#include <cmath>
#include <cstdio>
#include <map>
#include <string_view>

#include "base/byte_size.h"

namespace kinvis {
namespace {

std::string numberText(double value) {
  char buffer[32];
  std::snprintf(buffer, sizeof buffer, "%g", value);
  return buffer;
}

// Each setting's default, as `render --help` prints it.
class DefaultTexts final : public SettingsVisitor {
 public:
  std::map<std::string, std::string, std::less<>> texts;
  void visit(const SettingInfo& info, float& value) override {
    texts[std::string(info.key)] = numberText(value);
  }
  void visit(const SettingInfo& info, int& value) override {
    texts[std::string(info.key)] = std::to_string(value);
  }
  void visit(const SettingInfo& info, bool& value) override {
    texts[std::string(info.key)] = value ? "on" : "off";
  }
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    texts[std::string(info.key)] =
        numberText(value[0]) + "," + numberText(value[1]) + "," + numberText(value[2]);
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    texts[std::string(info.key)] = byteSizeText(value.bytes);
  }
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    texts[std::string(info.key)] = std::string(names[static_cast<std::size_t>(index)]);
  }
};

const DefaultTexts& defaults() {
  static const DefaultTexts texts = [] {
    DefaultTexts visitor;
    RenderSettings settings;
    visitSettings(settings, visitor);
    return visitor;
  }();
  return texts;
}

// A range over three decades is dragged on a logarithmic scale.
ImGuiSliderFlags rangeFlags(const SettingInfo& info) {
  ImGuiSliderFlags flags = ImGuiSliderFlags_AlwaysClamp;
  if (info.min >= 0 && info.max > 1000 * std::max(info.min, 1e-3))
    flags |= ImGuiSliderFlags_Logarithmic;
  return flags;
}

// A slider for a range a slider can show (ImGui's sliders take at most half the int range);
// a drag, clamped to the range, otherwise.
bool slidable(const SettingInfo& info) {
  return info.min < info.max && info.max - info.min <= 1e7;
}

class PanelVisitor final : public SettingsVisitor {
 public:
  explicit PanelVisitor(const SettingsPanelOptions& options) : options_(options) {}
  std::vector<std::string> changed;

  void visit(const SettingInfo& info, float& value) override {
    if (!begin(info)) return;
    bool edited = false;
    if (slidable(info))
      edited = ImGui::SliderFloat(label_.c_str(), &value, static_cast<float>(info.min),
                                  static_cast<float>(info.max), "%.4g", rangeFlags(info));
    else
      edited = ImGui::DragFloat(label_.c_str(), &value, std::max(std::abs(value), 1.0f) * 0.005f,
                                static_cast<float>(info.min), static_cast<float>(info.max), "%.4g",
                                info.min < info.max ? ImGuiSliderFlags_AlwaysClamp : 0);
    end(info, edited);
  }
  void visit(const SettingInfo& info, int& value) override {
    if (!begin(info)) return;
    bool edited = false;
    if (slidable(info))
      edited = ImGui::SliderInt(label_.c_str(), &value, static_cast<int>(info.min),
                                static_cast<int>(info.max), "%d", rangeFlags(info));
    else
      edited = ImGui::DragInt(label_.c_str(), &value, std::max(std::abs(value), 10) * 0.005f,
                              static_cast<int>(info.min), static_cast<int>(info.max), "%d",
                              info.min < info.max ? ImGuiSliderFlags_AlwaysClamp : 0);
    end(info, edited);
  }
  void visit(const SettingInfo& info, bool& value) override {
    if (!begin(info)) return;
    end(info, ImGui::Checkbox(label_.c_str(), &value));
  }
  void visit(const SettingInfo& info, std::array<float, 3>& value) override {
    if (!begin(info)) return;
    const std::string_view key = info.key;
    const bool colour = key == "background" || key.find("color") != std::string_view::npos;
    bool edited = false;
    if (colour)
      edited = ImGui::ColorEdit3(label_.c_str(), value.data(), ImGuiColorEditFlags_Float);
    else if (info.min < info.max)
      edited = ImGui::SliderFloat3(label_.c_str(), value.data(), static_cast<float>(info.min),
                                   static_cast<float>(info.max), "%.3g");
    else
      edited = ImGui::DragFloat3(label_.c_str(), value.data(), 0.01f, 0, 0, "%.3g");
    end(info, edited);
  }
  void visit(const SettingInfo& info, ByteSize& value) override {
    if (!begin(info)) return;
    // In MiB, from 16 MiB to the machine's whole memory as the flag allows.
    float mib = static_cast<float>(static_cast<double>(value.bytes) / (1 << 20));
    const bool edited = ImGui::SliderFloat(label_.c_str(), &mib, 16.0f, 1 << 20, "%.0f MiB",
                                           ImGuiSliderFlags_Logarithmic);
    if (edited) value.bytes = static_cast<std::uint64_t>(std::max(mib, 16.0f)) << 20;
    end(info, edited);
  }
  void visitChoice(const SettingInfo& info, int& index,
                   std::span<const std::string_view> names) override {
    if (!begin(info)) return;
    bool edited = false;
    const std::string current(names[static_cast<std::size_t>(index)]);
    if (ImGui::BeginCombo(label_.c_str(), current.c_str())) {
      for (std::size_t i = 0; i < names.size(); ++i) {
        const std::string name(names[i]);
        const bool selected = static_cast<int>(i) == index;
        if (ImGui::Selectable(name.c_str(), selected) && !selected) {
          index = static_cast<int>(i);
          edited = true;
        }
      }
      ImGui::EndCombo();
    }
    end(info, edited);
  }

 private:
  // Opens the group's header when the row starts a new group; false while it is closed.
  bool begin(const SettingInfo& info) {
    const Setting* row = findSetting(info.key);
    const SettingGroup group = row ? row->group : SettingGroup::kOutput;
    if (!started_ || group != group_) {
      started_ = true;
      group_ = group;
      if (options_.expandAll || group == SettingGroup::kMotion)
        ImGui::SetNextItemOpen(true, options_.expandAll ? ImGuiCond_Always : ImGuiCond_Once);
      open_ = ImGui::CollapsingHeader(std::string(settingGroupTitle(group)).c_str());
      section_.clear();
    }
    if (!open_) return false;
    const std::string_view key = info.key;
    const std::size_t dot = key.find('.');
    const std::string section(dot == std::string_view::npos ? key : key.substr(0, dot));
    if (section != section_) {
      section_ = section;
      ImGui::TextDisabled("%s", section.c_str());
    }
    std::string name(dot == std::string_view::npos ? key : key.substr(dot + 1));
    // A short unit in the name, a long one in the tooltip only.
    if (!info.unit.empty() && info.unit.size() <= 10) name += " [" + std::string(info.unit) + "]";
    label_ = name + "##" + std::string(key);
    return true;
  }
  void end(const SettingInfo& info, bool edited) {
    if (ImGui::IsItemHovered()) {
      std::string tip = std::string(info.key) + ": " + std::string(info.help);
      if (!info.unit.empty()) tip += "\nunit: " + std::string(info.unit);
      if (info.min < info.max)
        tip += "\nrange: " + numberText(info.min) + " to " + numberText(info.max);
      if (const auto found = defaults().texts.find(info.key); found != defaults().texts.end())
        tip += "\ndefault: " + found->second;
      ImGui::SetTooltip("%s", tip.c_str());
    }
    if (options_.drawn) options_.drawn->emplace_back(info.key);
    if (edited) changed.emplace_back(info.key);
  }

  const SettingsPanelOptions& options_;
  bool started_ = false, open_ = false;
  SettingGroup group_ = SettingGroup::kMotion;
  std::string section_, label_;
};

}  // namespace

std::vector<std::string> drawSettingsPanel(RenderSettings& settings,
                                           const SettingsPanelOptions& options) {
  PanelVisitor visitor(options);
  visitSettings(settings, visitor);
  return std::move(visitor.changed);
}

}  // namespace kinvis
