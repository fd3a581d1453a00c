// Volumes read by a library in a child process (base/isolated_worker.h, issue 13).
//
// OpenVDB and HDF5 trust the sizes and offsets a file states, and some of their readers crash
// or run away on damaged bytes (tests/fuzz/README.md). openVolume (formats/open_volume.h)
// therefore opens .vdb files and HDF5 datasets through openIsolatedVolume: the library opens
// and reads the file in a child, and the voxels come back through a socket, so a hostile file
// costs one clear InputError, never the process.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>

#include "base/isolated_worker.h"
#include "formats/volume.h"

namespace kinvis {

// Calls `open` in a child process and returns a source whose info is that volume's and whose
// reads the child answers. Opening may take isolationDeadlineSeconds(fileBytes), each read
// isolationDeadlineSeconds of its box's voxels as doubles. Reads are thread-safe: the child
// answers as many at once as the machine has cores (up to 8), in parallel when the opened
// source is thread-safe. With KINVIS_ISOLATION=off, `open` runs here and its source is returned.
std::unique_ptr<VolumeSource> openIsolatedVolume(
    IsolationSubject subject, std::uint64_t fileBytes,
    std::function<std::unique_ptr<VolumeSource>()> open);

}  // namespace kinvis
