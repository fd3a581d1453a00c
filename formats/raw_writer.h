// Streams a volume source into a raw file (or standard output), slab by slab, in the source's
// scalar type, little endian. Used by `kinvis generate`.
#pragma once

#include <cstdint>
#include <string>

#include "base/progress.h"
#include "formats/volume.h"

namespace kinvis {

// `path` "-" writes to standard output. A file is written atomically (base/atomic_file.h),
// renamed into place when complete; an existing `path` is replaced only with `force`. Memory use
// stays below `bufferBytes` (two slabs), whatever the volume's size.
void writeRawVolume(VolumeSource& source, const std::string& path, bool force,
                    std::uint64_t bufferBytes, Progress& progress);

}  // namespace kinvis
