#include "formats/transfer_function.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>
#include <span>
#include <sstream>

#include "base/check.h"
#include "base/error.h"
#include "base/value_histogram.h"

namespace kinvis {

using nlohmann::json;

namespace {

std::string formatNumber(double value) {
  std::ostringstream out;
  out.precision(17);
  out << value;
  return out.str();
}

// Checks one parsed point; `at` says where it came from ("line 7", "\"Points\" element 12").
void checkNumber(double number, const std::string& what, const std::string& at,
                 const std::string& where) {
  if (std::isnan(number)) throw InputError(what + " is NaN at " + at, where);
  if (!std::isfinite(number)) throw InputError(what + " is infinite at " + at, where);
}

void checkUnit(double number, const std::string& what, const std::string& at,
               const std::string& where) {
  checkNumber(number, what, at, where);
  if (number < 0.0 || number > 1.0)
    throw InputError(what + " " + formatNumber(number) + " at " + at + " is outside [0, 1]", where);
}

// Values may repeat (a step), but never go down: ParaView and kinvis both write them sorted, so
// an unsorted list means a damaged or hand-edited file whose intent we should not guess.
void checkSorted(double previous, double value, const std::string& at, const std::string& where) {
  if (value < previous)
    throw InputError("values are not sorted: " + formatNumber(value) + " at " + at +
                         " comes after " + formatNumber(previous),
                     where, "list the points in increasing order of value");
}

double jsonNumber(const json& list, std::size_t index, const std::string& key,
                  const std::string& where) {
  const json& element = list[index];
  if (!element.is_number())
    throw InputError("\"" + key + "\" element " + std::to_string(index) + " is not a number",
                     where);
  return element.get<double>();
}

std::string elementAt(const std::string& key, std::size_t index) {
  return "\"" + key + "\" element " + std::to_string(index);
}

const json& flatList(const json& preset, const std::string& key, const std::string& where) {
  const json& list = preset.at(key);
  if (!list.is_array()) throw InputError("\"" + key + "\" is not a list of numbers", where);
  if (list.empty()) throw InputError("\"" + key + "\" has no points", where);
  if (list.size() % 4 != 0)
    throw InputError(
        "\"" + key + "\" has " + std::to_string(list.size()) + " numbers, not a multiple of 4",
        where, "ParaView writes quadruples of numbers per point");
  return list;
}

// "Points" holds x, opacity, midpoint, sharpness per point. kinvis's transfer function is
// piecewise linear, so midpoint and sharpness (ParaView's per-segment curve shape) are ignored;
// with ParaView's defaults (0.5, 0) the curve is linear anyway.
std::vector<TransferFunction::OpacityPoint> paraviewOpacity(const json& preset,
                                                            const std::string& where,
                                                            bool& curved) {
  const json& list = flatList(preset, "Points", where);
  std::vector<TransferFunction::OpacityPoint> points;
  for (std::size_t i = 0; i < list.size(); i += 4) {
    const double x = jsonNumber(list, i, "Points", where);
    const double opacity = jsonNumber(list, i + 1, "Points", where);
    for (std::size_t k = i + 2; k < i + 4; ++k)
      checkNumber(jsonNumber(list, k, "Points", where), "a number", elementAt("Points", k), where);
    const double midpoint = jsonNumber(list, i + 2, "Points", where);
    const double sharpness = jsonNumber(list, i + 3, "Points", where);
    if (midpoint != 0.5 || sharpness != 0) curved = true;
    checkNumber(x, "value", elementAt("Points", i), where);
    checkUnit(opacity, "opacity", elementAt("Points", i + 1), where);
    if (!points.empty()) checkSorted(points.back().value, x, elementAt("Points", i), where);
    points.push_back({x, opacity});
  }
  return points;
}

std::vector<TransferFunction::ColorPoint> paraviewColor(const json& preset,
                                                        const std::string& where) {
  const json& list = flatList(preset, "RGBPoints", where);
  std::vector<TransferFunction::ColorPoint> points;
  for (std::size_t i = 0; i < list.size(); i += 4) {
    TransferFunction::ColorPoint point{jsonNumber(list, i, "RGBPoints", where), {}};
    checkNumber(point.value, "value", elementAt("RGBPoints", i), where);
    for (int c = 0; c < 3; ++c) {
      point.rgb[c] = jsonNumber(list, i + 1 + c, "RGBPoints", where);
      checkUnit(point.rgb[c], "colour component", elementAt("RGBPoints", i + 1 + c), where);
    }
    if (!points.empty())
      checkSorted(points.back().value, point.value, elementAt("RGBPoints", i), where);
    points.push_back(point);
  }
  return points;
}

TransferFunction readParaviewPreset(const std::string& text, const std::string& path,
                                    const std::string& stem, const std::string& wanted) {
  json document;
  try {
    document = json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(std::string("invalid JSON: ") + e.what(), path);
  }
  const auto hasPoints = [](const json& item) {
    return item.is_object() && (item.contains("Points") || item.contains("RGBPoints"));
  };
  const auto nameOf = [](const json& item) {
    return item.contains("Name") && item["Name"].is_string() ? item["Name"].get<std::string>()
                                                             : std::string();
  };
  const json* preset = nullptr;
  if (document.is_array()) {
    std::vector<const json*> presets;
    std::string names;
    for (const json& item : document)
      if (hasPoints(item)) {
        presets.push_back(&item);
        names += (names.empty() ? "" : ", ") + nameOf(item);
      }
    if (presets.empty())
      throw InputError("no preset in the list has \"Points\" or \"RGBPoints\"", path,
                       "export the preset from ParaView's colour map editor");
    if (!wanted.empty()) {
      for (const json* item : presets)
        if (nameOf(*item) == wanted) preset = item;
      if (!preset)
        throw InputError("no preset named \"" + wanted + "\"", path, "the presets are " + names);
    } else if (presets.size() > 1) {
      throw InputError("holds " + std::to_string(presets.size()) + " presets: " + names, path,
                       "pick one as " + path + ":NAME");
    } else {
      preset = presets.front();
    }
  } else if (hasPoints(document)) {
    preset = &document;
  } else {
    throw InputError("the JSON has no \"Points\" or \"RGBPoints\"", path,
                     "expected a ParaView colour map preset");
  }

  TransferFunction function;
  function.name = stem;
  if (preset->contains("Name") && (*preset)["Name"].is_string())
    function.name = (*preset)["Name"].get<std::string>();
  const std::string where = path + ": preset \"" + function.name + "\"";
  if (preset->contains("RGBPoints")) function.color = paraviewColor(*preset, where);
  if (preset->contains("Points")) {
    bool curved = false;
    function.opacity = paraviewOpacity(*preset, where, curved);
    // kinvis's transfer function is piecewise linear: ParaView's curve shapes are not drawn.
    if (curved)
      function.ignored = "the opacity curve's midpoints and sharpness (used as straight lines)";
  } else {
    // A colour-only preset: ParaView would draw it fully opaque, which hides everything inside
    // a volume, so ramp opacity over the colour map's range instead.
    function.opacity = {{function.color.front().value, 0.0}, {function.color.back().value, 1.0}};
  }
  return function;
}

// Splits a line at whitespace and commas.
std::vector<std::string_view> tokens(std::string_view line) {
  std::vector<std::string_view> out;
  std::size_t i = 0;
  const auto isSeparator = [](char c) {
    return c == ',' || std::isspace(static_cast<unsigned char>(c));
  };
  while (i < line.size()) {
    while (i < line.size() && isSeparator(line[i])) ++i;
    const std::size_t start = i;
    while (i < line.size() && !isSeparator(line[i])) ++i;
    if (i > start) out.push_back(line.substr(start, i - start));
  }
  return out;
}

TransferFunction readTextList(const std::string& text, const std::string& path,
                              const std::string& stem) {
  TransferFunction function;
  function.name = stem;
  std::istringstream in(text);
  std::string line;
  for (int lineNumber = 1; std::getline(in, line); ++lineNumber) {
    const std::string at = "line " + std::to_string(lineNumber);
    std::string_view content(line);
    if (const auto hash = content.find('#'); hash != std::string_view::npos)
      content = content.substr(0, hash);
    const auto fields = tokens(content);
    if (fields.empty()) continue;
    if (fields.size() != 2)
      throw InputError("expected two numbers \"value opacity\" on " + at + ", found " +
                           std::to_string(fields.size()) +
                           (fields.size() == 1 ? " field" : " fields"),
                       path);
    double numbers[2];
    for (int k = 0; k < 2; ++k) {
      // from_chars takes no leading '+', which hand-written lists may have.
      auto field = fields[k];
      if (field.size() > 1 && field[0] == '+' && field[1] != '-') field.remove_prefix(1);
      const auto [end, error] =
          std::from_chars(field.data(), field.data() + field.size(), numbers[k]);
      if (error != std::errc() || end != field.data() + field.size())
        throw InputError("\"" + std::string(field) + "\" on " + at + " is not a number", path);
    }
    checkNumber(numbers[0], "value", at, path);
    checkUnit(numbers[1], "opacity", at, path);
    if (!function.opacity.empty()) checkSorted(function.opacity.back().value, numbers[0], at, path);
    function.opacity.push_back({numbers[0], numbers[1]});
  }
  if (function.opacity.empty())
    throw InputError("no points: every line is blank or a comment", path,
                     "write one \"value opacity\" pair per line");
  return function;
}

}  // namespace

double TransferFunction::opacityAt(double value) const {
  KINVIS_CHECK(!opacity.empty());
  // The first point strictly above `value`; at a repeated value (a step) this makes the
  // function take the later point's opacity, i.e. continuous from the right.
  const auto above =
      std::upper_bound(opacity.begin(), opacity.end(), value,
                       [](double v, const OpacityPoint& point) { return v < point.value; });
  if (above == opacity.begin()) return opacity.front().opacity;
  if (above == opacity.end()) return opacity.back().opacity;
  const OpacityPoint& low = *(above - 1);
  const OpacityPoint& high = *above;
  const double t = (value - low.value) / (high.value - low.value);
  return low.opacity + t * (high.opacity - low.opacity);
}

double TransferFunction::maxOpacityOver(double low, double high) const {
  double most = std::max(opacityAt(low), opacityAt(high));
  for (const OpacityPoint& point : opacity)
    if (point.value >= low && point.value <= high) most = std::max(most, point.opacity);
  return most;
}

std::vector<std::array<double, 2>> TransferFunction::nonZeroIntervals() const {
  KINVIS_CHECK(!opacity.empty());
  constexpr double kInfinity = std::numeric_limits<double>::infinity();
  std::vector<std::array<double, 2>> intervals;
  auto add = [&](double low, double high) {
    if (!intervals.empty() && intervals.back()[1] >= low)
      intervals.back()[1] = std::max(intervals.back()[1], high);
    else
      intervals.push_back({low, high});
  };
  if (opacity.front().opacity > 0) add(-kInfinity, opacity.front().value);
  // A segment with a non-zero end is non-zero everywhere but possibly at the other end, so its
  // closure is all of it; a step (two points at one value) is covered by its neighbours.
  for (std::size_t i = 0; i + 1 < opacity.size(); ++i)
    if ((opacity[i].opacity > 0 || opacity[i + 1].opacity > 0) &&
        opacity[i].value < opacity[i + 1].value)
      add(opacity[i].value, opacity[i + 1].value);
  if (opacity.back().opacity > 0) add(opacity.back().value, kInfinity);
  return intervals;
}

std::array<double, 3> TransferFunction::colorAt(double value) const {
  if (color.empty()) return {1, 1, 1};
  const auto above =
      std::upper_bound(color.begin(), color.end(), value,
                       [](double v, const ColorPoint& point) { return v < point.value; });
  if (above == color.begin()) return color.front().rgb;
  if (above == color.end()) return color.back().rgb;
  const ColorPoint& low = *(above - 1);
  const ColorPoint& high = *above;
  const double t = (value - low.value) / (high.value - low.value);
  std::array<double, 3> rgb;
  for (int c = 0; c < 3; ++c) rgb[c] = low.rgb[c] + t * (high.rgb[c] - low.rgb[c]);
  return rgb;
}

TransferFunction TransferFunction::defaultForRange(double minValue, double maxValue) {
  KINVIS_CHECK(std::isfinite(minValue) && std::isfinite(maxValue));
  // A constant volume has no range to spread over; use a unit range above its value so the
  // function stays well formed (the volume itself then maps to opacity 0).
  const double width = maxValue > minValue ? maxValue - minValue : 1.0;
  const double top = minValue + width;
  TransferFunction function;
  function.name = "default";
  function.opacity = {{minValue + 0.05 * width, 0.0}, {top, 1.0}};
  // Moreland's cool-to-warm diverging map (ParaView's "Cool to Warm"), end points and middle.
  function.color = {{minValue, {0.23, 0.299, 0.754}},
                    {minValue + 0.5 * width, {0.865, 0.865, 0.865}},
                    {top, {0.706, 0.016, 0.150}}};
  return function;
}

namespace {

// The highest count of the bins [first, last), smoothed over five bins (within the range).
double modeCount(std::span<const std::uint64_t> bins, int first, int last) {
  double peak = 0;
  for (int b = first; b < last; ++b) {
    double sum = 0;
    int n = 0;
    for (int d = -2; d <= 2; ++d)
      if (b + d >= first && b + d < last) {
        sum += static_cast<double>(bins[static_cast<std::size_t>(b + d)]);
        ++n;
      }
    peak = std::max(peak, sum / n);
  }
  return peak;
}

}  // namespace

DefaultTransfer TransferFunction::defaultForHistogram(const ValueHistogram& histogram) {
  DefaultTransfer result;
  const double low = histogram.min(), high = histogram.max();
  const double top = histogram.quantile(0.995);
  if (histogram.count() == 0 || !(high > low) || !std::isfinite(low) || !std::isfinite(high)) {
    result.function = defaultForRange(std::isfinite(low) ? low : 0, std::isfinite(low) ? low : 0);
    result.threshold = result.function.opacity.front().value;
    result.explanation = "the data are constant: nothing is opaque";
    return result;
  }
  // Otsu over equal bins up to the 99.95th percentile, so a few outliers (metal in a CT) do
  // not squeeze the rest of the data into a handful of bins.
  constexpr int kBins = 256;
  const double binTop = std::max(histogram.quantile(0.9995), low + (high - low) / kBins);
  const std::vector<std::uint64_t> bins = histogram.resampled(low, binTop, kBins);
  // Otsu's threshold splits background from the rest; Otsu again over the rest splits that in
  // two, and the upper split is taken when its lower class is a material of its own, its mode
  // at least as high as the top class's (a CT's soft tissue between air and bone, so that the
  // bone is shown rather than the skin). Across the edge of a two-valued image (a
  // segmentation, a smooth solid) the values between are a thin ramp below the solid's peak.
  const int lower = otsuTwoClasses(bins).threshold;
  const std::span<const std::uint64_t> rest =
      std::span(bins).subspan(static_cast<std::size_t>(lower));
  const int upper = lower + otsuTwoClasses(rest).threshold;
  const bool useThree =
      upper - lower >= 3 && modeCount(bins, lower, upper) >= modeCount(bins, upper, kBins);
  const int split = useThree ? upper : lower;
  // The threshold midway between the nearest occupied bins on either side, so a label image
  // of 0 and 1 is split at 0.5 rather than at the edge of a bin.
  int below = split - 1, above = split;
  while (below > 0 && bins[static_cast<std::size_t>(below)] == 0) --below;
  while (above + 1 < kBins && bins[static_cast<std::size_t>(above)] == 0) ++above;
  const double width = (binTop - low) / kBins;
  const double threshold = low + width * (0.5 * (below + above) + 0.5);
  const double opaqueTop = top > threshold ? top : high;
  const double full = threshold + 0.25 * (opaqueTop - threshold);

  std::uint64_t opaque = 0, total = 0;
  for (int b = 0; b < kBins; ++b) {
    total += bins[static_cast<std::size_t>(b)];
    if (b >= split) opaque += bins[static_cast<std::size_t>(b)];
  }
  TransferFunction& function = result.function;
  function.name = "default";
  function.opacity = {{threshold, 0.0}, {full, 1.0}};
  function.color = {{threshold, {0.23, 0.299, 0.754}},
                    {0.5 * (threshold + opaqueTop), {0.865, 0.865, 0.865}},
                    {opaqueTop, {0.706, 0.016, 0.150}}};
  result.threshold = threshold;
  result.opaqueShare = total > 0 ? static_cast<double>(opaque) / static_cast<double>(total) : 0;
  result.classes = useThree ? 3 : 2;
  char text[200];
  std::snprintf(text, sizeof text,
                "opaque above %.5g (fully at %.5g), %.1f %% of voxels: Otsu's threshold %s",
                threshold, full, 100 * result.opaqueShare,
                useThree ? "of the top of three classes" : "between two classes");
  result.explanation = text;
  return result;
}

std::string TransferFunction::toJson() const {
  json opacityList = json::array();
  for (const auto& point : opacity) opacityList.push_back({point.value, point.opacity});
  json colorList = json::array();
  for (const auto& point : color)
    colorList.push_back({point.value, point.rgb[0], point.rgb[1], point.rgb[2]});
  return json{{"name", name}, {"opacity", opacityList}, {"color", colorList}}.dump();
}

TransferFunction TransferFunction::fromJson(const std::string& text, const std::string& where) {
  json document;
  try {
    document = json::parse(text);
  } catch (const json::exception& e) {
    throw InputError(std::string("invalid transfer function JSON: ") + e.what(), where);
  }
  if (!document.is_object()) throw InputError("the transfer function JSON is not an object", where);
  TransferFunction function;
  if (document.contains("name")) {
    if (!document["name"].is_string())
      throw InputError("transfer function key \"name\" is not a string", where);
    function.name = document["name"].get<std::string>();
  }
  // Reads document[key] as a list of points of `width` numbers each.
  const auto points = [&](const std::string& key, std::size_t width) {
    std::vector<std::vector<double>> out;
    if (!document.contains(key)) return out;
    const json& list = document[key];
    if (!list.is_array())
      throw InputError("transfer function key \"" + key + "\" is not a list", where);
    for (std::size_t i = 0; i < list.size(); ++i) {
      const std::string at = "\"" + key + "\" point " + std::to_string(i);
      if (!list[i].is_array() || list[i].size() != width)
        throw InputError(at + " is not a list of " + std::to_string(width) + " numbers", where);
      std::vector<double> numbers;
      for (const json& number : list[i]) {
        if (!number.is_number())
          throw InputError(at + " holds a value that is not a number", where);
        numbers.push_back(number.get<double>());
        checkNumber(numbers.back(), "a number", at, where);
      }
      if (!out.empty()) checkSorted(out.back()[0], numbers[0], at, where);
      out.push_back(std::move(numbers));
    }
    return out;
  };
  for (const auto& p : points("opacity", 2)) {
    checkUnit(p[1], "opacity", "\"opacity\" point " + std::to_string(function.opacity.size()),
              where);
    function.opacity.push_back({p[0], p[1]});
  }
  if (function.opacity.empty())
    throw InputError("transfer function key \"opacity\" is missing or has no points", where);
  for (const auto& p : points("color", 4)) {
    const std::string at = "\"color\" point " + std::to_string(function.color.size());
    for (int c = 1; c <= 3; ++c) checkUnit(p[c], "colour component", at, where);
    function.color.push_back({p[0], {p[1], p[2], p[3]}});
  }
  return function;
}

TransferFunction readTransferFunction(const std::string& given) {
  std::error_code ignored;
  // "FILE:NAME" picks one preset of a ParaView file that holds several.
  std::string path = given, wanted;
  const std::size_t colon = given.rfind(':');
  if (!std::filesystem::exists(given, ignored) && colon != std::string::npos && colon > 0 &&
      std::filesystem::exists(given.substr(0, colon), ignored)) {
    path = given.substr(0, colon);
    wanted = given.substr(colon + 1);
  }
  if (std::filesystem::is_directory(path, ignored))
    throw InputError("the transfer function is a directory, not a file", path);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError("cannot open the transfer function: " + systemErrorText(errno), path);
  std::ostringstream buffer;
  buffer << in.rdbuf();
  if (in.bad()) throw InputError("cannot read the transfer function", path);
  const std::string text = buffer.str();
  const auto first = text.find_first_not_of(" \t\r\n");
  if (first == std::string::npos)
    throw InputError("the transfer function file is empty", path,
                     "give a ParaView JSON preset or \"value opacity\" lines");
  const std::string stem = std::filesystem::path(path).stem().string();
  // Text lists start with a number or a comment, never with a JSON bracket.
  if (text[first] == '[' || text[first] == '{') return readParaviewPreset(text, path, stem, wanted);
  if (!wanted.empty())
    throw InputError("a list of points has no presets to pick \"" + wanted + "\" from", path);
  return readTextList(text, path, stem);
}

}  // namespace kinvis
