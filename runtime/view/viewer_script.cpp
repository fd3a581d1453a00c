#include "runtime/view/viewer_script.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "base/error.h"
#include "runtime/view/transfer_editor.h"

namespace kinvis {
namespace {

struct ActionName {
  std::string_view name;
  ScriptAction::Kind kind;
  int fewest, most;  // arguments
  bool numeric;      // every argument a number
};
constexpr ActionName kActions[] = {
    {"set", ScriptAction::kSet, 2, 2, false},
    {"budget", ScriptAction::kBudget, 1, 1, true},
    {"orbit", ScriptAction::kOrbit, 1, 2, true},
    {"trackball", ScriptAction::kTrackball, 2, 2, true},
    {"pan", ScriptAction::kPan, 2, 2, true},
    {"zoom", ScriptAction::kZoom, 1, 3, true},
    {"view", ScriptAction::kView, 1, 1, false},
    {"fit", ScriptAction::kFit, 0, 0, true},
    {"reset-camera", ScriptAction::kResetCamera, 0, 0, true},
    {"reset", ScriptAction::kReset, 0, 0, true},
    {"pause", ScriptAction::kPause, 0, 0, true},
    {"resume", ScriptAction::kResume, 0, 0, true},
    {"step", ScriptAction::kStep, 0, 1, true},
    {"wait", ScriptAction::kWait, 1, 1, true},
    {"pick", ScriptAction::kPick, 2, 2, true},
    {"screenshot", ScriptAction::kScreenshot, 1, 2, false},
    {"window-shot", ScriptAction::kWindowShot, 1, 1, false},
    {"report", ScriptAction::kReport, 1, 1, false},
    {"reset-statistics", ScriptAction::kResetStatistics, 0, 0, true},
    {"record", ScriptAction::kRecord, 2, 2, false},
    {"tf", ScriptAction::kTransfer, 1, 64, false},
    {"colormap", ScriptAction::kColormap, 1, 1, false},
    {"tf-file", ScriptAction::kTransferFile, 1, 1, false},
    {"save-preset", ScriptAction::kSavePreset, 1, 1, false},
    {"load-preset", ScriptAction::kLoadPreset, 1, 1, false},
    {"quit", ScriptAction::kQuit, 0, 0, true},
};

std::string actionNames() {
  std::string names;
  for (const ActionName& action : kActions)
    names += (names.empty() ? "" : ", ") + std::string(action.name);
  return names;
}

bool parseNumber(const std::string& word, float& value) {
  const char* end = word.data() + word.size();
  const auto [rest, error] = std::from_chars(word.data(), end, value);
  return error == std::errc() && rest == end && std::isfinite(value);
}

}  // namespace

std::vector<ScriptAction> parseViewerScript(std::string_view text, std::string_view where) {
  std::vector<ScriptAction> actions;
  std::istringstream lines{std::string(text)};
  std::string line;
  int number = 0;
  while (std::getline(lines, line)) {
    ++number;
    if (const auto hash = line.find('#'); hash != std::string::npos) line.resize(hash);
    std::istringstream words(line);
    std::string name;
    if (!(words >> name)) continue;
    const std::string at = std::string(where) + ":" + std::to_string(number);
    const ActionName* found = nullptr;
    for (const ActionName& action : kActions)
      if (action.name == name) found = &action;
    if (!found)
      throw InputError("unknown action '" + name + "'", at, "the actions are " + actionNames());
    ScriptAction action;
    action.kind = found->kind;
    action.line = number;
    for (std::string word; words >> word;) action.words.push_back(word);
    const auto count = static_cast<int>(action.words.size());
    if (count < found->fewest || count > found->most)
      throw InputError(
          name + " takes " +
              (found->fewest == found->most
                   ? std::to_string(found->fewest)
                   : std::to_string(found->fewest) + " to " + std::to_string(found->most)) +
              " argument" + (found->most == 1 ? "" : "s") + ", not " + std::to_string(count),
          at);
    if (found->numeric) {
      for (const std::string& word : action.words) {
        float value = 0;
        if (!parseNumber(word, value))
          throw InputError(name + ": '" + word + "' is not a number", at);
        action.numbers.push_back(value);
      }
    }
    const auto positive = [&](std::size_t i) {
      if (i < action.numbers.size() && !(action.numbers[i] > 0))
        throw InputError(name + ": " + action.words[i] + " must be above 0", at);
    };
    if (action.kind == ScriptAction::kZoom || action.kind == ScriptAction::kWait) positive(0);
    if (action.kind == ScriptAction::kRecord) {
      float frames = 0;
      if (!parseNumber(action.words[1], frames) || frames < 1 || frames != std::floor(frames))
        throw InputError("record: '" + action.words[1] + "' is not a number of frames", at);
      action.numbers = {frames};
    }
    if (action.kind == ScriptAction::kTransfer)
      action.opacity = parseOpacityPoints(action.words, at);
    if (action.kind == ScriptAction::kColormap) {
      const auto maps = transferColormaps();
      if (std::find(maps.begin(), maps.end(), action.words[0]) == maps.end())
        throw InputError("colormap: no colormap '" + action.words[0] + "'", at,
                         "viridis, cool-warm or grayscale");
    }
    if (action.kind == ScriptAction::kStep && action.numbers.empty()) action.numbers.push_back(1);
    if (action.kind == ScriptAction::kZoom && count == 2)
      throw InputError("zoom takes FACTOR or FACTOR X Y", at);
    if (action.kind == ScriptAction::kScreenshot && count == 2) {
      const std::string& size = action.words[1];
      const auto x = size.find('x');
      float w = 0, h = 0;
      if (x == std::string::npos || !parseNumber(size.substr(0, x), w) ||
          !parseNumber(size.substr(x + 1), h) || w < 16 || h < 16 || w > 16384 || h > 16384 ||
          w != std::floor(w) || h != std::floor(h))
        throw InputError("screenshot: '" + size + "' is not WxH (16 to 16384 pixels a side)", at);
      action.width = static_cast<int>(w);
      action.height = static_cast<int>(h);
    }
    if (action.kind == ScriptAction::kView) {
      static constexpr std::string_view kViews[] = {"front", "back", "right",
                                                    "left",  "top",  "bottom"};
      bool known = false;
      for (std::size_t i = 0; i < 6; ++i)
        if (action.words[0] == kViews[i] || action.words[0] == std::to_string(i + 1)) {
          action.numbers = {static_cast<float>(i + 1)};
          known = true;
        }
      if (!known)
        throw InputError("view: '" + action.words[0] + "' is not a view", at,
                         "front, back, right, left, top, bottom or 1-6");
    }
    actions.push_back(std::move(action));
  }
  return actions;
}

std::vector<ScriptAction> readViewerScript(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError("cannot open the script", path);
  std::ostringstream text;
  text << in.rdbuf();
  if (in.bad()) throw InputError("cannot read the script", path);
  if (text.str().size() > (std::size_t{1} << 20))
    throw InputError("the script is over 1 MiB", path);
  return parseViewerScript(text.str(), path);
}

}  // namespace kinvis
