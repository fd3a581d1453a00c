// The GLSL files of shaders/, embedded into the binary at build time (cmake/embed_files.cmake),
// so a rendering binary needs no shader files beside it and cannot load a mismatched one.
#pragma once

#include <string_view>
#include <vector>

namespace kinvis {

// The text of shaders/<name> (e.g. "surface.frag.glsl"); empty when there is no such file.
std::string_view shaderSource(std::string_view name);
// Every embedded file name, sorted.
std::vector<std::string_view> shaderNames();

}  // namespace kinvis
