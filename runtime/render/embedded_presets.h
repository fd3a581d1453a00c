// The presets/*.json files, embedded at build time (cmake/embed_files.cmake).
#pragma once

#include <string_view>
#include <vector>

namespace kinvis {

// The text of presets/<fileName>, e.g. "curvature.json"; empty when there is no such file.
std::string_view embeddedPresetFile(std::string_view fileName);
std::vector<std::string_view> embeddedPresetFiles();

}  // namespace kinvis
