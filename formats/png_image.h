// PNG files for rendered frames, golden images and frame folders (libpng is confined to
// png_image.cpp). Always 8-bit RGBA in memory; readPng converts whatever the file holds.
#pragma once

#include <filesystem>

#include "formats/image.h"

namespace kinvis {

// Writes `image` to `path` atomically (base/atomic_file.h), so a reader never sees half a file.
// Replaces an existing `path` (callers decide whether that is allowed). Throws OutputError naming
// the file when it cannot be created, written or renamed.
void writePng(const std::filesystem::path& path, const Image& image);

// Throws InputError naming the file when it is missing, unreadable, not a PNG or truncated.
Image readPng(const std::filesystem::path& path);

}  // namespace kinvis
