// Damaging a store on purpose: where HDF5 put one brick's chunk, and flipping a byte there.
#pragma once

#include <gtest/gtest.h>
#include <hdf5.h>

#include <cstdint>
#include <fstream>
#include <string>

#include "base/vec.h"
#include "formats/hdf5_lock.h"
#include "formats/store.h"

namespace kinvis::testing {

// The file offset and size of one brick's chunk, as HDF5 records it.
struct ChunkPlace {
  haddr_t address = HADDR_UNDEF;
  hsize_t size = 0;
};
inline ChunkPlace chunkPlace(const std::string& path, int level, store::Field field, Index3 brick,
                             int brickSize) {
  Hdf5Lock lock(hdf5Mutex());
  ChunkPlace place;
  const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  const std::string name = "/levels/" + std::to_string(level) + "/" + store::fieldName(field);
  const hid_t set = H5Dopen2(file, name.c_str(), H5P_DEFAULT);
  // STORE.md: a brick's chunk starts at dataset element (z, y, x) = brick * brick_size.
  const hsize_t offset[4] = {static_cast<hsize_t>(brick.z * brickSize),
                             static_cast<hsize_t>(brick.y * brickSize),
                             static_cast<hsize_t>(brick.x * brickSize), 0};
  unsigned filterMask = 0;
  if (H5Dget_chunk_info_by_coord(set, offset, &filterMask, &place.address, &place.size) < 0)
    place.address = HADDR_UNDEF;
  H5Dclose(set);
  H5Fclose(file);
  return place;
}

inline void flipByte(const std::string& path, std::uint64_t offset) {
  std::fstream file(path, std::ios::in | std::ios::out | std::ios::binary);
  file.seekg(static_cast<std::streamoff>(offset));
  char byte = 0;
  file.read(&byte, 1);
  byte = static_cast<char>(~byte);
  file.seekp(static_cast<std::streamoff>(offset));
  file.write(&byte, 1);
  ASSERT_TRUE(file.good());
}

}  // namespace kinvis::testing
