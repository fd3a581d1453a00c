#include "runtime/view/transfer_editor.h"

#include <imgui.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>

#include "base/error.h"
#include "runtime/render/particle_color.h"

namespace kinvis {
namespace {

constexpr std::string_view kColormaps[] = {"viridis", "cool-warm", "grayscale"};

std::string colormapList() {
  std::string names;
  for (std::string_view name : kColormaps) names += (names.empty() ? "" : ", ") + std::string(name);
  return names;
}

bool parseDouble(std::string_view text, double& value) {
  const auto [rest, error] = std::from_chars(text.data(), text.data() + text.size(), value);
  return error == std::errc() && rest == text.data() + text.size() && std::isfinite(value);
}

ImU32 toColor(const std::array<double, 3>& rgb, int alpha = 255) {
  auto byte = [](double c) { return static_cast<int>(std::lround(std::clamp(c, 0.0, 1.0) * 255)); };
  return IM_COL32(byte(rgb[0]), byte(rgb[1]), byte(rgb[2]), alpha);
}

}  // namespace

std::span<const std::string_view> transferColormaps() {
  return kColormaps;
}

TransferFunction withColormap(TransferFunction function, std::string_view colormap, double low,
                              double high) {
  if (std::find(std::begin(kColormaps), std::end(kColormaps), colormap) == std::end(kColormaps))
    throw UsageError("no colormap \"" + std::string(colormap) + "\"",
                     "the colormaps are " + colormapList());
  if (!function.opacity.empty() && function.opacity.back().value > function.opacity.front().value) {
    low = function.opacity.front().value;
    high = function.opacity.back().value;
  }
  if (!(high > low)) high = low + 1;
  constexpr int kPoints = 33;
  function.color.clear();
  for (int i = 0; i < kPoints; ++i) {
    const float t = static_cast<float>(i) / (kPoints - 1);
    std::array<double, 3> rgb{t, t, t};
    if (colormap != "grayscale") {
      const Vec3f c =
          kinvis::colormap(colormap == "viridis" ? Colormap::kViridis : Colormap::kCoolWarm, t);
      rgb = {c.x, c.y, c.z};
    }
    function.color.push_back({low + (high - low) * t, rgb});
  }
  function.name = std::string(colormap);
  return function;
}

std::vector<TransferFunction::OpacityPoint> parseOpacityPoints(std::span<const std::string> words,
                                                               std::string_view where) {
  std::vector<TransferFunction::OpacityPoint> points;
  for (const std::string& word : words) {
    const auto colon = word.find(':');
    TransferFunction::OpacityPoint point{};
    const std::string_view text(word);
    if (colon == std::string::npos || !parseDouble(text.substr(0, colon), point.value) ||
        !parseDouble(text.substr(colon + 1), point.opacity))
      throw InputError("'" + word + "' is not VALUE:OPACITY", std::string(where));
    if (point.opacity < 0 || point.opacity > 1)
      throw InputError("'" + word + "': the opacity is not within 0 to 1", std::string(where));
    if (!points.empty() && point.value < points.back().value)
      throw InputError("'" + word + "': the values are not in increasing order",
                       std::string(where));
    points.push_back(point);
  }
  if (points.empty()) throw InputError("no opacity points", std::string(where));
  return points;
}

bool TransferEditor::draw(TransferFunction& function, std::span<const std::uint64_t> counts,
                          double low, double high, int level) {
  bool changed = false;
  if (!(high > low)) high = low + 1;
  std::vector<TransferFunction::OpacityPoint>& points = function.opacity;
  const float width = std::max(ImGui::GetContentRegionAvail().x, 120.0f);
  const float height = 120;
  const ImVec2 origin = ImGui::GetCursorScreenPos();
  ImGui::InvisibleButton("##transfer", ImVec2(width, height),
                         ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight);
  const bool hovered = ImGui::IsItemHovered();
  const auto xOf = [&](double value) {
    return origin.x +
           static_cast<float>((std::clamp(value, low, high) - low) / (high - low)) * width;
  };
  const auto yOf = [&](double opacity) {
    return origin.y + (1 - static_cast<float>(std::clamp(opacity, 0.0, 1.0))) * height;
  };
  const ImVec2 mouse = ImGui::GetIO().MousePos;
  const double mouseValue =
      low + (high - low) * std::clamp((mouse.x - origin.x) / width, 0.0f, 1.0f);
  const double mouseOpacity = std::clamp(1 - (mouse.y - origin.y) / height, 0.0f, 1.0f);
  // The point under the mouse (within 8 pixels), or -1.
  int near = -1;
  float nearest = 64;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const float dx = xOf(points[i].value) - mouse.x, dy = yOf(points[i].opacity) - mouse.y;
    if (dx * dx + dy * dy < nearest) {
      nearest = dx * dx + dy * dy;
      near = static_cast<int>(i);
    }
  }

  if (ImGui::IsItemActivated() && ImGui::IsMouseClicked(ImGuiMouseButton_Left)) {
    if (near >= 0) {
      dragging_ = near;
    } else {
      // A new point where the click was, in value order.
      const auto at = std::upper_bound(
          points.begin(), points.end(), mouseValue,
          [](double value, const TransferFunction::OpacityPoint& p) { return value < p.value; });
      const auto added = points.insert(at, {mouseValue, mouseOpacity});
      dragging_ = static_cast<int>(added - points.begin());
      changed = true;
    }
  }
  if (dragging_ >= 0 && dragging_ < static_cast<int>(points.size())) {
    if (ImGui::IsMouseDown(ImGuiMouseButton_Left)) {
      const auto i = static_cast<std::size_t>(dragging_);
      // Between its neighbours, so the points stay in order.
      const double lowest = i > 0 ? points[i - 1].value : low;
      const double highest = i + 1 < points.size() ? points[i + 1].value : high;
      const TransferFunction::OpacityPoint moved{std::clamp(mouseValue, lowest, highest),
                                                 mouseOpacity};
      if (moved.value != points[i].value || moved.opacity != points[i].opacity) {
        points[i] = moved;
        changed = true;
      }
    } else {
      dragging_ = -1;
    }
  } else {
    dragging_ = -1;
  }
  if (hovered && near >= 0 && ImGui::IsMouseClicked(ImGuiMouseButton_Right) && points.size() > 2) {
    points.erase(points.begin() + near);
    near = -1;
    changed = true;
  }

  ImDrawList* list = ImGui::GetWindowDrawList();
  list->AddRectFilled(origin, ImVec2(origin.x + width, origin.y + height),
                      IM_COL32(24, 26, 30, 255));
  // The histogram, log counts, grey bars.
  std::uint64_t most = 0;
  for (std::uint64_t count : counts) most = std::max(most, count);
  if (most > 0) {
    const double top = std::log1p(static_cast<double>(most));
    const float bar = width / static_cast<float>(counts.size());
    for (std::size_t b = 0; b < counts.size(); ++b) {
      if (counts[b] == 0) continue;
      const auto share = static_cast<float>(std::log1p(static_cast<double>(counts[b])) / top);
      list->AddRectFilled(
          ImVec2(origin.x + bar * static_cast<float>(b), origin.y + height * (1 - share)),
          ImVec2(origin.x + bar * static_cast<float>(b + 1), origin.y + height),
          IM_COL32(90, 94, 102, 255));
    }
  }
  // The opacity curve, held at its end values beyond the first and last points.
  if (!points.empty()) {
    std::vector<ImVec2> line;
    line.push_back(ImVec2(origin.x, yOf(points.front().opacity)));
    for (const auto& p : points) line.push_back(ImVec2(xOf(p.value), yOf(p.opacity)));
    line.push_back(ImVec2(origin.x + width, yOf(points.back().opacity)));
    list->AddPolyline(line.data(), static_cast<int>(line.size()), IM_COL32(255, 210, 90, 255), 0,
                      2.0f);
    for (std::size_t i = 0; i < points.size(); ++i) {
      const bool active = static_cast<int>(i) == dragging_ || static_cast<int>(i) == near;
      list->AddCircleFilled(ImVec2(xOf(points[i].value), yOf(points[i].opacity)),
                            active ? 6.0f : 4.5f, toColor(function.colorAt(points[i].value)));
      list->AddCircle(ImVec2(xOf(points[i].value), yOf(points[i].opacity)), active ? 6.0f : 4.5f,
                      IM_COL32(255, 255, 255, 255));
    }
  }
  if (hovered) {
    if (near >= 0)
      ImGui::SetTooltip("value %.5g, opacity %.3f\ndrag to move, right click to remove",
                        points[static_cast<std::size_t>(near)].value,
                        points[static_cast<std::size_t>(near)].opacity);
    else
      ImGui::SetTooltip("value %.5g\nclick to add a point", mouseValue);
  }
  // The colour strip.
  const ImVec2 strip = ImGui::GetCursorScreenPos();
  constexpr int kSegments = 96;
  for (int s = 0; s < kSegments; ++s) {
    const double value = low + (high - low) * (s + 0.5) / kSegments;
    list->AddRectFilled(
        ImVec2(strip.x + width * static_cast<float>(s) / kSegments, strip.y),
        ImVec2(strip.x + width * static_cast<float>(s + 1) / kSegments, strip.y + 10),
        toColor(function.colorAt(value)));
  }
  ImGui::Dummy(ImVec2(width, 12));
  ImGui::TextDisabled("%.5g to %.5g, log counts of level %d", low, high, level);
  if (ImGui::IsItemHovered())
    ImGui::SetTooltip("the histogram of the values in level %d's stored bricks", level);

  // Colormaps.
  // The combo shows the colormap the function's colours came from (its name), also when a
  // script or a preset chose it.
  colormap_ = 0;
  for (std::size_t m = 0; m < std::size(kColormaps); ++m)
    if (function.name == kColormaps[m]) colormap_ = static_cast<int>(m + 1);
  std::vector<const char*> names{"(its own)"};
  for (std::string_view name : kColormaps) names.push_back(name.data());
  ImGui::SetNextItemWidth(150);
  if (ImGui::Combo("colormap", &colormap_, names.data(), static_cast<int>(names.size())) &&
      colormap_ > 0) {
    function =
        withColormap(function, kColormaps[static_cast<std::size_t>(colormap_ - 1)], low, high);
    changed = true;
  }
  // A file: a ParaView JSON preset (FILE or FILE:NAME) or a kinvis point list.
  ImGui::SetNextItemWidth(200);
  ImGui::InputTextWithHint("##tf-file", "ParaView preset .json", path_, sizeof path_);
  ImGui::SameLine();
  if (ImGui::Button("Load function") && path_[0] != '\0') {
    try {
      function = readTransferFunction(path_);
      status_ = "loaded " + std::string(path_) +
                (function.ignored.empty() ? "" : "; not used: " + function.ignored);
      changed = true;
    } catch (const Error& error) {
      status_ = error.what();
    }
  }
  if (ImGui::IsItemHovered())
    ImGui::SetTooltip("its opacity and colours (FILE:NAME for one of several presets)");
  if (!status_.empty()) ImGui::TextWrapped("%s", status_.c_str());
  return changed;
}

}  // namespace kinvis
