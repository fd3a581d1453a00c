// MetaImage headers (ITK's MetaIO, https://itk.org/Wiki/ITK/MetaIO/Documentation): `.mhd`
// headers whose ElementDataFile names the voxel file, and `.mha` files whose voxels follow the
// `ElementDataFile = LOCAL` line.
#pragma once

#include <string>

#include "formats/volume.h"

namespace kinvis {

// Reads the header of a 3-D scalar MetaImage and says where its voxels are.
//
// Keys read: ObjectType (must be Image when given), NDims (3), DimSize, ElementType (MET_UCHAR,
// MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, MET_INT, MET_FLOAT, MET_DOUBLE), ElementSpacing
// (or ElementSize when there is no ElementSpacing), Offset / Origin / Position,
// BinaryDataByteOrderMSB / ElementByteOrderMSB, CompressedData (a zlib stream: sets
// RawLayout::zlib), ElementNumberOfChannels (1), BinaryData (True), HeaderSize (bytes skipped
// before the voxels, in the data file or after the LOCAL line; -1 = the voxels end the file,
// uncompressed only) and ElementDataFile, which ends the header. TransformMatrix (also spelled
// Rotation or Orientation) must be diagonal: a flipped axis is read unflipped, a rotation
// throws. Other keys are ignored.
//
// Throws InputError naming the file and the key for anything malformed or unsupported, without
// reading more than 1 MiB of header.
RawLayout readMetaImageHeader(const std::string& path);

}  // namespace kinvis
