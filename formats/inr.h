// INRIMAGE-4 headers (Inria's format, used by CGAL's sample images): `.inr` files and `.inr.gz`
// files (the whole file gzip-compressed, header included).
#pragma once

#include <string>

#include "formats/volume.h"

namespace kinvis {

// Reads the header of a scalar INRIMAGE-4 file and says where its voxels are.
//
// The header starts "#INRIMAGE-4#{", holds KEY=VALUE lines and "#" comments, and ends with
// "##}" and a newline, padded to a multiple of 256 bytes; the voxels follow and end the file
// (so RawLayout::exactSize is true). Keys read: XDIM, YDIM, ZDIM (default 1), VDIM (must be 1),
// TYPE (unsigned fixed, signed fixed, float) with PIXSIZE (8, 16, 32 or 64 bits; 64-bit integers
// are not supported), VX VY VZ (spacing, default 1), TX TY TZ (origin, default 0) and CPU (decm,
// alpha, pc: little endian; sun, sgi: big endian; default little). SCALE and other keys are
// ignored. A gzip-compressed file is recognised by its content, whatever its name.
//
// Throws InputError naming the file and the key for anything malformed or unsupported, without
// reading more than 1 MiB of header.
RawLayout readInrHeader(const std::string& path);

}  // namespace kinvis
