/* What reading a store's bricks costs at the rate of the libraries alone (issue 16): every
 * stored chunk of every field of every level read with H5Dread_chunk, its CRC-32 computed and
 * its Blosc buffer decompressed, on one thread, with nothing else done. `kinvis info --verify`
 * does this and decodes the samples to floats; benchmarks/README.md compares the two.
 *
 *   kinvis_decode_reference STORE
 *
 * prints one JSON object: chunks, compressed and decompressed bytes, seconds, and MB/s of
 * decompressed bytes. Exit status 1 when the store cannot be read. */
#include <blosc.h>
#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <zlib.h>

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

static int grow(unsigned char** buffer, size_t* capacity, size_t needed) {
  if (needed <= *capacity) return 1;
  unsigned char* bigger = realloc(*buffer, needed);
  if (!bigger) return 0;
  *buffer = bigger;
  *capacity = needed;
  return 1;
}

int main(int argc, char** argv) {
  if (argc != 2) {
    fprintf(stderr, "usage: %s STORE\n", argv[0]);
    return 2;
  }
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  const double start = now();
  const hid_t file = H5Fopen(argv[1], H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file < 0) {
    fprintf(stderr, "%s: not an HDF5 file\n", argv[1]);
    return 1;
  }
  static const char* const kFields[] = {"scalar", "gradient", "curvature", "direction",
                                        "opacity"};
  unsigned char *chunk = NULL, *raw = NULL;
  size_t chunkCapacity = 0, rawCapacity = 0;
  unsigned long long chunks = 0, compressed = 0, decompressed = 0, bad = 0;
  for (int level = 0;; ++level) {
    char group[64];
    snprintf(group, sizeof group, "/levels/%d", level);
    if (H5Lexists(file, "/levels", H5P_DEFAULT) <= 0 || H5Lexists(file, group, H5P_DEFAULT) <= 0)
      break;
    for (int f = 0; f < 5; ++f) {
      char name[96];
      snprintf(name, sizeof name, "%s/%s", group, kFields[f]);
      const hid_t set = H5Dopen2(file, name, H5P_DEFAULT);
      if (set < 0) {
        fprintf(stderr, "%s: no dataset %s\n", argv[1], name);
        return 1;
      }
      const hid_t space = H5Dget_space(set), plist = H5Dget_create_plist(set);
      const int rank = H5Sget_simple_extent_ndims(space);
      hsize_t dims[4] = {0, 0, 0, 0}, chunkDims[4] = {0, 0, 0, 0}, offset[4] = {0, 0, 0, 0};
      H5Sget_simple_extent_dims(space, dims, NULL);
      H5Pget_chunk(plist, rank, chunkDims);
      /* Every brick's chunk, z slowest; unallocated ones (empty bricks) have no storage. */
      for (offset[0] = 0; offset[0] < dims[0]; offset[0] += chunkDims[0])
        for (offset[1] = 0; offset[1] < dims[1]; offset[1] += chunkDims[1])
          for (offset[2] = 0; offset[2] < dims[2]; offset[2] += chunkDims[2]) {
            hsize_t bytes = 0;
            if (H5Dget_chunk_storage_size(set, offset, &bytes) < 0 || bytes == 0) continue;
            uint32_t filters = 0;
            if (!grow(&chunk, &chunkCapacity, bytes) ||
                H5Dread_chunk(set, H5P_DEFAULT, offset, &filters, chunk) < 0) {
              ++bad;
              continue;
            }
            volatile uLong crc = crc32(crc32(0L, Z_NULL, 0), chunk, (uInt)bytes);
            (void)crc;
            size_t nbytes = 0, cbytes = 0, blocksize = 0;
            blosc_cbuffer_sizes(chunk, &nbytes, &cbytes, &blocksize);
            if (!grow(&raw, &rawCapacity, nbytes) ||
                blosc_decompress_ctx(chunk, raw, nbytes, 1) != (int)nbytes) {
              ++bad;
              continue;
            }
            ++chunks;
            compressed += bytes;
            decompressed += nbytes;
          }
      H5Pclose(plist);
      H5Sclose(space);
      H5Dclose(set);
    }
  }
  H5Fclose(file);
  const double seconds = now() - start;
  printf(
      "{\"chunks\": %llu, \"bad_chunks\": %llu, \"compressed_bytes\": %llu, "
      "\"decompressed_bytes\": %llu, \"seconds\": %.4f, \"decompressed_mb_per_s\": %.1f}\n",
      chunks, bad, compressed, decompressed, seconds, (double)decompressed / seconds / 1e6);
  free(chunk);
  free(raw);
  return bad ? 1 : 0;
}
