// Support for the tests of the volume readers in formats/ (NRRD, MetaImage, INR, HDF5, OpenVDB):
// voxel values every scalar type holds exactly, their bytes in either byte order, zlib and gzip
// streams, reading a VolumeSource back whole, and a check of the InputError message a bad file
// gives. The bytes are made here, independently of the readers, so that a round trip compares a
// reader against a second implementation rather than against itself.
#pragma once

#include <gtest/gtest.h>

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <ostream>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "formats/volume.h"

namespace kinvis::testing {

// `count` voxel values (x fastest) that `type` and float both hold exactly, covering the type's
// range and differing between neighbours, so a swapped byte, axis or offset changes them.
std::vector<double> sampleValues(ScalarType type, std::int64_t count);

// `values` as voxels of `type` in the byte order `endian`, as a raw file holds them.
std::string encodeVoxels(const std::vector<double>& values, ScalarType type, Endian endian);

// A zlib stream (windowBits 15), as in MetaImage's CompressedData.
std::string zlibBytes(const std::string& bytes);
// A gzip stream (windowBits 15 + 16), as written by gzip(1) and Teem.
std::string gzipBytes(const std::string& bytes);

// `count` bytes from a Mersenne twister seeded with `seed`: a binary file that is no header.
std::string randomBytes(std::size_t count, unsigned seed);

// Every voxel of `volume`, read in one box.
std::vector<float> readAllVoxels(VolumeSource& volume);
// What each of `threadCount` threads holds after reading every voxel of `volume` `repeats`
// times, all at once: for checking that a thread-safe source gives each of them the same.
std::vector<std::vector<float>> readAllVoxelsConcurrently(VolumeSource& volume, int threadCount,
                                                          int repeats);

// A box of a volume of `dims` drawn at random: its first voxel and its size, at least 1 along
// each axis.
std::pair<Index3, Index3> randomBox(Index3 dims, std::mt19937& random);

// Passes when every voxel of `volume` equals `expected`; the failure names the first that
// differs.
::testing::AssertionResult voxelsEqual(VolumeSource& volume, const std::vector<double>& expected);

// A NIfTI header written field by field at the offsets of the NIfTI-1 and NIfTI-2 standards
// (nifti1.h, nifti2.h), independently of the reader. The defaults: a little-endian
// single-file NIfTI-1 of 3 × 4 × 5 u8 voxels without an affine.
struct NiftiFields {
  int version = 1;
  Endian endian = Endian::kLittle;
  bool pair = false;  // "ni1" / "ni2" magic, voxels in a .img
  std::array<std::int64_t, 8> dim{3, 3, 4, 5, 1, 1, 1, 1};
  int datatype = 2, bitpix = 8;
  std::array<double, 8> pixdim{1, 1, 1, 1, 0, 0, 0, 0};
  double voxOffset = -1;  // -1: right after the header (and its 4 extension bytes)
  double slope = 0, intercept = 0;
  int qformCode = 0, sformCode = 0;
  std::array<double, 6> quatern{};  // b, c, d, qoffset x, y, z
  std::array<std::array<double, 4>, 3> srow{};
};

// The header, and for a single file its four extension bytes, padded to vox_offset.
std::string niftiHeader(const NiftiFields& fields);

// A file that a reader must refuse: its bytes, and part of the InputError message it gives
// besides the file name.
struct MalformedFileCase {
  const char* name;
  std::string content;
  std::string expected;
};
// Names the case in gtest output instead of dumping its bytes.
void PrintTo(const MalformedFileCase& c, std::ostream* out);

// Passes when `read` throws InputError whose message holds every one of `parts`; the success
// carries the message, so a test's output shows what the user would read.
::testing::AssertionResult throwsInputError(const std::function<void()>& read,
                                            const std::vector<std::string>& parts);

}  // namespace kinvis::testing
